// First intersection of a viewing ray with a DSM (seed 002 §4.2).
//
//   RayCaster::cast  exact: the surface is bilinear between DSM nodes and each cell's patch is
//                    intersected in closed form (a quadratic in the ray parameter). A two-level
//                    grid traversal drives it, stepping along the ray's major axis (the one it
//                    moves along fastest): blocks of 8 x 8 cells with their highest node (a level
//                    of a maximum mipmap, after Tevs, Ihrke and Seidel, I3D 2008), one block
//                    column a step; inside a column the ray moves at most one block on the other
//                    axis, so it crosses one or two blocks, tested together. Where it might meet
//                    one, the same walk over its cell columns, one or two cells each, each cell
//                    with its highest corner, then the patch. Stepping one axis only leaves no
//                    data-dependent choice of axis in the loop (a 2-D Amanatides–Woo DDA makes
//                    one every step), and a step's work does not depend on the previous step's
//                    outcome. No step size, no approximation beyond floating point.
//   march_seed       the seed's fixed-step search (eq. 7–10): steps of one grid spacing along
//                    the ray, elevation = mean of the 4 surrounding nodes, linear interpolation
//                    between the last two steps. Kept as the reference to beat.
//   cast_dense       a brute-force reference on the bilinear surface (tiny steps + bisection),
//                    for measuring the other two.
#pragma once

#include <optional>
#include <span>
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
  uint64_t iterations = 0;  // block and cell column steps
  uint64_t cells = 0;       // cell patches intersected
};

class RayCaster {
 public:
  explicit RayCaster(const Dsm& dsm);
  CastResult cast(const Ray& ray, double max_range_m) const { return cast_between(ray, 0, max_range_m); }
  // Only ray parameters in [min_range_m, max_range_m]; a ray already below the surface at
  // min_range_m gives kNoData (the bracket started too late).
  CastResult cast_between(const Ray& ray, double min_range_m, double max_range_m, CastStats* stats = nullptr) const;
  // Rays that leave one point (a camera's pixels, neighbours in its image), cast together:
  // out[k] is what cast(rays[k], max_range_m) gives (the same status; the range the same up
  // to the rounding of where the walk starts, 1e-12 m). The bundle first walks the DSM once
  // for all its rays, bounding where any of them can be in each column (their minor
  // coordinate and lowest height, linear in the distance along the major axis), up to the
  // first cell column one of them might meet; each ray's own walk starts there, so the walk
  // over the open part of the scene is shared. The rays form one bundle per major axis and
  // direction along it; a ray from another origin than its bundle's first is cast alone.
  void cast_bundle(std::span<const Ray> rays, double max_range_m, std::span<CastResult> out, CastStats* stats = nullptr) const;
  const Dsm& dsm() const { return dsm_; }

 private:
  // The cells' and blocks' highest corners with one axis as rows: for the x-major layout a row
  // is a column of the DSM (x fixed), for the y-major layout a row of it. Unit (major m,
  // minor n) is at (m + 1) * pitch + n + 1; a ring of -inf around the grid absorbs a step
  // that rounding puts just outside it. +inf marks a cell next to a hole (or a block with one).
  struct Layout {
    std::vector<float> cells, blocks;
    int cell_pitch = 0, block_pitch = 0;
    int cells_major = 0, cells_minor = 0;
    float cell(int m, int n) const { return cells[static_cast<std::size_t>(m + 1) * static_cast<std::size_t>(cell_pitch) + static_cast<std::size_t>(n + 1)]; }
  };
  static constexpr int kBlockLevel = 3;  // blocks of 2^3 = 8 cells a side
  static constexpr int kBlock = 1 << kBlockLevel;
  static Layout make_layout(const Dsm& dsm, bool x_major);

  // A ray in grid coordinates (x, y in cells, z in metres), clipped to the grid: [t_in, t_out].
  struct Setup {
    Eigen::Vector3d og, dg, inv;  // origin, direction, 1 / direction per axis (inf for 0)
    double t_in = 0, t_out = 0;
  };
  // Clips the ray and checks its start; false when that already decides the cast (`out` set).
  bool set_up(const Ray& ray, double min_range_m, double max_range_m, Setup& s, CastResult& out, CastStats* stats) const;
  CastResult walk_from(const Ray& ray, const Setup& s, double t_from, CastStats* stats) const;
  // Bounds on a bundle of rays from one point, in the distance a ≥ 0 (cells) travelled along
  // their common major axis: minor coordinate on + a·gn with gn in [gn_lo, gn_hi], height
  // oz + a·gz with gz ≥ gz_lo, over a in [a_begin, a_end].
  struct Bundle {
    bool x_major = true;
    int sm = 1;  // direction along the major axis
    double om = 0, on = 0, oz = 0;
    double gn_lo = 0, gn_hi = 0, gz_lo = 0;
    double a_begin = 0, a_end = 0;
  };
  // The major-axis cell boundary (a grid coordinate) before which none of the bundle's rays
  // can meet the surface; nullopt when none meets it before a_end.
  std::optional<int> open_until(const Bundle& b, CastStats* stats) const;

  template <bool kStats, bool kDescending>
  // `inv`: 1 / dg per axis (inf for 0), as the clip computed it.
  CastResult walk(const Ray& ray, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, const Eigen::Vector3d& inv, double t_in,
                  double t_out, CastStats* stats) const;
  // The patch of cell (i, j) between ray parameters [t0, t1], once the ray is known to come
  // down to its highest corner there: true (with `out` set) when the cast ends in it.
  bool meet_cell(int i, int j, float cell_max, const Ray& ray, const Eigen::Vector3d& og, const Eigen::Vector3d& dg,
                 double t0, double t1, CastResult& out) const;

  const Dsm& dsm_;
  double inv_sx_, inv_sy_;  // 1 / grid spacing per axis
  Layout x_major_, y_major_;
};

CastResult march_seed(const Dsm& dsm, const Ray& ray, double max_range_m);
CastResult cast_dense(const Dsm& dsm, const Ray& ray, double max_range_m, double step_fraction = 0.01);

// Intersection with the horizontal plane z = plane_z (the no-DSM case).
CastResult cast_plane(const Ray& ray, double plane_z, double max_range_m);

}  // namespace livemap::geo
