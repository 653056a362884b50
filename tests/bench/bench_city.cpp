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

// Sums over samples of one quantity: the truth, the hub's figure, and the absolute errors of
// the hub and of the baseline.
struct Tally {
  int n = 0;
  double truth = 0, hub = 0, err = 0, base_err = 0;
  void add(double t, double h, double base) {
    ++n;
    truth += t;
    hub += h;
    err += std::fabs(h - t);
    base_err += std::fabs(base - t);
  }
};

struct SegmentScore {
  std::string status;  // observed / inferred at the last sample
  Tally flow, speed;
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
  const int domain = o.domain >= 0 ? o.domain : test::unique_domain_id();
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
  Tally flow, speed, obs_flow, obs_speed;  // unobserved and observed segments, over all samples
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
        sc.flow.add(tf, hf, base_flow);
        (observed ? obs_flow : flow).add(tf, hf, base_flow);
      }
      if (std::isfinite(tv) && s.contains("speed_mps") && s["speed_mps"].is_number() && std::isfinite(base_speed)) {
        const double hv = s["speed_mps"].get<double>();
        sc.speed.add(tv, hv, base_speed);
        (observed ? obs_speed : speed).add(tv, hv, base_speed);
      }
    }
  }
  json per = json::array();
  for (const auto& [id, sc] : scores) {
    per.push_back({{"id", id},
                   {"status", sc.status},
                   {"samples", sc.flow.n},
                   {"truth_flow_vph", num(mean_of(sc.flow.truth, sc.flow.n), 10)},
                   {"hub_flow_vph", num(mean_of(sc.flow.hub, sc.flow.n), 10)},
                   {"flow_mae_vph", num(mean_of(sc.flow.err, sc.flow.n), 10)},
                   {"baseline_flow_mae_vph", num(mean_of(sc.flow.base_err, sc.flow.n), 10)},
                   {"truth_speed_mps", num(mean_of(sc.speed.truth, sc.speed.n), 100)},
                   {"hub_speed_mps", num(mean_of(sc.speed.hub, sc.speed.n), 100)},
                   {"speed_mae_mps", num(mean_of(sc.speed.err, sc.speed.n), 100)},
                   {"baseline_speed_mae_mps", num(mean_of(sc.speed.base_err, sc.speed.n), 100)}});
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
           {"unobserved_flow_mae_vph", num(mean_of(flow.err, flow.n), 10)},
           {"unobserved_speed_mae_mps", num(mean_of(speed.err, speed.n), 100)},
           {"baseline_flow_mae_vph", num(mean_of(flow.base_err, flow.n), 10)},
           {"baseline_speed_mae_mps", num(mean_of(speed.base_err, speed.n), 100)},
           {"flow_mae_vs_baseline", num(flow.err / flow.base_err, 1000)},
           {"speed_mae_vs_baseline", num(speed.err / speed.base_err, 1000)},
           {"observed_flow_mae_vph", num(mean_of(obs_flow.err, obs_flow.n), 10)},
           {"observed_speed_mae_mps", num(mean_of(obs_speed.err, obs_speed.n), 100)},
           {"camera_status", cams},
           {"per_segment", per}};
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  if (samples == 0) return fail("no traffic update with a camera window came in " + std::to_string(o.seconds) + " s; hub log: " + test::read_file(dir / "hub.log"));
  return 0;
}

}  // namespace livemap::bench
