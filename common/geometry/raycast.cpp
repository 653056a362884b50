#include "common/geometry/raycast.hpp"

#include <algorithm>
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

CastResult miss_at(const Ray& ray, double t) {
  return {CastStatus::kMiss, ray.at(t), t};
}

// Intersection of the ray with cell (i, j)'s bilinear patch between ray parameters [t0, t1];
// false when none. `corners`: z of nodes (i, j), (i+1, j), (i, j+1), (i+1, j+1).
bool intersect_cell(int i, int j, const float* corners, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, double t0,
                    double t1, double& t_hit) {
  const double z00 = corners[0], z10 = corners[1], z01 = corners[2], z11 = corners[3];
  const double zr0 = og.z() + t0 * dg.z();
  // Patch z = a + b u + c v + e u v, with (u, v) = (u0, v0) + s (du, dv) and s = t − t0.
  const double u0 = og.x() + t0 * dg.x() - i, v0 = og.y() + t0 * dg.y() - j;
  const double du = dg.x(), dv = dg.y();
  const double a = z00, b = z10 - z00, c = z01 - z00, e = z00 - z10 - z01 + z11;
  const double qa = e * du * dv;
  const double qb = b * du + c * dv + e * (u0 * dv + v0 * du) - dg.z();
  const double qc = a + b * u0 + c * v0 + e * u0 * v0 - zr0;
  if (qc >= 0) {  // already on or below the surface at the cell's entry
    t_hit = t0;
    return true;
  }
  // f(s) = qa s² + qb s + qc is below zero at s = 0. It has a root in [0, smax] when it is not
  // below zero at smax, or when it is concave with its peak inside the bracket and not below
  // zero there: decided before any square root or division, since most cells the walk
  // reaches are passed.
  const double smax = t1 - t0;
  const double f_end = (qa * smax + qb) * smax + qc;
  if (f_end < 0) {
    if (!(qa < 0)) return false;
    const double disc = qb * qb - 4 * qa * qc;
    // The peak s* = −qb / (2 qa) lies in (0, smax) when qb > 0 and qb < −2 qa smax.
    if (!(disc >= 0 && qb > 0 && qb < -2 * qa * smax)) return false;
  }
  double s = 0;
  // A root rounded out of the bracket: its end where the sign changes there, else the peak.
  if (!first_root(qa, qb, qc, smax, s)) s = f_end >= 0 ? smax : -qb / (2 * qa);
  t_hit = t0 + std::clamp(s, 0.0, smax);
  return true;
}

}  // namespace

RayCaster::Layout RayCaster::make_layout(const Dsm& dsm, bool x_major) {
  constexpr float kHole = std::numeric_limits<float>::infinity();
  const int cells_x = dsm.width() - 1, cells_y = dsm.height() - 1;
  Layout l;
  l.cells_major = x_major ? cells_x : cells_y;
  l.cells_minor = x_major ? cells_y : cells_x;
  const int blocks_major = (l.cells_major + kBlock - 1) / kBlock, blocks_minor = (l.cells_minor + kBlock - 1) / kBlock;
  l.cell_pitch = l.cells_minor + 2;
  l.block_pitch = blocks_minor + 2;
  l.cells.assign(static_cast<std::size_t>(l.cell_pitch) * static_cast<std::size_t>(l.cells_major + 2), -kHole);
  l.blocks.assign(static_cast<std::size_t>(l.block_pitch) * static_cast<std::size_t>(blocks_major + 2), -kHole);
  for (int j = 0; j < cells_y; ++j) {
    for (int i = 0; i < cells_x; ++i) {
      const float a = dsm.node(i, j), b = dsm.node(i + 1, j), c = dsm.node(i, j + 1), d = dsm.node(i + 1, j + 1);
      const bool hole = std::isnan(a) || std::isnan(b) || std::isnan(c) || std::isnan(d);
      const float top = hole ? kHole : std::max(std::max(a, b), std::max(c, d));
      const int m = x_major ? i : j, n = x_major ? j : i;
      l.cells[static_cast<std::size_t>(m + 1) * static_cast<std::size_t>(l.cell_pitch) + static_cast<std::size_t>(n + 1)] = top;
      float& block = l.blocks[static_cast<std::size_t>((m >> kBlockLevel) + 1) * static_cast<std::size_t>(l.block_pitch) +
                              static_cast<std::size_t>((n >> kBlockLevel) + 1)];
      block = std::max(block, top);
    }
  }
  return l;
}

