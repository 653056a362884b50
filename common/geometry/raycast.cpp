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
// and below the surface's top; false when it never is. `inv` holds 1/dg per axis (inf for 0).
bool clip_to_grid(const Dsm& dsm, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, const Eigen::Vector3d& inv,
                  double min_range, double max_range, double& t_in, double& t_out) {
  t_in = min_range;
  t_out = max_range;
  const double hi[2] = {static_cast<double>(dsm.width() - 1), static_cast<double>(dsm.height() - 1)};
  for (int a = 0; a < 2; ++a) {
    if (dg[a] == 0) {
      if (og[a] < 0 || og[a] > hi[a]) return false;
      continue;
    }
    double ta = -og[a] * inv[a], tb = (hi[a] - og[a]) * inv[a];
    if (ta > tb) std::swap(ta, tb);
    t_in = std::max(t_in, ta);
    t_out = std::min(t_out, tb);
  }
  // Above the highest node nothing can be hit.
  const double top = dsm.max_z();
  if (dg.z() == 0) {
    if (og.z() > top) return false;
  } else {
    const double t_top = (top - og.z()) * inv.z();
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

RayCaster::RayCaster(const Dsm& dsm) : dsm_(dsm), inv_sx_(1.0 / dsm.sx()), inv_sy_(1.0 / dsm.sy()) {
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
  // Each block's (2^l + 1)^2 nodes, contiguous: the cells of a block the ray descends into
  // are read from a few consecutive cache lines instead of one line per row of the raster.
  {
    const int nbx = (dsm.width() - 1 + kBlock - 1) / kBlock, nby = (dsm.height() - 1 + kBlock - 1) / kBlock;
    tiles_.assign(static_cast<std::size_t>(nbx) * static_cast<std::size_t>(nby) * kTileStride, std::numeric_limits<float>::quiet_NaN());
    for (int by = 0; by < nby; ++by) {
      for (int bx = 0; bx < nbx; ++bx) {
        float* tile = &tiles_[(static_cast<std::size_t>(by) * static_cast<std::size_t>(nbx) + static_cast<std::size_t>(bx)) * kTileStride];
        for (int v = 0; v <= kBlock; ++v) {
          for (int u = 0; u <= kBlock; ++u) {
            const int i = bx * kBlock + u, j = by * kBlock + v;
            if (i < dsm.width() && j < dsm.height()) tile[v * kTileNodes + u] = dsm.node(i, j);
          }
        }
      }
    }
  }
  while (static_cast<int>(levels_.size()) <= kBlockLevel) {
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

bool RayCaster::intersect_cell(int i, int j, const float* corners, const Eigen::Vector3d& og, const Eigen::Vector3d& dg,
                               double t0, double t1, double& t_hit) {
  const double z00 = corners[0], z10 = corners[1], z01 = corners[2], z11 = corners[3];
  const double zr0 = og.z() + t0 * dg.z();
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
  const Eigen::Vector3d og((ray.origin.x() - d.x0()) * inv_sx_, (ray.origin.y() - d.y0()) * inv_sy_, ray.origin.z());
  const Eigen::Vector3d dg(ray.direction.x() * inv_sx_, ray.direction.y() * inv_sy_, ray.direction.z());
  const bool moves_x = dg.x() != 0, moves_y = dg.y() != 0;
  const Eigen::Vector3d inv(moves_x ? 1.0 / dg.x() : kInf, moves_y ? 1.0 / dg.y() : kInf, dg.z() != 0 ? 1.0 / dg.z() : kInf);
  double t_in = 0, t_out = 0;
  if (!clip_to_grid(d, og, dg, inv, min_range_m, max_range_m, t_in, t_out)) return {};

  // Where the ray starts inside the grid, it must start above the surface (checked on the
  // bilinear patch only when the start is not above the start cell's highest corner).
  const int cells_x = d.width() - 1, cells_y = d.height() - 1;
  const float* cell_max = levels_[0].max.data();
  {
    const double sx = og.x() + t_in * dg.x(), sy = og.y() + t_in * dg.y(), sz = og.z() + t_in * dg.z();
    const int si = std::clamp(fast_floor(sx), 0, cells_x - 1), sj = std::clamp(fast_floor(sy), 0, cells_y - 1);
    if (!(sz > cell_max[static_cast<std::size_t>(sj) * static_cast<std::size_t>(cells_x) + static_cast<std::size_t>(si)])) {
      const double z_surface = d.elevation_grid(sx, sy);
      if (std::isnan(z_surface)) return {CastStatus::kNoData, ray.at(t_in), t_in};
      if (sz < z_surface) return {t_in == 0 ? CastStatus::kOriginBelowSurface : CastStatus::kNoData, ray.at(t_in), t_in};
    }
  }

  // Two-level traversal (Amanatides–Woo DDA on both): blocks of kBlock x kBlock cells with
  // their highest node, then the cells of a block the ray might not pass above, each cell with
  // its highest corner, then the cell's bilinear patch in closed form. The DDA steps are
  // incremental (no floor or division per step), and the coarse table is small enough to stay
  // in L1 cache, which is where the time goes on a 400 x 400 DSM.
  const Level& blocks = levels_[static_cast<std::size_t>(kBlockLevel)];
  const float* block_max = blocks.max.data();
  const int nbx = blocks.nx, nby = blocks.ny;
  const int step_x = dg.x() > 0 ? 1 : -1, step_y = dg.y() > 0 ? 1 : -1;
  const double inv_x = inv.x(), inv_y = inv.y();
  // A nudge along the ray (1e-9 cells) decides which cell a point on a boundary belongs to.
  const double nudge = 1e-9 / std::max({std::fabs(dg.x()), std::fabs(dg.y()), 1e-12});
  const bool descending = dg.z() < 0;
  // The lowest height of the ray over [t0, t1].
  auto z_low = [&](double t0, double t1) { return og.z() + (descending ? t1 : t0) * dg.z(); };
  // Where the ray crosses the grid line `index` (in cells) on each axis.
  auto cross_x = [&](int index) { return moves_x ? (static_cast<double>(index) - og.x()) * inv_x : kInf; };
  auto cross_y = [&](int index) { return moves_y ? (static_cast<double>(index) - og.y()) * inv_y : kInf; };

  double t = t_in;
  const double px0 = og.x() + (t + nudge) * dg.x(), py0 = og.y() + (t + nudge) * dg.y();
  int ci = std::clamp(fast_floor(px0), 0, cells_x - 1), cj = std::clamp(fast_floor(py0), 0, cells_y - 1);
  int bx = ci >> kBlockLevel, by = cj >> kBlockLevel;
  double bt_x = cross_x((bx + (step_x > 0)) * kBlock), bt_y = cross_y((by + (step_y > 0)) * kBlock);
  const double bdt_x = moves_x ? kBlock * std::fabs(inv_x) : kInf, bdt_y = moves_y ? kBlock * std::fabs(inv_y) : kInf;
  const double cdt_x = moves_x ? std::fabs(inv_x) : kInf, cdt_y = moves_y ? std::fabs(inv_y) : kInf;
  for (;;) {
    if (stats) ++stats->iterations;
    const double t_block_exit = std::min({bt_x, bt_y, t_out});
    if (!(z_low(t, t_block_exit) > block_max[static_cast<std::size_t>(by) * static_cast<std::size_t>(nbx) + static_cast<std::size_t>(bx)])) {
      // The ray may meet a cell of this block: walk its cells.
      const double qx = og.x() + (t + nudge) * dg.x(), qy = og.y() + (t + nudge) * dg.y();
      ci = std::clamp(fast_floor(qx), bx * kBlock, std::min(cells_x, (bx + 1) * kBlock) - 1);
      cj = std::clamp(fast_floor(qy), by * kBlock, std::min(cells_y, (by + 1) * kBlock) - 1);
      double ct_x = cross_x(ci + (step_x > 0)), ct_y = cross_y(cj + (step_y > 0));
      const float* tile = &tiles_[(static_cast<std::size_t>(by) * static_cast<std::size_t>(nbx) + static_cast<std::size_t>(bx)) * kTileStride];
      double tc = t;
      while (tc < t_block_exit) {
        if (stats) ++stats->iterations;
        const double t_cell_exit = std::min({ct_x, ct_y, t_block_exit});
        const float* row = tile + (cj - by * kBlock) * kTileNodes + (ci - bx * kBlock);
        const float corners[4] = {row[0], row[1], row[kTileNodes], row[kTileNodes + 1]};
        // NaN (a hole) makes the comparison fail, as it must.
        const float m = std::max(std::max(corners[0], corners[1]), std::max(corners[2], corners[3]));
        if (!(z_low(tc, t_cell_exit) > m)) {
          if (std::isnan(corners[0]) || std::isnan(corners[1]) || std::isnan(corners[2]) || std::isnan(corners[3])) {
            return {CastStatus::kNoData, ray.at(tc), tc};  // a hole under the ray
          }
          if (stats) ++stats->cells;
          double t_hit = 0;
          if (intersect_cell(ci, cj, corners, og, dg, tc, t_cell_exit, t_hit)) return hit_at(ray, t_hit);
        }
        tc = t_cell_exit;
        // Which axis the ray steps along is data-dependent: select, do not branch.
        const bool along_x = ct_x <= ct_y;
        ci += along_x ? step_x : 0;
        cj += along_x ? 0 : step_y;
        ct_x += along_x ? cdt_x : 0;
        ct_y += along_x ? 0 : cdt_y;
        // Leaving the block (or the grid) ends the walk; rounding may put the last cell
        // crossing a hair before the block's exit.
        if (static_cast<unsigned>(ci - bx * kBlock) >= static_cast<unsigned>(kBlock) ||
            static_cast<unsigned>(cj - by * kBlock) >= static_cast<unsigned>(kBlock) ||
            static_cast<unsigned>(ci) >= static_cast<unsigned>(cells_x) || static_cast<unsigned>(cj) >= static_cast<unsigned>(cells_y)) {
          break;
        }
      }
    }
    t = t_block_exit;
    if (t >= t_out) break;
    const bool along_x = bt_x <= bt_y;
    bx += along_x ? step_x : 0;
    by += along_x ? 0 : step_y;
    bt_x += along_x ? bdt_x : 0;
    bt_y += along_x ? 0 : bdt_y;
    if (static_cast<unsigned>(bx) >= static_cast<unsigned>(nbx) || static_cast<unsigned>(by) >= static_cast<unsigned>(nby)) break;  // left the grid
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
