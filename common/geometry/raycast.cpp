#include "common/geometry/raycast.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <limits>

namespace livemap::geo {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// floor() for the grid's index range without a libm call (baseline x86-64 has no SSE4.1
// roundsd, and the traversal takes two floors per step).
inline int fast_floor(double x) {
  const int i = static_cast<int>(x);
  return i - (x < static_cast<double>(i) ? 1 : 0);
}

// The part [t_in, t_out] of a ray inside the grid's box [0, w-1] x [0, h-1] (grid coordinates)
// and below the surface's top; false when it never is.
bool clip_to_grid(const Dsm& dsm, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, double min_range,
                  double max_range, double& t_in, double& t_out) {
  t_in = min_range;
  t_out = max_range;
  const double lo[2] = {0, 0};
  const double hi[2] = {static_cast<double>(dsm.width() - 1), static_cast<double>(dsm.height() - 1)};
  for (int a = 0; a < 2; ++a) {
    if (dg[a] == 0) {
      if (og[a] < lo[a] || og[a] > hi[a]) return false;
      continue;
    }
    double ta = (lo[a] - og[a]) / dg[a], tb = (hi[a] - og[a]) / dg[a];
    if (ta > tb) std::swap(ta, tb);
    t_in = std::max(t_in, ta);
    t_out = std::min(t_out, tb);
  }
  // Above the highest node nothing can be hit.
  const double top = dsm.max_z();
  if (dg.z() == 0) {
    if (og.z() > top) return false;
  } else {
    const double t_top = (top - og.z()) / dg.z();
    if (dg.z() < 0) {
      t_in = std::max(t_in, t_top);
    } else {
      t_out = std::min(t_out, t_top);
    }
  }
  return t_in <= t_out;
}

// Smallest root of a s² + b s + c in [0, smax], if any.
bool first_root(double a, double b, double c, double smax, double& s) {
  constexpr double kTol = 1e-12;
  if (std::fabs(a) < 1e-14) {
    if (std::fabs(b) < 1e-300) return false;
    s = -c / b;
    return s >= -kTol && s <= smax + kTol;
  }
  const double disc = b * b - 4 * a * c;
  if (disc < 0) return false;
  const double sq = std::sqrt(disc);
  const double q = -0.5 * (b + (b >= 0 ? sq : -sq));
  double r1 = q / a;
  double r2 = q != 0 ? c / q : r1;
  if (r1 > r2) std::swap(r1, r2);
  if (r1 >= -kTol && r1 <= smax + kTol) {
    s = r1;
    return true;
  }
  if (r2 >= -kTol && r2 <= smax + kTol) {
    s = r2;
    return true;
  }
  return false;
}

CastResult hit_at(const Ray& ray, double t) {
  return {CastStatus::kHit, ray.at(t), t};
}

}  // namespace

RayCaster::RayCaster(const Dsm& dsm) : dsm_(dsm) {
  constexpr float kHole = std::numeric_limits<float>::infinity();
  Level base;
  base.nx = dsm.width() - 1;
  base.ny = dsm.height() - 1;
  base.max.resize(static_cast<std::size_t>(base.nx) * static_cast<std::size_t>(base.ny));
  for (int j = 0; j < base.ny; ++j) {
    for (int i = 0; i < base.nx; ++i) {
      const float a = dsm.node(i, j), b = dsm.node(i + 1, j), c = dsm.node(i, j + 1), d = dsm.node(i + 1, j + 1);
      const bool hole = std::isnan(a) || std::isnan(b) || std::isnan(c) || std::isnan(d);
      base.max[static_cast<std::size_t>(j) * static_cast<std::size_t>(base.nx) + static_cast<std::size_t>(i)] =
          hole ? kHole : std::max(std::max(a, b), std::max(c, d));
    }
  }
  levels_.push_back(std::move(base));
  while (levels_.back().nx > 1 || levels_.back().ny > 1) {
    const Level& fine = levels_.back();
    Level coarse;
    coarse.nx = (fine.nx + 1) / 2;
    coarse.ny = (fine.ny + 1) / 2;
    coarse.max.assign(static_cast<std::size_t>(coarse.nx) * static_cast<std::size_t>(coarse.ny), -kHole);
    for (int j = 0; j < fine.ny; ++j) {
      for (int i = 0; i < fine.nx; ++i) {
        float& m = coarse.max[static_cast<std::size_t>(j / 2) * static_cast<std::size_t>(coarse.nx) + static_cast<std::size_t>(i / 2)];
        m = std::max(m, fine.at(i, j));
      }
    }
    levels_.push_back(std::move(coarse));
  }
}