RayCaster::RayCaster(const Dsm& dsm)
    : dsm_(dsm), inv_sx_(1.0 / dsm.sx()), inv_sy_(1.0 / dsm.sy()), x_major_(make_layout(dsm, true)), y_major_(make_layout(dsm, false)) {}

bool RayCaster::meet_cell(int i, int j, float cell_max, const Ray& ray, const Eigen::Vector3d& og, const Eigen::Vector3d& dg,
                          double t0, double t1, CastResult& out) const {
  if (cell_max == std::numeric_limits<float>::infinity()) {  // a hole under the ray
    out = {CastStatus::kNoData, ray.at(t0), t0};
    return true;
  }
  const float corners[4] = {dsm_.node(i, j), dsm_.node(i + 1, j), dsm_.node(i, j + 1), dsm_.node(i + 1, j + 1)};
  double t_hit = 0;
  if (!intersect_cell(i, j, corners, og, dg, t0, t1, t_hit)) return false;
  out = hit_at(ray, t_hit);
  return true;
}

bool RayCaster::set_up(const Ray& ray, double min_range_m, double max_range_m, Setup& s, CastResult& out, CastStats* stats) const {
  const Dsm& d = dsm_;
  s.og = {(ray.origin.x() - d.x0()) * inv_sx_, (ray.origin.y() - d.y0()) * inv_sy_, ray.origin.z()};
  s.dg = {ray.direction.x() * inv_sx_, ray.direction.y() * inv_sy_, ray.direction.z()};
  const Eigen::Vector3d& og = s.og;
  const Eigen::Vector3d& dg = s.dg;
  s.inv = {dg.x() != 0 ? 1.0 / dg.x() : kInf, dg.y() != 0 ? 1.0 / dg.y() : kInf, dg.z() != 0 ? 1.0 / dg.z() : kInf};
  if (!clip_to_grid(d, og, dg, s.inv, min_range_m, max_range_m, s.t_in, s.t_out)) {
    out = {};
    return false;
  }
  const double t_in = s.t_in, t_out = s.t_out;

  // Where the ray starts inside the grid, it must start above the surface (checked on the
  // bilinear patch only when the start is not above the start cell's highest corner).
  const int cells_x = d.width() - 1, cells_y = d.height() - 1;
  // (The clip puts the start inside the grid up to rounding; a hair outside would read as a hole.)
  const double sx = std::clamp(og.x() + t_in * dg.x(), 0.0, static_cast<double>(cells_x));
  const double sy = std::clamp(og.y() + t_in * dg.y(), 0.0, static_cast<double>(cells_y));
  const double sz = og.z() + t_in * dg.z();
  const int si = std::clamp(fast_floor(sx), 0, cells_x - 1), sj = std::clamp(fast_floor(sy), 0, cells_y - 1);
  const float start_max = y_major_.cell(sj, si);
  if (!(sz > start_max)) {
    const double z_surface = d.elevation_grid(sx, sy);
    if (std::isnan(z_surface)) {
      out = {CastStatus::kNoData, ray.at(t_in), t_in};
      return false;
    }
    if (sz < z_surface) {
      out = {t_in == 0 ? CastStatus::kOriginBelowSurface : CastStatus::kNoData, ray.at(t_in), t_in};
      return false;
    }
  }
  if (dg.x() == 0 && dg.y() == 0) {  // straight up or down: one cell
    if (stats) ++stats->iterations;
    if (!(og.z() + (dg.z() < 0 ? t_out : t_in) * dg.z() > start_max)) {
      if (stats) ++stats->cells;
      if (meet_cell(si, sj, start_max, ray, og, dg, t_in, t_out, out)) return false;
    }
    out = miss_at(ray, t_out);
    return false;
  }
  return true;
}

CastResult RayCaster::walk_from(const Ray& ray, const Setup& s, double t_from, CastStats* stats) const {
  if (s.dg.z() < 0) {
    return stats ? walk<true, true>(ray, s.og, s.dg, s.inv, t_from, s.t_out, stats) : walk<false, true>(ray, s.og, s.dg, s.inv, t_from, s.t_out, nullptr);
  }
  return stats ? walk<true, false>(ray, s.og, s.dg, s.inv, t_from, s.t_out, stats) : walk<false, false>(ray, s.og, s.dg, s.inv, t_from, s.t_out, nullptr);
}

