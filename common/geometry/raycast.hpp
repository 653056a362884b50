// First intersection of a viewing ray with a DSM (seed 002 §4.2).
//
//   RayCaster::cast  exact: the surface is bilinear between DSM nodes and each cell's patch is
//                    intersected in closed form (a quadratic in the ray parameter). A two-level
//                    grid traversal (Amanatides and Woo's incremental DDA on both levels) drives
//                    it: blocks of 8 x 8 cells with their highest node (a level of a maximum
//                    mipmap, after Tevs, Ihrke and Seidel, I3D 2008), passed in one step where the
//                    ray stays above them; inside a block it might meet, its cells with their
//                    highest corner, read from the block's nodes stored contiguously; then the
//                    patch. A full mipmap descent was tried first: fewer steps (18 a ray on
//                    Athens) but each costs a floor, a division-free exit and a data-dependent
//                    level change, and the two-level walk is twice as fast. No step size, no
//                    approximation beyond floating point.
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
  // `corners`: z of nodes (i, j), (i+1, j), (i, j+1), (i+1, j+1).
  static bool intersect_cell(int i, int j, const float* corners, const Eigen::Vector3d& og, const Eigen::Vector3d& dg,
                             double t0, double t1, double& t_hit);
  struct Level {
    int nx = 0, ny = 0;
    std::vector<float> max;  // +inf where the block holds a hole
    float at(int i, int j) const { return max[static_cast<std::size_t>(j) * static_cast<std::size_t>(nx) + static_cast<std::size_t>(i)]; }
  };
  // The traversal's coarse level: blocks of 2^kBlockLevel cells a side.
  static constexpr int kBlockLevel = 3;
  static constexpr int kBlock = 1 << kBlockLevel;
  static constexpr int kTileNodes = kBlock + 1;
  static constexpr std::size_t kTileStride = 96;  // ≥ kTileNodes², whole 64-byte lines of floats
  const Dsm& dsm_;
  double inv_sx_, inv_sy_;     // 1 / grid spacing per axis
  std::vector<Level> levels_;
  std::vector<float> tiles_;   // per block, its nodes row by row (kTileNodes a row), NaN outside the grid  // levels_[0]: one entry per cell; level l: blocks of 2^l cells
};

CastResult march_seed(const Dsm& dsm, const Ray& ray, double max_range_m);
CastResult cast_dense(const Dsm& dsm, const Ray& ray, double max_range_m, double step_fraction = 0.01);

// Intersection with the horizontal plane z = plane_z (the no-DSM case).
CastResult cast_plane(const Ray& ray, double plane_z, double max_range_m);

}  // namespace livemap::geo