bool RayCaster::intersect_cell(int i, int j, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, double t0,
                               double t1, double& t_hit) const {
  const double z00 = dsm_.node(i, j), z10 = dsm_.node(i + 1, j), z01 = dsm_.node(i, j + 1), z11 = dsm_.node(i + 1, j + 1);
  // Reject quickly when the ray stays above the cell's highest corner.
  const double zr0 = og.z() + t0 * dg.z(), zr1 = og.z() + t1 * dg.z();
  if (std::min(zr0, zr1) > std::max(std::max(z00, z10), std::max(z01, z11))) return false;
  // Patch z = a + b u + c v + e u v, with (u, v) = (u0, v0) + s (du, dv) and s = t − t0.
  const double u0 = og.x() + t0 * dg.x() - i, v0 = og.y() + t0 * dg.y() - j;
  const double du = dg.x(), dv = dg.y();
  const double a = z00, b = z10 - z00, c = z01 - z00, e = z00 - z10 - z01 + z11;
  const double qa = e * du * dv;
  const double qb = b * du + c * dv + e * (u0 * dv + v0 * du) - dg.z();
  const double qc = a + b * u0 + c * v0 + e * u0 * v0 - zr0;
  double s = 0;
  if (qc >= 0) {  // already on or below the surface at the cell's entry
    t_hit = t0;
    return true;
  }
  if (!first_root(qa, qb, qc, t1 - t0, s)) return false;
  t_hit = t0 + std::clamp(s, 0.0, t1 - t0);
  return true;
}