CastResult RayCaster::cast_between(const Ray& ray, double min_range_m, double max_range_m, CastStats* stats) const {
  Setup s;
  CastResult r;
  if (!set_up(ray, min_range_m, max_range_m, s, r, stats)) return r;
  return walk_from(ray, s, s.t_in, stats);
}

void RayCaster::cast_bundle(std::span<const Ray> rays, double max_range_m, std::span<CastResult> out, CastStats* stats) const {
  // In chunks, so the rays' set-ups stay on the stack.
  constexpr std::size_t kChunk = 256;
  constexpr uint8_t kDone = 0xff, kAlone = 0xfe;
  const std::size_t n_all = std::min(rays.size(), out.size());
  for (std::size_t first = 0; first < n_all; first += kChunk) {
    const std::size_t n = std::min(kChunk, n_all - first);
    const Ray* r = rays.data() + first;
    CastResult* o = out.data() + first;
    Setup s[kChunk];
    uint8_t part[kChunk];  // the ray's bundle, or kDone / kAlone
    // Every ray is clipped and start-checked alone, as cast() does. The rays still to walk
    // form up to four bundles, one per major axis and direction along it (a tile of pixels
    // can straddle the diagonal); a bundle's rays leave its first ray's origin, the others
    // walk alone.
    Bundle b[4];
    const Ray* lead[4] = {nullptr, nullptr, nullptr, nullptr};
    std::size_t members[4] = {0, 0, 0, 0};
    for (std::size_t k = 0; k < n; ++k) {
      part[k] = kDone;
      if (!set_up(r[k], 0, max_range_m, s[k], o[k], stats)) continue;
      part[k] = kAlone;
      if (!(s[k].t_out > s[k].t_in)) continue;  // a point: nothing to share
      const bool x_major = std::fabs(s[k].dg.x()) >= std::fabs(s[k].dg.y());
      const double dm = x_major ? s[k].dg.x() : s[k].dg.y();
      const int sm = dm > 0 ? 1 : -1;
      const uint8_t c = static_cast<uint8_t>((x_major ? 2 : 0) + (sm > 0 ? 1 : 0));
      Bundle& bc = b[c];
      if (!lead[c]) {
        lead[c] = &r[k];
        bc.x_major = x_major;
        bc.sm = sm;
        bc.om = x_major ? s[k].og.x() : s[k].og.y();
        bc.on = x_major ? s[k].og.y() : s[k].og.x();
        bc.oz = s[k].og.z();
        bc.gn_lo = bc.gz_lo = bc.a_begin = kInf;
        bc.gn_hi = bc.a_end = -kInf;
      } else if (r[k].origin != lead[c]->origin) {
        continue;
      }
      part[k] = c;
      ++members[c];
      const double adm = std::fabs(dm), inv_adm = 1.0 / adm;
      const double gn = (x_major ? s[k].dg.y() : s[k].dg.x()) * inv_adm, gz = s[k].dg.z() * inv_adm;
      bc.gn_lo = std::min(bc.gn_lo, gn);
      bc.gn_hi = std::max(bc.gn_hi, gn);
      bc.gz_lo = std::min(bc.gz_lo, gz);
      bc.a_begin = std::min(bc.a_begin, s[k].t_in * adm);
      bc.a_end = std::max(bc.a_end, s[k].t_out * adm);
    }
    // A bundle of one gains nothing: its ray walks alone.
    std::optional<int> open[4];
    for (int c = 0; c < 4; ++c) {
      if (members[c] > 1) open[c] = open_until(b[c], stats);
    }
    for (std::size_t k = 0; k < n; ++k) {
      if (part[k] == kDone) continue;
      if (part[k] == kAlone || members[part[k]] < 2) {
        o[k] = walk_from(r[k], s[k], s[k].t_in, stats);
        continue;
      }
      // The ray is open up to where it reaches its bundle's edge (computed as the walk computes
      // its column edges), or all the way when no ray of the bundle meets anything.
      const Bundle& bc = b[part[k]];
      const std::optional<int>& edge = open[part[k]];
      const double om = bc.x_major ? s[k].og.x() : s[k].og.y();
      const double inv_m = bc.x_major ? s[k].inv.x() : s[k].inv.y();
      const double t_from = edge ? std::max(s[k].t_in, (static_cast<double>(*edge) - om) * inv_m) : kInf;
      o[k] = t_from < s[k].t_out ? walk_from(r[k], s[k], t_from, stats) : miss_at(r[k], s[k].t_out);
    }
  }
}

