// livemap-bench city: the Athens city demo scored against its simulation's truth. A real
// livemap-hub (temporary database, loopback DDS) and one real livemap-edge per camera config,
// each a simulated camera (source.kind: simulated) running its own copy of the scenario's
// traffic and feeding its detections to the edge's tracker and segment meter; this process
// runs a third copy of the same traffic for the truth. At every traffic update of the hub
// after `settle_s`, each segment the hub infers (no camera saw it) is scored against the
// simulation's Edie flow and space-mean speed over the last `truth_window_s`, and so is the
// network-mean baseline (every unobserved segment given the mean of the hub's observed ones).
#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <map>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "common/config/livemap_config.hpp"
#include "common/core/time.hpp"
#include "edge/sim/scenario.hpp"
#include "tests/bench/bench.hpp"
#include "tests/support/support.hpp"

namespace livemap::bench {
namespace {

using nlohmann::json;

struct SegmentScore {
  std::string status;  // observed / inferred at the last sample
  int samples = 0;
  double truth_flow = 0, hub_flow = 0, flow_abs_err = 0, baseline_flow_abs_err = 0;
  int speed_samples = 0;
  double truth_speed = 0, hub_speed = 0, speed_abs_err = 0, baseline_speed_abs_err = 0;
};

double mean_of(double sum, int n) { return n > 0 ? sum / n : std::nan(""); }
json num(double v, double scale = 1000) { return std::isfinite(v) ? json(std::round(v * scale) / scale) : json(nullptr); }

}  // namespace

int run_city(const CityOptions& o) {
  ensure_loopback_dds();
  const auto fail = [&](const std::string& m) {
    std::fprintf(stderr, "livemap-bench city: %s\n", m.c_str());
    return 1;
  };
  auto scenario = sim::Scenario::load(o.scenario);
  if (!scenario) return fail(scenario.error().message);
  test::TempDir dir;
  const std::filesystem::path cache = o.cache_dir.empty() ? dir / "cache" : o.cache_dir;
  std::filesystem::create_directories(cache);
  const uint16_t port = o.port > 0 ? static_cast<uint16_t>(o.port) : test::free_port();
  const int domain = o.domain >= 0 ? o.domain : 120 + static_cast<int>(getpid() % 100);
  const auto truth_file = o.truth_out.empty() ? dir / "truth.json" : o.truth_out;
  SystemClock clock;
  // Time zero now; the scenario has run warmup_s before it, so the streets are full.
  const UtcTime epoch = UtcTime::from_ms(clock.utc_now().ms() / 1000 * 1000);
  const double epoch_s = static_cast<double>(epoch.ms()) / 1000.0;
  test::Process hub(self_dir() / "livemap-hub",
                    {"--config", o.hub_config.string(), "--set", "database.path=" + (dir / "hub.sqlite3").string(), "--set",
                     fmt::format("http.port={}", port), "--set", "http.rate_limit_per_s=0", "--set", fmt::format("dds.domain_id={}", domain),
                     "--set", "scene.truth_file=" + truth_file.string(), "--set", fmt::format("traffic.update_period_s={}", o.update_period_s),
                     "--set", "log_level=warn"},
                    dir / "hub.log");
  if (!test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, std::chrono::seconds(30))) {
    return fail("the hub did not start: " + test::read_file(dir / "hub.log"));
  }
  std::set<std::string> camera_ids;  // of the processes this run starts
  for (const auto& c : o.cameras) {
    auto cfg = config::load_camera(c, o.camera_overrides);
    if (!cfg) return fail(cfg.error().message);
    camera_ids.insert(cfg->id);
  }
  std::vector<std::unique_ptr<test::Process>> edges;
  for (std::size_t i = 0; i < o.cameras.size(); ++i) {
    std::vector<std::string> args{"--config", o.cameras[i].string(), "--set", fmt::format("source.epoch_unix_s={}", epoch_s), "--set",
                                  "outbox.dir=" + (dir / "outbox").string(), "--set", "georef.cache_dir=" + cache.string(), "--set",
                                  fmt::format("dds.domain_id={}", domain), "--set", "log_level=warn"};
    for (const auto& kv : o.camera_overrides) args.insert(args.end(), {"--set", kv});
    edges.push_back(std::make_unique<test::Process>(self_dir() / "livemap-edge", args, dir / fmt::format("edge-{}.log", i)));
  }
  const auto started = std::chrono::steady_clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(); };
  std::map<std::string, SegmentScore> scores;
  int samples = 0;
  double flow_err = 0, speed_err = 0, base_flow_err = 0, base_speed_err = 0;
  double obs_flow_err = 0, obs_speed_err = 0;
  int flow_n = 0, speed_n = 0, obs_flow_n = 0, obs_speed_n = 0;
  std::size_t last_unobserved = 0, last_observed = 0;
  std::string last_t;
  double next_truth = 0;
  while (elapsed() < o.seconds) {
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    for (std::size_t i = 0; i < edges.size(); ++i) {
      if (!edges[i]->running()) return fail(fmt::format("{} stopped: {}", o.cameras[i].string(), test::read_file(dir / fmt::format("edge-{}.log", i))));
    }
    if (!hub.running()) return fail("the hub stopped: " + test::read_file(dir / "hub.log"));
    const UtcTime now = clock.utc_now();
    (*scenario)->advance_to(now, epoch);
    if (elapsed() >= next_truth) {
      next_truth = elapsed() + 5;
      if (auto st = sim::write_truth(truth_file, *(*scenario)->network, now, o.truth_window_s); !st) return fail(st.error().message);
    }
    if (elapsed() < o.settle_s) continue;
    const auto res = test::http_get(port, "/api/v1/traffic");
    if (res.status != 200) continue;
    const json body = json::parse(res.body, nullptr, false);
    if (body.is_discarded() || !body.contains("segments") || body.value("t", "") == last_t) continue;
    last_t = body.value("t", "");
    // Truth over the window ending now (the update is at most a poll old).
    std::map<std::string, sim::SegmentTruth> truth;
    for (auto& t : (*scenario)->network->truth(o.truth_window_s)) truth.emplace(t.id, t);
    double obs_flow_sum = 0, obs_speed_sum = 0;
    int obs_flows = 0, obs_speeds = 0;
    for (const auto& s : body["segments"]) {
      if (s.value("source", "") != "observed") continue;
      if (s.contains("flow_vph") && s["flow_vph"].is_number()) obs_flow_sum += s["flow_vph"].get<double>(), ++obs_flows;
      if (s.contains("speed_mps") && s["speed_mps"].is_number()) obs_speed_sum += s["speed_mps"].get<double>(), ++obs_speeds;
    }
    if (obs_flows == 0) continue;  // no camera window yet
    const double base_flow = obs_flow_sum / obs_flows;
    const double base_speed = obs_speeds > 0 ? obs_speed_sum / obs_speeds : std::nan("");
    ++samples;
    last_unobserved = last_observed = 0;
    for (const auto& s : body["segments"]) {
      const std::string id = s.value("id", "");
      auto it = truth.find(id);
      if (it == truth.end()) continue;
      const bool observed = s.value("source", "") == "observed";
      (observed ? last_observed : last_unobserved)++;
      auto& sc = scores[id];
      sc.status = observed ? "observed" : "inferred";
      const double tf = it->second.flow_vph(), tv = it->second.speed_mps();
      if (s.contains("flow_vph") && s["flow_vph"].is_number()) {
        const double hf = s["flow_vph"].get<double>();
        ++sc.samples;
        sc.truth_flow += tf;
        sc.hub_flow += hf;
        sc.flow_abs_err += std::fabs(hf - tf);
        sc.baseline_flow_abs_err += std::fabs(base_flow - tf);
        if (observed) {
          obs_flow_err += std::fabs(hf - tf), ++obs_flow_n;
        } else {
          flow_err += std::fabs(hf - tf), base_flow_err += std::fabs(base_flow - tf), ++flow_n;
        }
      }
      if (std::isfinite(tv) && s.contains("speed_mps") && s["speed_mps"].is_number() && std::isfinite(base_speed)) {
        const double hv = s["speed_mps"].get<double>();
        ++sc.speed_samples;
        sc.truth_speed += tv;
        sc.hub_speed += hv;
        sc.speed_abs_err += std::fabs(hv - tv);
        sc.baseline_speed_abs_err += std::fabs(base_speed - tv);
        if (observed) {
          obs_speed_err += std::fabs(hv - tv), ++obs_speed_n;
        } else {
          speed_err += std::fabs(hv - tv), base_speed_err += std::fabs(base_speed - tv), ++speed_n;
        }
      }
    }
  }
  json per = json::array();
  for (const auto& [id, sc] : scores) {
    per.push_back({{"id", id},
                   {"status", sc.status},
                   {"samples", sc.samples},
                   {"truth_flow_vph", num(mean_of(sc.truth_flow, sc.samples), 10)},
                   {"hub_flow_vph", num(mean_of(sc.hub_flow, sc.samples), 10)},
                   {"flow_mae_vph", num(mean_of(sc.flow_abs_err, sc.samples), 10)},
                   {"baseline_flow_mae_vph", num(mean_of(sc.baseline_flow_abs_err, sc.samples), 10)},
                   {"truth_speed_mps", num(mean_of(sc.truth_speed, sc.speed_samples), 100)},
                   {"hub_speed_mps", num(mean_of(sc.hub_speed, sc.speed_samples), 100)},
                   {"speed_mae_mps", num(mean_of(sc.speed_abs_err, sc.speed_samples), 100)},
                   {"baseline_speed_mae_mps", num(mean_of(sc.baseline_speed_abs_err, sc.speed_samples), 100)}});
  }
  json cams = json::array();
  const auto cameras = test::http_get(port, "/api/v1/cameras");
  if (const json c = json::parse(cameras.body, nullptr, false); !c.is_discarded() && c.contains("cameras")) {
    for (const auto& cam : c["cameras"]) {
      if (camera_ids.count(cam.value("id", ""))) cams.push_back({{"id", cam.value("id", "")}, {"online", cam.value("online", false)}});
    }
  }
  for (auto& e : edges) e->signal(SIGTERM);
  for (auto& e : edges) e->wait(std::chrono::seconds(10));
  hub.signal(SIGTERM);
  hub.wait(std::chrono::seconds(10));
  const auto& net = *(*scenario)->network;
  json out{{"bench", "city"},
           {"scenario", (*scenario)->config.name},
           {"seconds", o.seconds},
           {"settle_s", o.settle_s},
           {"truth_window_s", o.truth_window_s},
           {"cameras", o.cameras.size()},
           {"samples", samples},
           {"segments", net.segments().size()},
           {"observed_segments", last_observed},
           {"unobserved_segments", last_unobserved},
           {"vehicles", net.vehicles()},
           {"pedestrians", net.pedestrians()},
           {"unobserved_flow_mae_vph", num(mean_of(flow_err, flow_n), 10)},
           {"unobserved_speed_mae_mps", num(mean_of(speed_err, speed_n), 100)},
           {"baseline_flow_mae_vph", num(mean_of(base_flow_err, flow_n), 10)},
           {"baseline_speed_mae_mps", num(mean_of(base_speed_err, speed_n), 100)},
           {"flow_mae_vs_baseline", num(mean_of(flow_err, flow_n) / mean_of(base_flow_err, flow_n), 1000)},
           {"speed_mae_vs_baseline", num(mean_of(speed_err, speed_n) / mean_of(base_speed_err, speed_n), 1000)},
           {"observed_flow_mae_vph", num(mean_of(obs_flow_err, obs_flow_n), 10)},
           {"observed_speed_mae_mps", num(mean_of(obs_speed_err, obs_speed_n), 100)},
           {"camera_status", cams},
           {"per_segment", per}};
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  if (samples == 0) return fail("no traffic update with a camera window came in " + std::to_string(o.seconds) + " s; hub log: " + test::read_file(dir / "hub.log"));
  return 0;
}

}  // namespace livemap::bench
