// livemap-bench infer: the time of one traffic-inference update as the city grows.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>

#include <nlohmann/json.hpp>

#include "hub/infer/district.hpp"
#include "hub/infer/road_model.hpp"
#include "tests/bench/bench.hpp"
#include "tests/support/grid.hpp"

namespace livemap::bench {

namespace infer = hub::infer;

namespace {

// A k×k grid of junctions 150 m apart joined by two-way streets (two directed segments per
// block face), cut to `target` segments. Every junction has up to four ways in and out: the
// loopy, merging and splitting structure of a city centre.
infer::RoadTopology city_grid(int target) {
  const int k = static_cast<int>(std::ceil(std::sqrt(target / 4.0))) + 1;
  infer::RoadTopology t;
  std::vector<std::vector<int>> in(static_cast<std::size_t>(k * k)), out(static_cast<std::size_t>(k * k));
  auto add = [&](int a, int b) {
    if (t.size() >= target) return;
    const int s = t.size();
    t.ids.push_back("s" + std::to_string(s));
    t.index[t.ids.back()] = s;
    t.length_m.push_back(150);
    t.lanes.push_back(1 + (s % 3 == 0));
    out[static_cast<std::size_t>(a)].push_back(s);
    in[static_cast<std::size_t>(b)].push_back(s);
  };
  for (int r = 0; r < k; ++r) {
    for (int c = 0; c < k; ++c) {
      const int a = r * k + c;
      if (c + 1 < k) { add(a, a + 1); add(a + 1, a); }
      if (r + 1 < k) { add(a, a + k); add(a + k, a); }
    }
  }
  t.start_junction.assign(static_cast<std::size_t>(t.size()), -1);
  for (int v = 0; v < k * k; ++v) {
    if (in[static_cast<std::size_t>(v)].empty() || out[static_cast<std::size_t>(v)].empty()) continue;
    infer::Junction j;
    j.node = "n" + std::to_string(v);
    j.in = in[static_cast<std::size_t>(v)];
    j.out = out[static_cast<std::size_t>(v)];
    for (int s : j.out) t.start_junction[static_cast<std::size_t>(s)] = static_cast<int>(t.junctions.size());
    t.junctions.push_back(std::move(j));
  }
  return t;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// The exact update split across `districts` district estimators (hub/infer/district.hpp) on
// the test grid, in one process and one thread, against one estimator over the whole grid:
// each phase's time, the separator's size and the largest difference from the single solve.
Result<nlohmann::json> split_figures(int target, int districts, double observed_share, int repeats) {
  auto graph = hub::RoadGraph::parse_geojson(test::grid_geojson(target, districts), "grid");
  if (!graph) return std::move(graph).error();
  const infer::RoadTopology topo = infer::RoadTopology::from_graph(*graph);
  std::vector<infer::DistrictEstimator> parts;
  for (const std::string& d : graph->districts()) {
    auto g = graph->district_graph(d);
    if (!g) return std::move(g).error();
    auto e = infer::DistrictEstimator::create(*g, d, infer::RoadModelParams{});
    if (!e) return std::move(e).error();
    parts.push_back(std::move(*e));
  }
  infer::RoadEstimator single(topo, infer::RoadModelParams{});
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1), flow(100, 900), speed(4, 14);
  std::vector<double> single_ms, elim_ms, coord_ms, complete_ms;
  double worst = 0;
  int separator = 0;
  using clock = std::chrono::steady_clock;
  auto ms_since = [](clock::time_point t0) { return std::chrono::duration<double, std::milli>(clock::now() - t0).count(); };
  for (int r = 0; r <= repeats; ++r) {
    const UtcTime t = UtcTime::from_ns(int64_t{1'700'000'000} * 1'000'000'000 + int64_t{r} * 60'000'000'000);
    std::map<std::string, infer::SegmentMeasurement> by_id;
    for (int s = 0; s < topo.size(); ++s) {
      if (u(rng) < observed_share) by_id[topo.ids[static_cast<std::size_t>(s)]] = {s, flow(rng), 60, speed(rng), 1.0};
    }
    std::vector<infer::SegmentMeasurement> all;
    for (const auto& [id, m] : by_id) all.push_back(m);
    auto t0 = clock::now();
    auto whole = single.update(t, all);
    if (!whole) return std::move(whole).error();
    const double single_t = ms_since(t0);
    std::vector<std::vector<infer::SegmentMeasurement>> local(parts.size());
    infer::MeasurementSums total;
    for (std::size_t p = 0; p < parts.size(); ++p) {
      for (const auto& [id, m] : by_id) {
        const int s = parts[p].topology().find(id);
        if (s < 0) continue;
        auto lm = m;
        lm.segment = s;
        local[p].push_back(lm);
      }
      total += parts[p].sums(local[p]);
    }
    const infer::WindowPrior prior = infer::window_prior(infer::RoadModelParams{}, total);
    double elim = 0, comp = 0;
    std::vector<infer::DistrictSchur> shares;
    for (std::size_t p = 0; p < parts.size(); ++p) {
      t0 = clock::now();
      auto m = parts[p].eliminate(t, local[p], prior);
      if (!m) return std::move(m).error();
      elim = std::max(elim, ms_since(t0));
      shares.push_back(std::move(*m));
    }
    t0 = clock::now();
    infer::SeparatorSystem fs, ss;
    for (const auto& m : shares) fs.add(m.flow), ss.add(m.speed);
    if (auto st = fs.solve(); !st) return std::move(st).error();
    if (auto st = ss.solve(); !st) return std::move(st).error();
    std::vector<std::pair<infer::SeparatorBelief, infer::SeparatorBelief>> beliefs;
    for (const auto& m : shares) beliefs.emplace_back(*fs.belief(m.flow.keys), *ss.belief(m.speed.keys));
    const double coord = ms_since(t0);
    separator = fs.size();
    for (std::size_t p = 0; p < parts.size(); ++p) {
      t0 = clock::now();
      auto up = parts[p].complete(beliefs[p].first, beliefs[p].second);
      if (!up) return std::move(up).error();
      comp = std::max(comp, ms_since(t0));
      for (int s = 0; s < parts[p].topology().size(); ++s) {
        if (!parts[p].owns(s)) continue;
        const auto& a = up->segments[static_cast<std::size_t>(s)];
        const auto& b = whole->segments[static_cast<std::size_t>(topo.find(parts[p].topology().ids[static_cast<std::size_t>(s)]))];
        for (auto [x, y] : {std::pair{a.flow_vph, b.flow_vph}, std::pair{a.speed_mps, b.speed_mps}, std::pair{a.flow_sd_vph, b.flow_sd_vph},
                            std::pair{a.speed_sd_mps, b.speed_sd_mps}}) {
          worst = std::max(worst, std::fabs(x - y) / std::max(std::fabs(y), 1e-9));
        }
      }
    }
    if (r == 0) continue;  // the first window also analyses every factor's pattern
    single_ms.push_back(single_t);
    elim_ms.push_back(elim);
    coord_ms.push_back(coord);
    complete_ms.push_back(comp);
  }
  const double district_ms = median(elim_ms) + median(complete_ms);
  return nlohmann::json{{"districts", parts.size()}, {"separator", separator}, {"single_ms", median(single_ms)},
                        {"district_eliminate_ms", median(elim_ms)}, {"city_separator_ms", median(coord_ms)},
                        {"district_complete_ms", median(complete_ms)}, {"slowest_district_ms", district_ms},
                        {"ratio_slowest_district_vs_single", median(single_ms) > 0 ? district_ms / median(single_ms) : 0},
                        {"max_rel_diff_vs_single", worst}};
}

}  // namespace

int run_infer(const InferOptions& o) {
  nlohmann::json results = nlohmann::json::array();
  for (int target : o.segments) {
    const infer::RoadTopology topo = city_grid(target);
    std::mt19937 rng(7);
    std::vector<infer::SegmentMeasurement> meas;
    std::uniform_real_distribution<double> flow(100, 900), speed(4, 14);
    for (int s = 0; s < topo.size(); ++s) {
      if (std::uniform_real_distribution<double>(0, 1)(rng) < o.observed_share) {
        meas.push_back({s, flow(rng), 60, speed(rng), 1.0});
      }
    }
    nlohmann::json row{{"segments", topo.size()}, {"junctions", topo.junctions.size()}, {"observed", meas.size()}};
    std::vector<infer::SegmentEstimate> exact_state;
    for (auto method : {infer::SolveMethod::kExact, infer::SolveMethod::kBeliefPropagation}) {
      infer::RoadEstimator est(topo, infer::RoadModelParams{});
      std::vector<double> ms;
      double first_ms = 0;
      infer::RoadUpdate last;
      for (int r = 0; r <= o.repeats; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        auto u = est.update(UtcTime::from_ns(int64_t{1'700'000'000} * 1'000'000'000 + int64_t{r} * 60'000'000'000), meas, method);
        const double dt = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (!u) {
          std::fprintf(stderr, "livemap-bench infer: %s\n", u.error().message.c_str());
          return 1;
        }
        if (r == 0) first_ms = dt; else ms.push_back(dt);
        last = std::move(*u);
      }
      const bool exact = method == infer::SolveMethod::kExact;
      row[exact ? "exact_ms" : "bp_ms"] = median(ms);
      row[exact ? "exact_first_ms" : "bp_first_ms"] = first_ms;  // includes the symbolic analysis
      if (exact) exact_state = last.segments;
      if (!exact) {
        // How far belief propagation's last update is from the exact one.
        double dflow = 0, dspeed = 0, sd_ratio_min = 1e300, sd_ratio_max = 0;
        for (std::size_t s = 0; s < last.segments.size(); ++s) {
          const auto& b = last.segments[s];
          const auto& e = exact_state[s];
          dflow = std::max(dflow, std::fabs(b.flow_vph - e.flow_vph));
          dspeed = std::max(dspeed, std::fabs(b.speed_mps - e.speed_mps));
          if (e.flow_sd_vph > 0) {
            sd_ratio_min = std::min(sd_ratio_min, b.flow_sd_vph / e.flow_sd_vph);
            sd_ratio_max = std::max(sd_ratio_max, b.flow_sd_vph / e.flow_sd_vph);
          }
        }
        row["bp_max_flow_diff_vph"] = dflow;
        row["bp_max_speed_diff_mps"] = dspeed;
        row["bp_flow_sd_ratio_range"] = {sd_ratio_min, sd_ratio_max};
        row["bp_converged"] = last.used_bp;
        row["bp_fell_back"] = last.fell_back;
        row["bp_iterations"] = last.bp_iterations;
      }
    }
    row["ratio_bp_vs_exact"] = row["exact_ms"].get<double>() > 0 ? row["bp_ms"].get<double>() / row["exact_ms"].get<double>() : 0;
    if (o.districts > 1) {
      auto split = split_figures(target, o.districts, o.observed_share, o.repeats);
      if (!split) {
        std::fprintf(stderr, "livemap-bench infer: districts: %s\n", split.error().message.c_str());
        return 1;
      }
      row["split"] = std::move(*split);
      if (!o.json) {
        std::printf("%7d segments in %d districts: %d separator segments; slowest district %.2f ms (eliminate %.2f, complete %.2f), "
                    "city %.2f ms, one estimator %.2f ms; largest difference %.2g\n",
                    topo.size(), o.districts, row["split"]["separator"].get<int>(), row["split"]["slowest_district_ms"].get<double>(),
                    row["split"]["district_eliminate_ms"].get<double>(), row["split"]["district_complete_ms"].get<double>(),
                    row["split"]["city_separator_ms"].get<double>(), row["split"]["single_ms"].get<double>(),
                    row["split"]["max_rel_diff_vs_single"].get<double>());
      }
    }
    if (!o.json) {
      std::printf("%7d segments: exact with variances %9.2f ms (first %9.2f), belief propagation %9.2f ms (%s, %d sweeps; "
                  "means within %.3g veh/h and %.3g m/s of exact, flow sd ×%.2f–%.2f)\n",
                  topo.size(), row["exact_ms"].get<double>(), row["exact_first_ms"].get<double>(), row["bp_ms"].get<double>(),
                  row["bp_converged"].get<bool>() ? "converged" : "fell back to exact", row["bp_iterations"].get<int>(),
                  row["bp_max_flow_diff_vph"].get<double>(), row["bp_max_speed_diff_mps"].get<double>(),
                  row["bp_flow_sd_ratio_range"][0].get<double>(), row["bp_flow_sd_ratio_range"][1].get<double>());
      std::fflush(stdout);
    }
    results.push_back(row);
  }
  if (o.json) std::printf("%s\n", nlohmann::json{{"bench", "infer"}, {"one_update_flow_and_speed", results}}.dump().c_str());
  return 0;
}

}  // namespace livemap::bench