std::optional<int> RayCaster::open_until(const Bundle& b, CastStats* stats) const {
  const Layout& l = b.x_major ? x_major_ : y_major_;
  // The bounds are widened by far more than rounding can move a ray (1e-13 cells or metres
  // here), so a ray the bundle passes over is above every node it passes.
  constexpr double kSlack = 1e-6;
  const int blocks_major = (l.cells_major + kBlock - 1) / kBlock;
  const int blocks_minor = (l.cells_minor + kBlock - 1) / kBlock;
  const float* blocks = l.blocks.data() + l.block_pitch + 1;
  const float* cells = l.cells.data() + l.cell_pitch + 1;
  // Over the stretch [a0, a1] of the bundle: the minor cells it may be in, its lowest height.
  struct Span {
    int lo, hi;
    double z_low;
  };
  auto span = [&](double a0, double a1, int units_minor, int level) -> std::optional<Span> {
    const double n_lo = b.on + std::min(a0 * b.gn_lo, a1 * b.gn_lo) - kSlack;
    const double n_hi = b.on + std::max(a0 * b.gn_hi, a1 * b.gn_hi) + kSlack;
    const double cells_minor = static_cast<double>(l.cells_minor);
    if (n_hi < 0 || n_lo > cells_minor) return std::nullopt;  // outside the grid: no ray is walking here
    const int lo = std::max(0, fast_floor(std::max(n_lo, 0.0))) >> level;
    const int hi = std::min(units_minor - 1, fast_floor(std::min(n_hi, cells_minor)) >> level);
    return Span{lo, hi, b.oz + std::min(a0 * b.gz_lo, a1 * b.gz_lo) - kSlack};
  };
  auto clear = [](const float* row, const Span& sp) {
    for (int n = sp.lo; n <= sp.hi; ++n) {
      if (!(sp.z_low > row[n])) return false;
    }
    return true;
  };
  // Grid coordinate of the major axis at distance a, and the distance at a coordinate.
  auto dist = [&](double x) { return (x - b.om) * b.sm; };
  const double x_begin = b.om + b.sm * b.a_begin;
  int bm = fast_floor(x_begin) >> kBlockLevel;
  if (b.sm < 0 && static_cast<double>(bm * kBlock) == x_begin) --bm;  // on an edge going back: the block behind
  for (double a = b.a_begin; a < b.a_end; bm += b.sm) {
    const int near = b.sm > 0 ? bm * kBlock : (bm + 1) * kBlock;
    const double a1 = std::min(b.a_end, dist(near + b.sm * kBlock));
    const double a0 = a;
    a = a1;
    if (stats) ++stats->iterations;
    if (bm < 0 || bm >= blocks_major) continue;
    const auto block_span = span(a0, a1, blocks_minor, kBlockLevel);
    if (!block_span || clear(blocks + static_cast<std::ptrdiff_t>(bm) * l.block_pitch, *block_span)) continue;
    // Some ray may meet a cell of this block column: the bundle's own cell columns.
    for (int k = 0; k < kBlock; ++k) {
      const int cm = b.sm > 0 ? bm * kBlock + k : (bm + 1) * kBlock - 1 - k;
      if (cm < 0 || cm >= l.cells_major) continue;
      const int edge = b.sm > 0 ? cm : cm + 1;  // where the ray enters the column
      const double c0 = std::max(a0, dist(edge)), c1 = std::min(a1, dist(edge + b.sm));
      if (c1 < c0) continue;
      if (stats) ++stats->iterations;
      const auto cell_span = span(c0, c1, l.cells_minor, 0);
      if (!cell_span || clear(cells + static_cast<std::ptrdiff_t>(cm) * l.cell_pitch, *cell_span)) continue;
      return edge;
    }
  }
  return std::nullopt;
}