CastResult RayCaster::cast_between(const Ray& ray, double min_range_m, double max_range_m, CastStats* stats) const {
  const Dsm& d = dsm_;
  const Eigen::Vector3d og((ray.origin.x() - d.x0()) / d.sx(), (ray.origin.y() - d.y0()) / d.sy(), ray.origin.z());
  const Eigen::Vector3d dg(ray.direction.x() / d.sx(), ray.direction.y() / d.sy(), ray.direction.z());
  double t_in = 0, t_out = 0;
  if (!clip_to_grid(d, og, dg, min_range_m, max_range_m, t_in, t_out)) return {};

  // Where the ray starts inside the grid, it must start above the surface.
  const double z_surface = d.elevation_grid(og.x() + t_in * dg.x(), og.y() + t_in * dg.y());
  if (std::isnan(z_surface)) return {CastStatus::kNoData, ray.at(t_in), t_in};
  if (og.z() + t_in * dg.z() < z_surface) {
    return {t_in == 0 ? CastStatus::kOriginBelowSurface : CastStatus::kNoData, ray.at(t_in), t_in};
  }

  // Maximum-mipmap traversal. At the current ray parameter t, take the block of `level` that
  // holds the ray's ground point; if the ray stays above the block's highest node until it
  // leaves the block, jump to the exit and try a coarser level; otherwise descend. At level 0
  // the block is one cell: intersect its patch.
  const int cells_x = d.width() - 1, cells_y = d.height() - 1;
  const int top = static_cast<int>(levels_.size()) - 1;
  const double inv_x = dg.x() != 0 ? 1.0 / dg.x() : kInf;
  const double inv_y = dg.y() != 0 ? 1.0 / dg.y() : kInf;
  // A nudge along the ray (1e-9 cells) decides which block a point on a boundary belongs to.
  const double nudge = 1e-9 / std::max({std::fabs(dg.x()), std::fabs(dg.y()), 1e-12});
  // Per ray: which block edge the ray leaves through on each axis, and raw level arrays.
  const int step_x = dg.x() > 0 ? 1 : 0, step_y = dg.y() > 0 ? 1 : 0;
  const bool moves_x = dg.x() != 0, moves_y = dg.y() != 0;
  std::array<const float*, 32> lvl{};
  std::array<int, 32> lvl_nx{};
  for (int l = 0; l <= top && l < 32; ++l) {
    lvl[static_cast<std::size_t>(l)] = levels_[static_cast<std::size_t>(l)].max.data();
    lvl_nx[static_cast<std::size_t>(l)] = levels_[static_cast<std::size_t>(l)].nx;
  }
  int level = std::min(top, 3);
  double t = t_in;
  int prev_ci = -1, prev_cj = -1;  // the cell before the last exit, to decide how far to ascend
  bool exited = false;
  for (int guard = 0; t < t_out && guard < 1'000'000; ++guard) {
    if (stats) ++stats->iterations;
    const double px = og.x() + (t + nudge) * dg.x(), py = og.y() + (t + nudge) * dg.y();
    if (px < 0 || py < 0 || px > cells_x || py > cells_y) break;  // left the grid
    const int ci = std::min(fast_floor(px), cells_x - 1);
    const int cj = std::min(fast_floor(py), cells_y - 1);
    if (exited) {
      // A coarser block is worth testing only if the ray crossed its boundary too (a
      // sibling's parent already failed): go up to the coarsest level whose block changed.
      const auto changed = static_cast<unsigned>((ci ^ prev_ci) | (cj ^ prev_cj));
      level = std::min(top, std::max(level, static_cast<int>(std::bit_width(changed)) - 1));
      exited = false;
    }
    const int bi = ci >> level, bj = cj >> level;
    // Where the ray leaves this block: cells [bi·2^l, (bi+1)·2^l] on x, likewise on y.
    const double tx = moves_x ? (static_cast<double>((bi + step_x) << level) - og.x()) * inv_x : kInf;
    const double ty = moves_y ? (static_cast<double>((bj + step_y) << level) - og.y()) * inv_y : kInf;
    double t_exit = std::min(std::min(tx, ty), t_out);
    if (t_exit <= t) t_exit = std::min(t_out, t + 2 * nudge);  // on a corner: step past it
    const double z_low = og.z() + (dg.z() < 0 ? t_exit : t) * dg.z();
    const float block_max = lvl[static_cast<std::size_t>(level)][static_cast<std::size_t>(bj) * static_cast<std::size_t>(lvl_nx[static_cast<std::size_t>(level)]) + static_cast<std::size_t>(bi)];
    bool pass = z_low > block_max;
    if (!pass && level == 0) {
      // The ray may meet this cell's patch.
      if (d.is_hole(ci, cj) || d.is_hole(ci + 1, cj) || d.is_hole(ci, cj + 1) || d.is_hole(ci + 1, cj + 1)) {
        return {CastStatus::kNoData, ray.at(t), t};
      }
      double t_hit = 0;
      if (stats) ++stats->cells;
      if (intersect_cell(ci, cj, og, dg, t, t_exit, t_hit)) return hit_at(ray, t_hit);
      pass = true;  // it does not: move on as if above it
    }
    // Ascending or descending is data-dependent and mispredicts as a branch: select instead.
    t = pass ? t_exit : t;
    level = pass ? level : level - 1;
    exited = pass;
    prev_ci = ci;
    prev_cj = cj;
  }
  return {CastStatus::kMiss, ray.at(t_out), t_out};
}

