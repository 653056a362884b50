// First intersection of a viewing ray with a DSM (seed 002 §4.2).
//
//   RayCaster::cast  exact: the surface is bilinear between DSM nodes and each cell's patch is
//                    intersected in closed form (a quadratic in the ray parameter). A maximum
//                    mipmap (level l holds the highest node of each 2^l x 2^l block of cells)
//                    drives the traversal: the ray advances through the largest block it
//                    passes entirely above, and descends to finer levels only where it might
//                    meet the surface (after Tevs, Ihrke and Seidel, "Maximum mipmaps for fast,
//                    accurate, and scalable dynamic height field rendering", I3D 2008). No step
//                    size, no approximation beyond floating point.
//   march_seed       the seed's fixed-step search (eq. 7–10): steps of one grid spacing along
//                    the ray, elevation = mean of the 4 surrounding nodes, linear interpolation
//                    between the last two steps. Kept as the reference to beat.
//   cast_dense       a brute-force reference on the bilinear surface (tiny steps + bisection),
//                    for measuring the other two.
#pragma once

#include <vector>

#include "common/geometry/camera.hpp"
#include "common/geometry/dsm.hpp"

namespace livemap::geo {

enum class CastStatus : uint8_t {
  kHit,
  kMiss,                 // left the DSM or exceeded the maximum range without meeting the surface
  kNoData,               // crossed a hole (or the DSM's edge) below the surface's top: unknown
  kOriginBelowSurface,   // the camera itself is below the surface
};

struct CastResult {
  CastStatus status = CastStatus::kMiss;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // site frame
  double range = 0;                                  // metres along the ray
  bool hit() const { return status == CastStatus::kHit; }
};

// How much work a cast did (for benchmarks).
struct CastStats {
  uint64_t iterations = 0;  // traversal steps at any mipmap level
  uint64_t cells = 0;       // cell patches intersected
};

class RayCaster {
 public:
  explicit RayCaster(const Dsm& dsm);
  CastResult cast(const Ray& ray, double max_range_m) const { return cast_between(ray, 0, max_range_m); }
  // Only ray parameters in [min_range_m, max_range_m]; a ray already below the surface at
  // min_range_m gives kNoData (the bracket started too late).
  CastResult cast_between(const Ray& ray, double min_range_m, double max_range_m, CastStats* stats = nullptr) const;
  const Dsm& dsm() const { return dsm_; }

 private:
  // Intersection inside one cell between ray parameters [t0, t1]; false when none.
  bool intersect_cell(int i, int j, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, double t0, double t1,
                      double& t_hit) const;
  struct Level {
    int nx = 0, ny = 0;
    std::vector<float> max;  // +inf where the block holds a hole
    float at(int i, int j) const { return max[static_cast<std::size_t>(j) * static_cast<std::size_t>(nx) + static_cast<std::size_t>(i)]; }
  };
  const Dsm& dsm_;
  std::vector<Level> levels_;  // levels_[0]: one entry per cell
};

CastResult march_seed(const Dsm& dsm, const Ray& ray, double max_range_m);
CastResult cast_dense(const Dsm& dsm, const Ray& ray, double max_range_m, double step_fraction = 0.01);

// Intersection with the horizontal plane z = plane_z (the no-DSM case).
CastResult cast_plane(const Ray& ray, double plane_z, double max_range_m);

}  // namespace livemap::geo
