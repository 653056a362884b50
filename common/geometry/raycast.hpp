// First intersection of a viewing ray with a DSM (seed 002 §4.2).
//
//   RayCaster::cast  exact: the surface is bilinear between DSM nodes; the ray's ground track
//                    is traversed cell by cell (Amanatides–Woo), each cell's patch is
//                    intersected in closed form (a quadratic in the ray parameter), and a
//                    coarse grid of block maxima lets the traversal skip blocks the ray passes
//                    above. No step size, no approximation beyond floating point.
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

class RayCaster {
 public:
  explicit RayCaster(const Dsm& dsm, int block = 8);
  CastResult cast(const Ray& ray, double max_range_m) const { return cast_between(ray, 0, max_range_m); }
  // Only ray parameters in [min_range_m, max_range_m]; a ray already below the surface at
  // min_range_m gives kNoData (the bracket started too late).
  CastResult cast_between(const Ray& ray, double min_range_m, double max_range_m) const;
  const Dsm& dsm() const { return dsm_; }

 private:
  // Intersection inside one cell between ray parameters [t0, t1]; false when none.
  bool intersect_cell(int i, int j, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, double t0, double t1,
                      double& t_hit) const;
  const Dsm& dsm_;
  int block_;
  int blocks_x_ = 0, blocks_y_ = 0;
  std::vector<float> block_max_;  // +inf where a block holds a hole
};

CastResult march_seed(const Dsm& dsm, const Ray& ray, double max_range_m);
CastResult cast_dense(const Dsm& dsm, const Ray& ray, double max_range_m, double step_fraction = 0.01);

// Intersection with the horizontal plane z = plane_z (the no-DSM case).
CastResult cast_plane(const Ray& ray, double plane_z, double max_range_m);

}  // namespace livemap::geo