CastResult march_seed(const Dsm& dsm, const Ray& ray, double max_range_m) {
  // Seed 002 §4.2: X_N = X_0 + N·Δd·(U, V, W), Δd = the grid spacing; Elev(X_N, Y_N) = the mean
  // of the 4 nodes around (X_N, Y_N); the first N with Elev ≥ Z_N ends the search, and the
  // point is interpolated between N−1 and N by similar triangles.
  const double step = dsm.spacing();
  auto elev = [&dsm](const Eigen::Vector3d& p, bool& inside) {
    const Eigen::Vector2d g = dsm.grid_from_site(p.x(), p.y());
    inside = g.x() >= 0 && g.y() >= 0 && g.x() < dsm.width() - 1 && g.y() < dsm.height() - 1;
    if (!inside) return 0.0;
    const int i = static_cast<int>(g.x()), j = static_cast<int>(g.y());
    return 0.25 * (static_cast<double>(dsm.node(i, j)) + dsm.node(i + 1, j) + dsm.node(i, j + 1) + dsm.node(i + 1, j + 1));
  };
  bool inside = false;
  Eigen::Vector3d prev = ray.origin;
  double e_prev = elev(prev, inside);
  if (inside && std::isnan(e_prev)) return {CastStatus::kNoData, prev, 0};
  if (inside && e_prev > prev.z()) return {CastStatus::kOriginBelowSurface, prev, 0};
  bool entered = inside;
  for (int n = 1; n * step <= max_range_m; ++n) {
    const Eigen::Vector3d p = ray.at(n * step);
    const double e = elev(p, inside);
    if (!inside) {
      if (entered) return {CastStatus::kMiss, p, n * step};  // left the DSM
      prev = p;
      continue;
    }
    if (std::isnan(e)) return {CastStatus::kNoData, p, n * step};
    if (!entered) {
      entered = true;
      prev = p;
      e_prev = e;
      if (e >= p.z()) return {CastStatus::kNoData, p, n * step};  // entered below the surface
      continue;
    }
    if (e >= p.z()) {
      if (e == p.z()) return {CastStatus::kHit, p, n * step};
      const double above = prev.z() - e_prev, below = e - p.z();
      const double back = above / (above + below) * step;
      const double t = (n - 1) * step + back;
      return {CastStatus::kHit, ray.at(t), t};
    }
    prev = p;
    e_prev = e;
  }
  return {CastStatus::kMiss, ray.at(max_range_m), max_range_m};
}

CastResult cast_dense(const Dsm& dsm, const Ray& ray, double max_range_m, double step_fraction) {
  const double step = dsm.spacing() * step_fraction;
  auto f = [&](double t) {
    const Eigen::Vector3d p = ray.at(t);
    return dsm.elevation(p.x(), p.y()) - p.z();  // ≥ 0: on or below the surface
  };
  bool entered = false;
  double t_prev = 0, f_prev = 0;
  for (double t = 0; t <= max_range_m; t += step) {
    const double ft = f(t);
    if (std::isnan(ft)) {
      if (entered) {
        const Eigen::Vector2d g = dsm.grid_from_site(ray.at(t).x(), ray.at(t).y());
        const bool outside = g.x() < 0 || g.y() < 0 || g.x() > dsm.width() - 1 || g.y() > dsm.height() - 1;
        return {outside ? CastStatus::kMiss : CastStatus::kNoData, ray.at(t), t};
      }
      continue;
    }
    if (!entered) {
      entered = true;
      if (ft > 0) return {t == 0 ? CastStatus::kOriginBelowSurface : CastStatus::kNoData, ray.at(t), t};
    } else if (ft >= 0) {
      double lo = t_prev, hi = t;
      for (int k = 0; k < 80; ++k) {
        const double mid = 0.5 * (lo + hi);
        (f(mid) >= 0 ? hi : lo) = mid;
      }
      return hit_at(ray, hi);
    }
    t_prev = t;
    f_prev = ft;
  }
  (void)f_prev;
  return {CastStatus::kMiss, ray.at(max_range_m), max_range_m};
}

CastResult cast_plane(const Ray& ray, double plane_z, double max_range_m) {
  if (ray.origin.z() < plane_z) return {CastStatus::kOriginBelowSurface, ray.origin, 0};
  if (ray.direction.z() >= 0) return {};
  const double t = (plane_z - ray.origin.z()) / ray.direction.z();
  if (t > max_range_m) return {CastStatus::kMiss, ray.at(max_range_m), max_range_m};
  return hit_at(ray, t);
}

}  // namespace livemap::geo