template <bool kStats, bool kDescending>
CastResult RayCaster::walk(const Ray& ray, const Eigen::Vector3d& og, const Eigen::Vector3d& dg, const Eigen::Vector3d& inv,
                           double t_in, double t_out, CastStats* stats) const {
  // Major axis m (the ray moves at least as far along it as along the minor axis n), so a
  // column one unit wide on m spans at most one unit boundary on n.
  const bool x_major = std::fabs(dg.x()) >= std::fabs(dg.y());
  const Layout& l = x_major ? x_major_ : y_major_;
  const double om = x_major ? og.x() : og.y(), dm = x_major ? dg.x() : dg.y();
  const double on = x_major ? og.y() : og.x(), dn = x_major ? dg.y() : dg.x();
  const double oz = og.z(), dz = dg.z();
  const double inv_m = x_major ? inv.x() : inv.y(), inv_n = x_major ? inv.y() : inv.x();  // dm is never 0 here
  const int sm = dm > 0 ? 1 : -1;
  const double cell_dt = std::fabs(inv_m), block_dt = kBlock * cell_dt;
  // A nudge along the ray (1e-9 cells) decides which column a point on a boundary belongs to.
  const double nudge = 1e-9 * cell_dt;
  const int last_n = l.cells_minor - 1;
  // The ray's lowest height over [t0, t1]: at t1 going down, at t0 going up.
  auto z_low = [&](double t0, double t1) { return oz + (kDescending ? t1 : t0) * dz; };
  // The minor-axis cell at ray parameter t; the ray is inside the grid there up to rounding,
  // so truncation is the floor and only the far edge needs clamping.
  auto minor_cell = [&](double t) { return std::min(static_cast<int>(on + t * dn), last_n); };
  auto major_cell = [&](double t, int lo, int hi) { return std::clamp(fast_floor(om + (t + nudge) * dm), lo, hi); };
  const float* blocks = l.blocks.data() + l.block_pitch + 1;
  const float* cells = l.cells.data() + l.cell_pitch + 1;
  // Cell (major m, minor n), highest corner `top`, over [t0, t1]: true when the cast ends there.
  auto try_cell = [&](int m, int n, float top, double t0, double t1, CastResult& out) {
    if (z_low(t0, t1) > top) return false;
    if constexpr (kStats) ++stats->cells;
    return meet_cell(x_major ? m : n, x_major ? n : m, top, ray, og, dg, t0, t1, out);
  };

  double t = t_in;
  int bm = major_cell(t, 0, l.cells_major - 1) >> kBlockLevel;
  double tb_next = (static_cast<double>((bm + (sm > 0)) * kBlock) - om) * inv_m;
  int na = minor_cell(t) >> kBlockLevel;
  for (;;) {
    if constexpr (kStats) ++stats->iterations;
    const double t_exit = std::min(tb_next, t_out);
    const int nb = minor_cell(t_exit) >> kBlockLevel;
    const float* block_row = blocks + static_cast<std::ptrdiff_t>(bm) * l.block_pitch;
    if (!(z_low(t, t_exit) > std::max(block_row[na], block_row[nb]))) [[unlikely]] {
      // The ray may meet a cell of this block column: the same walk over its cell columns.
      const int first = bm * kBlock;
      int cm = major_cell(t, first, first + kBlock - 1);
      double tc_next = (static_cast<double>(cm + (sm > 0)) - om) * inv_m;
      double tc = t;
      int ja = minor_cell(tc);
      for (;;) {
        if constexpr (kStats) ++stats->iterations;
        const double tc_exit = std::min(tc_next, t_exit);
        const int jb = minor_cell(tc_exit);
        const float* cell_row = cells + static_cast<std::ptrdiff_t>(cm) * l.cell_pitch;
        if (!(z_low(tc, tc_exit) > std::max(cell_row[ja], cell_row[jb]))) [[unlikely]] {
          // Its one or two cells in order along the ray, split where it crosses between them.
          const double t_split = ja == jb ? tc_exit : std::clamp((static_cast<double>(std::max(ja, jb)) - on) * inv_n, tc, tc_exit);
          CastResult r;
          if (try_cell(cm, ja, cell_row[ja], tc, t_split, r)) return r;
          if (jb != ja && try_cell(cm, jb, cell_row[jb], t_split, tc_exit, r)) return r;
        }
        if (tc_exit >= t_exit) break;
        tc = tc_exit;
        ja = jb;
        cm += sm;
        tc_next += cell_dt;
      }
    }
    if (t_exit >= t_out) break;
    t = t_exit;
    na = nb;
    bm += sm;
    tb_next += block_dt;
  }
  return miss_at(ray, t_out);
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
