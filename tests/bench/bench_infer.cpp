// livemap-bench infer: the time of one traffic-inference update as the city grows.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include <nlohmann/json.hpp>

#include "hub/infer/road_model.hpp"
#include "tests/bench/bench.hpp"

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
