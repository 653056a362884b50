// livemap-bench georef: the lookup table, the exact ray cast and the seed's fixed-step march
// on a real DSM, timed in the same run, and both casts' errors against a dense reference.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <span>

#include <nlohmann/json.hpp>

#include "common/geometry/lut.hpp"
#include "common/geometry/raycast.hpp"
#include "tests/bench/bench.hpp"

namespace livemap::bench {

using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Median of `repeats` timings of f (seconds).
template <class F>
double median_time(int repeats, F&& f) {
  std::vector<double> t;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = Clock::now();
    f();
    t.push_back(seconds_since(t0));
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

}  // namespace

int run_georef(const GeorefOptions& o) {
  // The site origin goes to the raster's centre so that float tables keep millimetres.
  config::SiteConfig probe{"bench", 0, {0, 0, 0}, ""};
  auto raw = geo::Dsm::load(o.dsm, probe);
  if (!raw) {
    std::fprintf(stderr, "livemap-bench georef: %s\n", raw.error().message.c_str());
    return 1;
  }
  const Eigen::Vector2d centre = raw->site_from_grid((raw->width() - 1) / 2.0, (raw->height() - 1) / 2.0);
  auto dsm = geo::Dsm::load(o.dsm, {"bench", 0, {centre.x(), centre.y(), 0}, ""});
  if (!dsm) return 1;

  // A camera above the surface at the centre, looking at the surface ahead, 1920x1080.
  const double ground = dsm->elevation(0, 0);
  const Eigen::Vector3d cam_centre(0, 0, (std::isnan(ground) ? dsm->max_z() : ground) + o.camera_height_m);
  const double ahead = o.look_ahead_m;
  const Eigen::Vector3d target(ahead * std::sin(0.35), ahead * std::cos(0.35),
                               dsm->elevation(ahead * std::sin(0.35), ahead * std::cos(0.35)));
  auto pose = geo::look_at(cam_centre, std::isnan(target.z()) ? Eigen::Vector3d(0, 70, ground) : target);
  if (!pose) return 1;
  const geo::CameraModel cam(o.width, o.height, {0.75 * o.width, 0.75 * o.width, o.width / 2.0 - 0.5, o.height / 2.0 - 0.5, 0},
                             {-0.08, 0.01, 0, 0.0005, -0.0003}, *pose);
  const geo::RayCaster caster(*dsm);
  const double max_range = o.max_range_m;
  // The table build casts tiles of pixels as bundles, as the edge unit does.
  const geo::SurfaceCast cast = [&](std::span<const geo::Ray> rs, std::span<geo::CastResult> out) {
    caster.cast_bundle(rs, max_range, out);
  };

  // Lookup-table build: one core (the figure the edge budget is set by) and all cores.
  geo::GeoLut lut;
  const double build_1 = median_time(o.repeats, [&] { lut = geo::GeoLut::build(cam, cast, 1); });
  const double build_n = median_time(o.repeats, [&] { lut = geo::GeoLut::build(cam, cast, 0); });

  // Lookups at random sub-pixel positions.
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> ru(0, o.width - 1), rv(0, o.height - 1);
  std::vector<Eigen::Vector2d> queries(1'000'000);
  for (auto& q : queries) q = {ru(rng), rv(rng)};
  double sink = 0;
  const double lookup_s = median_time(o.repeats, [&] {
    for (const auto& q : queries) {
      if (const auto p = lut.lookup(q.x(), q.y())) sink += p->x();
    }
  });

  // The same number of lookups inside a 64x64 window: a tracked object's neighbourhood,
  // where the table's lines stay in cache (the random case above measures cache misses).
  std::uniform_real_distribution<double> local(0, 63);
  std::vector<Eigen::Vector2d> near_queries(1'000'000);
  for (auto& q : near_queries) q = {o.width / 2.0 + local(rng), o.height / 2.0 + local(rng)};
  const double lookup_warm_s = median_time(o.repeats, [&] {
    for (const auto& q : near_queries) {
      if (const auto p = lut.lookup(q.x(), q.y())) sink += p->x();
    }
  });

  // Timed in turns, exact then march, `repeats` times: the machine's speed drifts (other
  // tenants, frequency), and a ratio taken within one turn cancels most of it. The speedup
  // reported is the median of the per-turn ratios.
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  struct Turns {
    double exact_s = 0, march_s = 0, speedup = 0, lo = 0, hi = 0;
    int exact_hits = 0, march_hits = 0;
  };
  // `exact` and `march` each cast the whole set once and return how many rays hit.
  auto turns_of = [&](auto&& exact, auto&& march) {
    Turns out;
    std::vector<double> exact_t, march_t, ratio;
    for (int rep = 0; rep < std::max(o.repeats, 5); ++rep) {
      auto t0 = Clock::now();
      out.exact_hits = exact();
      exact_t.push_back(seconds_since(t0));
      t0 = Clock::now();
      out.march_hits = march();
      march_t.push_back(seconds_since(t0));
      ratio.push_back(march_t.back() / exact_t.back());
    }
    out.exact_s = median(exact_t);
    out.march_s = median(march_t);
    out.speedup = median(ratio);
    out.lo = *std::min_element(ratio.begin(), ratio.end());
    out.hi = *std::max_element(ratio.begin(), ratio.end());
    return out;
  };
  auto march_all = [&](const std::vector<geo::Ray>& set) {
    int hits = 0;
    for (const auto& r : set) hits += geo::march_seed(*dsm, r, max_range).hit() ? 1 : 0;
    return hits;
  };
  auto in_turns = [&](const std::vector<geo::Ray>& set) {
    return turns_of(
        [&] {
          int hits = 0;
          for (const auto& r : set) hits += caster.cast(r, max_range).hit() ? 1 : 0;
          return hits;
        },
        [&] { return march_all(set); });
  };
  auto per_ray_ns = [](double s, std::size_t n) { return n ? s / static_cast<double>(n) * 1e9 : 0.0; };

  // The exact cast as georeferencing runs it, the table build's way: tiles of kTile x kTile
  // neighbouring pixels at random places (as many rays as `rays`), each tile one bundle;
  // the march over the same rays in the same order. Also the same rays cast one by one.
  constexpr int kTile = geo::GeoLut::kTile;
  std::vector<geo::Ray> tiled;
  std::uniform_real_distribution<double> tu(0, o.width - kTile), tv(0, o.height - kTile);
  while (tiled.size() + kTile * kTile <= static_cast<std::size_t>(std::max(o.rays, kTile * kTile))) {
    const int u0 = static_cast<int>(tu(rng)), v0 = static_cast<int>(tv(rng));
    for (int v = v0; v < v0 + kTile; ++v) {
      for (int u = u0; u < u0 + kTile; ++u) tiled.push_back(cam.ray_through({static_cast<double>(u), static_cast<double>(v)}));
    }
  }
  std::vector<geo::CastResult> bundled(tiled.size());
  auto cast_tiles = [&](geo::CastStats* stats) {
    int hits = 0;
    for (std::size_t k = 0; k < tiled.size(); k += kTile * kTile) {
      const std::span<const geo::Ray> in(tiled.data() + k, kTile * kTile);
      caster.cast_bundle(in, max_range, std::span<geo::CastResult>(bundled.data() + k, kTile * kTile), stats);
    }
    for (const auto& r : bundled) hits += r.hit() ? 1 : 0;
    return hits;
  };
  const Turns tiles = turns_of([&] { return cast_tiles(nullptr); }, [&] { return march_all(tiled); });
  const Turns tiles_alone = in_turns(tiled);
  // The bundles' answers against the same rays cast alone.
  geo::CastStats bundle_work;
  cast_tiles(&bundle_work);
  int bundle_disagreements = 0;
  double bundle_max_diff_m = 0;
  for (std::size_t k = 0; k < tiled.size(); ++k) {
    const auto alone = caster.cast(tiled[k], max_range);
    if (alone.status != bundled[k].status) ++bundle_disagreements;
    bundle_max_diff_m = std::max(bundle_max_diff_m, (alone.point - bundled[k].point).norm());
  }

  // Isolated rays through random pixels, one cast each: nothing shared between neighbours,
  // and the branch predictor sees unrelated rays one after another.
  std::vector<geo::Ray> rays;
  for (int i = 0; i < o.rays; ++i) rays.push_back(cam.ray_through({ru(rng), rv(rng)}));
  const Turns single = in_turns(rays);
  // The same split by what the rays meet: the march's cost grows with the distance it walks
  // (rays that rise over the city walk to the DSM's edge), the exact cast's much less.
  std::vector<geo::Ray> hitting, passing;
  for (const auto& r : rays) (caster.cast(r, max_range).hit() ? hitting : passing).push_back(r);
  const Turns on_hits = hitting.empty() ? Turns{} : in_turns(hitting);
  const Turns on_misses = passing.empty() ? Turns{} : in_turns(passing);

  geo::CastStats work;
  for (const auto& r : rays) caster.cast_between(r, 0, max_range, &work);
  uint64_t march_steps = 0;
  for (const auto& r : rays) march_steps += static_cast<uint64_t>(geo::march_seed(*dsm, r, max_range).range / dsm->spacing());

  // Errors against the dense reference (0.2 % of a cell per step, then bisection).
  double max_exact = 0, max_march = 0, sum_exact = 0, sum_march = 0;
  int compared = 0, march_compared = 0, status_disagreements = 0;
  // On rays spread over all the tiles, the bundles' own answers.
  const std::size_t ref_stride = std::max<std::size_t>(1, tiled.size() / static_cast<std::size_t>(std::max(1, o.reference_rays)));
  for (std::size_t k = 0; k < tiled.size(); k += ref_stride) {
    const auto ref = geo::cast_dense(*dsm, tiled[k], max_range, 0.002);
    const auto& ex = bundled[k];
    if (ref.hit() != ex.hit()) ++status_disagreements;
    if (!ref.hit() || !ex.hit()) continue;
    const double e = (ex.point - ref.point).norm();
    max_exact = std::max(max_exact, e);
    sum_exact += e;
    ++compared;
    const auto m = geo::march_seed(*dsm, tiled[k], max_range);
    if (m.hit()) {
      const double em = (m.point - ref.point).norm();
      max_march = std::max(max_march, em);
      sum_march += em;
      ++march_compared;
    }
  }

  const double n_tiled = static_cast<double>(tiled.size()), n_single = static_cast<double>(rays.size());
  nlohmann::json j{{"bench", "georef"},
                   {"dsm", o.dsm.string()},
                   {"dsm_size", {dsm->width(), dsm->height()}},
                   {"image", {o.width, o.height}},
                   {"camera_height_m", o.camera_height_m},
                   {"look_ahead_m", o.look_ahead_m},
                   {"lut_build_ms", build_1 * 1e3},
                   {"lut_build_all_cores_ms", build_n * 1e3},
                   {"lut_valid_fraction", static_cast<double>(lut.valid_count()) / (static_cast<double>(o.width) * o.height)},
                   {"lut_lookup_ns", lookup_warm_s / static_cast<double>(near_queries.size()) * 1e9},
                   {"lut_lookup_random_ns", lookup_s / static_cast<double>(queries.size()) * 1e9},
                   {"tile", kTile},
                   {"rays", tiled.size()},
                   {"exact_ray_ns", per_ray_ns(tiles.exact_s, tiled.size())},
                   {"march_ray_ns", per_ray_ns(tiles.march_s, tiled.size())},
                   {"speedup_exact_vs_march", tiles.speedup},
                   {"speedup_range", {tiles.lo, tiles.hi}},
                   {"cast_turns", std::max(o.repeats, 5)},
                   {"exact_hits", tiles.exact_hits},
                   {"march_hits", tiles.march_hits},
                   {"bundle_iterations_per_ray", static_cast<double>(bundle_work.iterations) / n_tiled},
                   {"bundle_disagreements", bundle_disagreements},
                   {"bundle_max_diff_m", bundle_max_diff_m},
                   {"tile_rays_alone_ns", per_ray_ns(tiles_alone.exact_s, tiled.size())},
                   {"speedup_tile_rays_alone_vs_march", tiles_alone.speedup},
                   {"single_rays", rays.size()},
                   {"single_exact_ray_ns", per_ray_ns(single.exact_s, rays.size())},
                   {"single_march_ray_ns", per_ray_ns(single.march_s, rays.size())},
                   {"single_speedup_exact_vs_march", single.speedup},
                   {"single_speedup_range", {single.lo, single.hi}},
                   {"single_hit_rays", hitting.size()},
                   {"single_exact_hit_ray_ns", per_ray_ns(on_hits.exact_s, hitting.size())},
                   {"single_march_hit_ray_ns", per_ray_ns(on_hits.march_s, hitting.size())},
                   {"single_speedup_on_hits", on_hits.speedup},
                   {"single_exact_miss_ray_ns", per_ray_ns(on_misses.exact_s, passing.size())},
                   {"single_march_miss_ray_ns", per_ray_ns(on_misses.march_s, passing.size())},
                   {"single_speedup_on_misses", on_misses.speedup},
                   {"single_iterations_per_ray", static_cast<double>(work.iterations) / n_single},
                   {"single_cells_per_ray", static_cast<double>(work.cells) / n_single},
                   {"single_march_steps_per_ray", static_cast<double>(march_steps) / n_single},
                   {"reference_rays_compared", compared},
                   {"hit_status_disagreements", status_disagreements},
                   {"max_err_exact_m", max_exact},
                   {"mean_err_exact_m", compared ? sum_exact / compared : 0},
                   {"max_err_march_m", max_march},
                   {"mean_err_march_m", march_compared ? sum_march / march_compared : 0},
                   {"checksum", sink}};
  if (o.json) {
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("%s\n", j.dump(2).c_str());
  }
  return 0;
}

}  // namespace livemap::bench
