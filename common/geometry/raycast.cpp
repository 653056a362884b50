#include "common/geometry/raycast.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace livemap::geo {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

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

// Amanatides–Woo traversal state over square cells of size `cell` (grid units).
struct Dda {
  int ix, iy, step_x, step_y;
  double t_next_x, t_next_y, dt_x, dt_y;

  Dda(const Eigen::Vector3d& og, const Eigen::Vector3d& dg, double t, double cell, int nx, int ny) {
    const double px = og.x() + t * dg.x(), py = og.y() + t * dg.y();
    ix = std::clamp(static_cast<int>(std::floor(px / cell)), 0, nx - 1);
    iy = std::clamp(static_cast<int>(std::floor(py / cell)), 0, ny - 1);
    init_axis(dg.x(), px, t, cell, ix, step_x, t_next_x, dt_x);
    init_axis(dg.y(), py, t, cell, iy, step_y, t_next_y, dt_y);
  }
  static void init_axis(double d, double p, double t, double cell, int i, int& step, double& t_next, double& dt) {
    if (d > 0) {
      step = 1;
      t_next = t + ((i + 1) * cell - p) / d;
      dt = cell / d;
    } else if (d < 0) {
      step = -1;
      t_next = t + (i * cell - p) / d;
      dt = -cell / d;
    } else {
      step = 0;
      t_next = kInf;
      dt = kInf;
    }
  }
  double t_exit() const { return std::min(t_next_x, t_next_y); }
  void advance() {
    if (t_next_x < t_next_y) {
      ix += step_x;
      t_next_x += dt_x;
    } else {
      iy += step_y;
      t_next_y += dt_y;
    }
  }
};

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

RayCaster::RayCaster(const Dsm& dsm, int block) : dsm_(dsm), block_(std::max(1, block)) {
  const int cells_x = dsm.width() - 1, cells_y = dsm.height() - 1;
  blocks_x_ = (cells_x + block_ - 1) / block_;
  blocks_y_ = (cells_y + block_ - 1) / block_;
  block_max_.assign(static_cast<std::size_t>(blocks_x_) * static_cast<std::size_t>(blocks_y_),
                    -std::numeric_limits<float>::infinity());
  for (int j = 0; j < dsm.height(); ++j) {
    for (int i = 0; i < dsm.width(); ++i) {
      const float z = dsm.node(i, j);
      // A node belongs to the blocks of every cell it is a corner of.
      for (int bj = std::max(0, (j - 1) / block_); bj <= std::min(blocks_y_ - 1, j / block_); ++bj) {
        for (int bi = std::max(0, (i - 1) / block_); bi <= std::min(blocks_x_ - 1, i / block_); ++bi) {
          float& m = block_max_[static_cast<std::size_t>(bj) * static_cast<std::size_t>(blocks_x_) + static_cast<std::size_t>(bi)];
          m = std::isnan(z) ? std::numeric_limits<float>::infinity() : std::max(m, z);
        }
      }
    }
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

CastResult RayCaster::cast_between(const Ray& ray, double min_range_m, double max_range_m) const {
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

  const int cells_x = d.width() - 1, cells_y = d.height() - 1;
  Dda coarse(og, dg, t_in, block_, blocks_x_, blocks_y_);
  double t_block = t_in;
  while (t_block <= t_out) {
    const double t_block_end = std::min(coarse.t_exit(), t_out);
    const float bmax = block_max_[static_cast<std::size_t>(coarse.iy) * static_cast<std::size_t>(blocks_x_) + static_cast<std::size_t>(coarse.ix)];
    const double zr_min = std::min(og.z() + t_block * dg.z(), og.z() + t_block_end * dg.z());
    if (zr_min <= bmax) {
      // Walk the cells of this block between t_block and t_block_end.
      Dda fine(og, dg, t_block, 1.0, cells_x, cells_y);
      double t_cell = t_block;
      while (t_cell <= t_block_end) {
        const double t_cell_end = std::min(fine.t_exit(), t_block_end);
        const int i = fine.ix, j = fine.iy;
        if (d.is_hole(i, j) || d.is_hole(i + 1, j) || d.is_hole(i, j + 1) || d.is_hole(i + 1, j + 1)) {
          return {CastStatus::kNoData, ray.at(t_cell), t_cell};
        }
        double t_hit = 0;
        if (intersect_cell(i, j, og, dg, t_cell, t_cell_end, t_hit)) return hit_at(ray, t_hit);
        if (fine.t_exit() >= t_block_end) break;
        t_cell = fine.t_exit();
        fine.advance();
        if (fine.ix < 0 || fine.iy < 0 || fine.ix >= cells_x || fine.iy >= cells_y) break;
      }
    }
    if (coarse.t_exit() >= t_out) break;
    t_block = coarse.t_exit();
    coarse.advance();
    if (coarse.ix < 0 || coarse.iy < 0 || coarse.ix >= blocks_x_ || coarse.iy >= blocks_y_) break;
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
