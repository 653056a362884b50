// livemap-bench federation: district hubs and a city hub (issue 24) as separate processes
// over loopback DDS, against one hub over every camera. Every camera's windows go to its
// district hub and, with the same values, to the single hub; the city's traffic is compared
// with the single hub's segment by segment. Then one district hub is killed: how long until
// the city marks it stale, how its segments' uncertainty grows while the city stands in, how
// long until it is back after a restart, and whether the city stored a state for every window
// meanwhile. Exits 1 when a check fails (the smoke test in the default suite relies on it).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/dds/link.hpp"
#include "hub/api/api.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/store/store.hpp"
#include "tests/bench/bench.hpp"
#include "tests/support/records.hpp"
#include "tests/support/support.hpp"

namespace livemap::bench {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;

namespace {

double wall_s() { return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count(); }

void sleep_until_wall(double t) {
  const double d = t - wall_s();
  if (d > 0) std::this_thread::sleep_for(std::chrono::duration<double>(d));
}

struct Hub {
  std::string name;
  fs::path config, log;
  uint16_t port = 0;
  std::unique_ptr<test::Process> process;
  bool start(std::chrono::seconds timeout = 60s) {
    process = std::make_unique<test::Process>(self_dir() / "livemap-hub", std::vector<std::string>{"--config", config.string()}, log);
    if (test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, timeout)) return true;
    std::fprintf(stderr, "federation: hub %s did not answer /healthz:\n%s\n", name.c_str(), test::read_file(log).c_str());
    return false;
  }
  json get(const std::string& target) const {
    auto r = test::http_get(port, target);
    if (r.status != 200) return json();
    return json::parse(r.body, nullptr, false);
  }
};

struct Camera {
  std::string id;
  int district = 0;
  std::vector<std::string> segments;
  std::unique_ptr<dds::EdgeLink> to_district, to_single;
  uint64_t seq_district = 0, seq_single = 0;
};

// The window index of a traffic snapshot at t: updates run a grace after each period's end.
int64_t window_of(double t, double period, double grace) { return static_cast<int64_t>(std::floor((t - grace) / period + 1e-6)); }

Result<double> parse_iso(const std::string& s) {
  auto t = hub::parse_time(s);
  if (!t) return std::move(t).error();
  return static_cast<double>(t->ms()) / 1000.0;
}

}  // namespace

int run_federation(const FederationOptions& o) {
  ensure_loopback_dds();
  test::TempDir dir;
  const int base = o.domain >= 0 ? o.domain : test::claim_domains(o.districts + 3);
  const int fed_domain = base + o.districts, city_domain = base + o.districts + 1, single_domain = base + o.districts + 2;
  write_grid(dir / "city.geojson", o.segments, o.districts);
  auto graph = hub::RoadGraph::load_geojson(dir / "city.geojson");
  if (!graph) {
    std::fprintf(stderr, "federation: %s\n", graph.error().message.c_str());
    return 1;
  }
  const auto names = graph->districts();
  // Cameras: each measures segments its district owns, spread over the district.
  std::mt19937 rng(17);
  std::vector<Camera> cams;
  std::map<std::string, std::vector<std::string>> owned;
  for (const auto& s : graph->segments()) owned[s.district].push_back(s.id);
  for (int d = 0; d < static_cast<int>(names.size()); ++d) {
    auto pool = owned[names[static_cast<std::size_t>(d)]];
    std::shuffle(pool.begin(), pool.end(), rng);
    for (int c = 0; c < o.cameras_per_district; ++c) {
      Camera cam;
      cam.id = fmt::format("cam-{}-{}", names[static_cast<std::size_t>(d)], c);
      cam.district = d;
      for (int k = 0; k < o.observed_per_camera; ++k) {
        const std::size_t i = static_cast<std::size_t>(c * o.observed_per_camera + k);
        if (i < pool.size()) cam.segments.push_back(pool[i]);
      }
      cams.push_back(std::move(cam));
    }
  }
  // Border cameras: one per district, on its halo segments another district owns (a camera at
  // the border seeing across it), half of them segments the owner's cameras measure too. The
  // owner must take their windows (forwarded over the city domain) and fuse them with its own
  // exactly as the single hub fuses them all.
  std::set<std::string> measured;
  for (const Camera& c : cams) measured.insert(c.segments.begin(), c.segments.end());
  for (int d = 0; d < static_cast<int>(names.size()) && o.border_segments > 0; ++d) {
    auto share = graph->district_graph(names[static_cast<std::size_t>(d)]);
    if (!share) continue;
    std::vector<std::string> shared, alone;
    for (const auto& s : share->segments()) {
      if (s.district == names[static_cast<std::size_t>(d)]) continue;
      (measured.count(s.id) ? shared : alone).push_back(s.id);
    }
    std::shuffle(shared.begin(), shared.end(), rng);
    std::shuffle(alone.begin(), alone.end(), rng);
    Camera cam;
    cam.id = fmt::format("cam-{}-border", names[static_cast<std::size_t>(d)]);
    cam.district = d;
    for (int k = 0; k < o.border_segments; ++k) {
      auto& pool = (k % 2 == 0 && !shared.empty()) || alone.empty() ? shared : alone;
      if (pool.empty()) break;
      cam.segments.push_back(pool.back());
      pool.pop_back();
    }
    cams.push_back(std::move(cam));
  }
  const double grace = std::min(2.0, 0.2 * o.period_s);
  const double timeout = std::max(1.0, 0.3 * o.period_s);
  const std::string site = "site: {name: bench, crs_epsg: 27700, origin: [473600, 171600, 0]}\n";
  const std::string traffic = fmt::format("traffic: {{update_period_s: {}, update_grace_s: {}, store_period_s: {}, max_observation_age_s: {}}}\n",
                                          o.period_s, grace, o.period_s, std::max(10.0, 3 * o.period_s)) +
                              "clouds: {update_period_s: 1, store_period_s: 1}\n";
  // One sky camera per district, at the district's place along the grid: the city's cloud
  // field is theirs, forwarded by their districts.
  auto sky_id = [&](int d) { return fmt::format("sky-{}", names[static_cast<std::size_t>(d)]); };
  auto camera_list = [&](int district) {
    std::string s = "cameras:\n";
    for (const Camera& c : cams) {
      if (district < 0 || c.district == district) s += "  - {id: " + c.id + "}\n";
    }
    if (district >= 0) s += fmt::format("  - {{id: {}, role: sky, position: [{}, 0]}}\n", sky_id(district), 800 * district);
    return s;
  };
  std::vector<Hub> hubs;
  auto add_hub = [&](const std::string& name, int domain, const std::string& extra) {
    Hub h;
    h.name = name;
    h.port = test::free_port();
    h.config = dir / (name + ".yaml");
    h.log = dir / (name + ".log");
    test::write_file(h.config, "id: " + name + "\n" + site + fmt::format("http: {{bind_address: 127.0.0.1, port: {}, rate_limit_per_s: 0, anonymous_scope: objects}}\n", h.port) +
                                   "database: {path: " + (dir / (name + ".sqlite3")).string() + "}\n" + "road_graph: " +
                                   (dir / "city.geojson").string() + "\n" + traffic + "ingest: {max_clock_skew_s: 300}\n" +
                                   fmt::format("dds: {{domain_id: {}}}\n", domain) + extra + "log_level: info\n");
    hubs.push_back(std::move(h));
  };
  add_hub("city", city_domain,
          fmt::format("cameras: []\nfederation: {{role: city, domain_id: {}, stale_after_s: 3, exchange_timeout_s: {}}}\n", fed_domain, timeout));
  for (int d = 0; d < static_cast<int>(names.size()); ++d) {
    add_hub("hub-" + names[static_cast<std::size_t>(d)], base + d,
            camera_list(d) + fmt::format("federation: {{role: district, district: {}, domain_id: {}, exchange_timeout_s: {}}}\n",
                                         names[static_cast<std::size_t>(d)], fed_domain, timeout));
  }
  add_hub("single", single_domain, camera_list(-1));
  // History: --history-days of 15-minute windows of every camera's segments (a daily profile
  // with noise), in the store of every hub that would have received them: each district its
  // own cameras', the city (forwarded) and the single hub all. Every hub fits the model from it
  // at start, so the comparison below holds for fitted parameters, not only the defaults: the
  // districts must solve with the city's fit, the single hub's over the same history.
  if (o.history_days > 0) {
    const int64_t bin_ms = 15 * 60 * 1000;
    const int64_t end_ms = static_cast<int64_t>(wall_s() * 1000) / bin_ms * bin_ms - bin_ms;
    const int64_t n_bins = static_cast<int64_t>(o.history_days * 96);
    std::vector<std::vector<SegmentObservation>> history(cams.size());
    std::mt19937 hrng(29);
    std::normal_distribution<double> noise(0, 1);
    for (std::size_t c = 0; c < cams.size(); ++c) {
      uint64_t seq = 0;
      for (const std::string& seg : cams[c].segments) {
        const double level = std::uniform_real_distribution<double>(200, 900)(hrng);
        for (int64_t k = n_bins; k >= 1; --k) {
          const int64_t start = end_ms - k * bin_ms;
          const double day = std::sin(M_PI * static_cast<double>((start / bin_ms) % 96) / 96.0);
          const double f = std::max(20.0, level * (0.3 + day * day) + 60 * noise(hrng));
          const double v = std::clamp(13.0 - 6 * day * day + noise(hrng), 2.0, 20.0);
          const auto n = static_cast<uint32_t>(std::max(1L, std::lround(f / 4)));
          history[c].push_back(test::segment_observation(
              cams[c].id, ++seq, seg, UtcTime::from_ms(start),
              test::SegmentSpec{.flow_vph = f, .speed_mps = v, .speed_sd_mps = 1.5, .count = n, .window = std::chrono::minutes(15)}));
        }
      }
      cams[c].seq_district = cams[c].seq_single = seq;
    }
    SystemClock clock;
    // One hub's store: its cameras' history (every camera's for the city and the single hub).
    auto seed = [&](std::size_t h) -> Status {
      auto store = hub::open_sqlite_store({.path = dir / (hubs[h].name + ".sqlite3")}, clock);
      if (!store) return std::move(store).error();
      if (auto st = (*store)->start(); !st) return st;
      const bool all = h == 0 || h + 1 == hubs.size();
      for (std::size_t c = 0; c < cams.size(); ++c) {
        if (!all && cams[c].district != static_cast<int>(h) - 1) continue;
        for (const SegmentObservation& r : history[c]) {
          Status st{};
          for (int attempt = 0; attempt < 1000; ++attempt) {  // back-pressure: the store's queue is bounded
            st = (*store)->put(r, hub::Receipt(UtcTime::from_ms(static_cast<int64_t>(wall_s() * 1000))));
            if (st) break;
            std::this_thread::sleep_for(5ms);
          }
          if (!st) return st;
        }
      }
      auto st = (*store)->flush();
      (*store)->stop();
      return st;
    };
    for (std::size_t h = 0; h < hubs.size(); ++h) {
      if (auto st = seed(h); !st) {
        std::fprintf(stderr, "federation: history for %s: %s\n", hubs[h].name.c_str(), st.error().message.c_str());
        return 1;
      }
    }
  }
  for (Hub& h : hubs) {
    if (!h.start()) return 1;
  }
  Hub& city = hubs.front();
  Hub& single = hubs.back();
  for (Camera& c : cams) {
    auto a = dds::EdgeLink::open({.domain_id = base + c.district}, c.id, [](const HubAck&) {});
    auto b = dds::EdgeLink::open({.domain_id = single_domain}, c.id, [](const HubAck&) {});
    if (!a || !b) {
      std::fprintf(stderr, "federation: camera link: %s\n", (a ? b.error() : a.error()).message.c_str());
      return 1;
    }
    c.to_district = std::move(*a);
    c.to_single = std::move(*b);
    (void)c.to_district->start();
    (void)c.to_single->start();
  }
  if (!test::eventually([&] {
        return std::all_of(cams.begin(), cams.end(), [](const Camera& c) { return c.to_district->hub_connected() && c.to_single->hub_connected(); });
      }, 30s)) {
    std::fprintf(stderr, "federation: the cameras' links did not match their hubs\n");
    return 1;
  }
  // The federation solves what one hub solves once every district is on the city's model: a
  // district that took it after the windows began restarted its filters where the single hub's
  // kept going. On a loaded machine a district may discover the city a few windows late.
  const double params_wait_t0 = wall_s();
  if (!test::eventually([&] {
        for (std::size_t h = 1; h + 1 < hubs.size(); ++h) {
          if (!hubs[h].get("/api/v1/federation").value("city_params_used", json()).is_string()) return false;
        }
        return true;
      }, std::chrono::milliseconds(static_cast<int64_t>(std::max(60.0, 6 * o.period_s) * 1000)))) {
    std::fprintf(stderr, "federation: not every district took the city's model parameters\n");
    return 1;
  }
  const double params_wait_s = wall_s() - params_wait_t0;
  // Windows the timing of the exchange disturbed: a district that solved alone (the city's
  // answer came too late), a prior sent before every district's sums, a district the city
  // stood in for. Such a window is not the single hub's solve, by design; on a loaded machine
  // (CI runs tests side by side) a process may be starved for a second or more.
  auto disturbances = [&] {
    int64_t n = 0;
    for (std::size_t h = 1; h + 1 < hubs.size(); ++h) n += hubs[h].get("/api/v1/federation").value("windows_alone", 0);
    const json c = city.get("/api/v1/federation");
    return n + c.value("partial_priors", 0) + c.value("stand_in_windows", 0);
  };
  std::uniform_real_distribution<double> flow(100, 1500);
  std::uniform_real_distribution<double> speed(3, 15);
  // A window ending at k·P for every camera not in `down`, to both hubs; sent a little after
  // the update at k·P + grace, so every hub takes it in the update at (k+1)·P + grace.
  // Each window is the minute up to k·P (sliding when P is shorter): counts of a minute, as an
  // edge's windows carry, rather than the one or two vehicles of a few seconds.
  const double window_s = std::max(o.period_s, 60.0);
  // The down district's cameras keep measuring during its outage; their windows wait in their
  // outboxes (`held`) and go to the district once it is back, as an edge's outbox does.
  std::vector<std::pair<Camera*, SegmentObservation>> held;
  auto publish_window = [&](int64_t k, int down) {
    const UtcTime start = UtcTime::from_ms(static_cast<int64_t>(std::llround((static_cast<double>(k) * o.period_s - window_s) * 1000)));
    const Duration window = from_seconds(window_s);
    for (Camera& c : cams) {
      for (const std::string& s : c.segments) {
        const double f = flow(rng);
        const auto n = static_cast<uint32_t>(std::max(1L, std::lround(f * window_s / 3600.0)));
        const test::SegmentSpec spec{.flow_vph = f, .speed_mps = speed(rng), .speed_sd_mps = 1.5, .count = n, .window = window};
        SegmentObservation r = test::segment_observation(c.id, ++c.seq_district, s, start, spec);
        if (c.district == down) {
          held.emplace_back(&c, std::move(r));
          continue;
        }
        (void)c.to_district->publish(r);
        (void)c.to_single->publish(test::segment_observation(c.id, ++c.seq_single, s, start, spec));
      }
    }
  };
  auto next_boundary = [&] { return static_cast<int64_t>(std::floor(wall_s() / o.period_s)) + 1; };
  int64_t k = 0;
  json report{{"segments", graph->segments().size()}, {"districts", names.size()}, {"cameras", cams.size()},
              {"observed_segments", [&] {
                 std::set<std::string> all;
                 for (const Camera& c : cams) all.insert(c.segments.begin(), c.segments.end());
                 return all.size();
               }()}, {"windows", o.windows}, {"period_s", o.period_s}, {"params_wait_s", params_wait_s}};
  // `o.windows` windows to both, then the city's traffic against the single hub's. A run the
  // exchange's timing disturbed and that differs is run again on new windows (at most three
  // runs); one that differs undisturbed fails at once.
  bool ok = false;
  int attempts = 0, disturbed_runs = 0;
  for (bool again = true; again && attempts < 3;) {
    ++attempts;
    again = false;
    const int64_t disturbed_before = disturbances();
    k = next_boundary();
    sleep_until_wall(static_cast<double>(k) * o.period_s + grace + 0.3 * o.period_s);
    for (int w = 0; w < o.windows; ++w, ++k) {
      publish_window(k, -1);
      sleep_until_wall(static_cast<double>(k + 1) * o.period_s + grace + 0.3 * o.period_s);
    }
    // The update that took the last window: both hubs' snapshots of window k.
    json city_t, single_t;
    const bool both = test::eventually([&] {
      city_t = city.get("/api/v1/traffic");
      single_t = single.get("/api/v1/traffic");
      if (!city_t.is_object() || !single_t.is_object()) return false;
      auto a = parse_iso(city_t.value("t", "")), b = parse_iso(single_t.value("t", ""));
      return a && b && window_of(*a, o.period_s, grace) >= k && window_of(*b, o.period_s, grace) >= k;
    }, std::chrono::milliseconds(static_cast<int64_t>(o.period_s * 3000)));
    const int64_t disturbed = disturbances() - disturbed_before;
    disturbed_runs += disturbed > 0;
    if (!both) {
      std::fprintf(stderr, "federation: no snapshot of window %lld on both hubs\ncity: %s\nsingle: %s\n", static_cast<long long>(k),
                   city_t.dump().c_str(), single_t.dump().c_str());
      break;
    }
    std::map<std::string, json> ref;
    for (const auto& s : single_t["segments"]) ref[s["id"].get<std::string>()] = s;
    double worst[4] = {0, 0, 0, 0};
    int violations = 0, compared = 0, missing = 0;
    const char* keys[4] = {"flow_vph", "speed_mps", "flow_sd_vph", "speed_sd_mps"};
    const double tol[4] = {0.01, 0.01, 0.05, 0.05};
    const double unit[4] = {0.05, 0.005, 0.05, 0.005};  // half the API's rounding
    for (const auto& s : city_t["segments"]) {
      auto it = ref.find(s["id"].get<std::string>());
      if (it == ref.end()) {
        ++missing;
        continue;
      }
      ++compared;
      for (int q = 0; q < 4; ++q) {
        if (!s[keys[q]].is_number() || !it->second[keys[q]].is_number()) {
          ++violations;
          continue;
        }
        const double a = s[keys[q]].get<double>(), b = it->second[keys[q]].get<double>();
        const double err = std::fabs(a - b);
        worst[q] = std::max(worst[q], err / std::max(std::fabs(b), 1e-9));
        if (err > tol[q] * std::fabs(b) + unit[q]) {
          if (++violations <= 5) {
            std::fprintf(stderr, "federation: run %d: segment %s %s: city %g, single hub %g\n", attempts, s["id"].get<std::string>().c_str(),
                         keys[q], a, b);
          }
        }
      }
    }
    missing += static_cast<int>(ref.size()) - compared;
    report["compared_segments"] = compared;
    report["missing_segments"] = missing;
    report["flow_max_rel_err"] = worst[0];
    report["speed_max_rel_err"] = worst[1];
    report["flow_sd_max_rel_err"] = worst[2];
    report["speed_sd_max_rel_err"] = worst[3];
    report["violations"] = violations;
    report["city_observed"] = city_t.value("observed", -1);
    report["single_observed"] = single_t.value("observed", -1);
    report["single_update_ms"] = single_t.value("update_ms", 0.0);
    report["single_model"] = single_t.value("model", json());
    report["city_model"] = city_t.value("model", json());
    ok = violations == 0 && missing == 0 && compared > 0;
    if (!ok && disturbed > 0) {
      std::fprintf(stderr, "federation: run %d: %lld windows disturbed by the exchange's timing; running again\n", attempts,
                   static_cast<long long>(disturbed));
      again = true;
    }
  }
  report["compare_runs"] = attempts;
  report["disturbed_runs"] = disturbed_runs;
  const json fed = city.get("/api/v1/federation");
  report["separator_size"] = fed.value("separator_size", 0);
  report["city_solve_ms"] = fed.value("last_solve_ms", 0.0);
  json dist_ms = json::object();
  for (std::size_t h = 1; h + 1 < hubs.size(); ++h) {
    const json t = hubs[h].get("/api/v1/traffic");
    dist_ms[hubs[h].name] = t.is_object() ? t.value("update_ms", 0.0) : 0.0;
  }
  report["district_update_ms"] = dist_ms;
  // The model both solved with (single_model, city_model above): fitted from the seeded history
  // by the single hub, and by the city, whose fit every district took.
  int districts_on_city_params = 0;
  for (std::size_t h = 1; h + 1 < hubs.size(); ++h) districts_on_city_params += hubs[h].get("/api/v1/federation").value("city_params_fitted", json()).is_string();
  report["districts_on_city_params"] = districts_on_city_params;
  if (o.history_days > 0) {
    const int profiles = report.value("single_model", json::object()).value("segments_with_profile", 0);
    if (profiles == 0 || report.value("city_model", json::object()).value("segments_with_profile", -1) != profiles ||
        districts_on_city_params != static_cast<int>(names.size())) {
      std::fprintf(stderr, "federation: the model was not fitted from the history alike (single %s, city %s, %d districts on the city's)\n",
                   report.value("single_model", json()).dump().c_str(), report.value("city_model", json()).dump().c_str(), districts_on_city_params);
      ok = false;
    }
  }
  // The border cameras' windows each owner took from its neighbours.
  uint64_t border_windows = 0;
  for (std::size_t h = 1; h + 1 < hubs.size(); ++h) border_windows += hubs[h].get("/api/v1/federation").value("border_windows", uint64_t{0});
  report["border_windows"] = border_windows;
  if (o.border_segments > 0 && border_windows == 0) {
    std::fprintf(stderr, "federation: no district took a border camera's window\n");
    ok = false;
  }

  // The city's cloud field: each district's sky camera sends one window to its district hub.
  {
    std::vector<std::unique_ptr<dds::EdgeLink>> sky;
    for (int d = 0; d < static_cast<int>(names.size()); ++d) {
      auto l = dds::EdgeLink::open({.domain_id = base + d}, sky_id(d), [](const HubAck&) {});
      if (!l) {
        std::fprintf(stderr, "federation: sky link: %s\n", l.error().message.c_str());
        return 1;
      }
      (void)(*l)->start();
      sky.push_back(std::move(*l));
    }
    (void)test::eventually([&] { return std::all_of(sky.begin(), sky.end(), [](const auto& l) { return l->hub_connected(); }); }, 20s);
    const UtcTime now = UtcTime::from_ms(static_cast<int64_t>(wall_s() * 1000));
    for (int d = 0; d < static_cast<int>(sky.size()); ++d) {
      SkyObservation obs{.camera_id = sky_id(d), .window_start = now - std::chrono::seconds(60), .seq = 1, .window = std::chrono::seconds(60),
                         .cloud_fraction = 0.2 + 0.2 * d, .cloud_base_m = 1500, .cloud_velocity_mps = {2, 1}};
      for (int i = 0; i < 17; ++i) {
        const double a = 2 * M_PI * i / 17;
        obs.samples.push_back({{800.0 * d + 900 * std::cos(a), 900 * std::sin(a)}, 0.1 + 0.05 * (i % 5) + 0.1 * d});
      }
      (void)sky[static_cast<std::size_t>(d)]->publish(obs);
    }
    json clouds;
    const bool field = test::eventually([&] {
      clouds = city.get("/api/v1/clouds");
      return clouds.is_object() && clouds.value("cameras", 0) == static_cast<int>(names.size());
    }, 20s);
    report["city_cloud_cameras"] = clouds.is_object() ? clouds.value("cameras", 0) : 0;
    report["city_cloud_samples"] = clouds.is_object() ? clouds.value("samples", 0) : 0;
    ok = ok && field && report["city_cloud_samples"].get<int>() == 17 * static_cast<int>(names.size());
    for (auto& l : sky) l->stop();
  }

  // The city's live objects: each district forwards its fused objects, and the city fuses the
  // two districts' views of an object at their border into one. Three people, one of them seen
  // by a camera of d0 and one of d1 (half a metre apart, as two views of one person are), sent
  // to the districts and to the single hub alike: both must show three objects.
  if (names.size() >= 2) {
    Camera* a = nullptr;
    Camera* b = nullptr;
    for (Camera& c : cams) {
      if (c.district == 0 && !a) a = &c;
      if (c.district == 1 && !b) b = &c;
    }
    struct Walker {
      Camera* cam;
      uint64_t track;
      double x, y;
    };
    const std::vector<Walker> walkers{{a, 11, 100.0, 50.0}, {b, 21, 100.3, 49.8}, {a, 12, 400.0, 80.0}, {b, 22, -300.0, 40.0}};
    auto count_objects = [](const json& fc) { return fc.is_object() && fc.contains("features") ? static_cast<int>(fc["features"].size()) : -1; };
    json city_objects, single_objects;
    const double t0 = wall_s();
    bool settled = false;
    while (wall_s() - t0 < 15 && !settled) {
      const double t = wall_s() - t0;
      const UtcTime now = UtcTime::from_ms(static_cast<int64_t>(wall_s() * 1000));
      for (const Walker& w : walkers) {
        ObjectState s{.camera_id = w.cam->id, .track_id = w.track, .t_capture = now, .object_class = ObjectClass::kPerson,
                      .position_in_site_m = {w.x + 1.2 * t, w.y, 0}, .velocity_in_site_mps = {1.2, 0}, .heading_deg = 90,
                      .length_m = 0.5, .width_m = 0.5, .height_m = 1.7, .confidence = 0.9, .segment_id = {},
                      .position_sd = ErrorEllipse{0.5, 0.4, 0}};
        (void)w.cam->to_district->publish(s);
        (void)w.cam->to_single->publish(s);
      }
      std::this_thread::sleep_for(200ms);
      if (t > 3) {
        city_objects = city.get("/api/v1/objects");
        single_objects = single.get("/api/v1/objects");
        settled = count_objects(city_objects) == 3 && count_objects(single_objects) == 3 && t > 5;
      }
    }
    uint64_t forwarded = 0;
    for (std::size_t h = 1; h + 1 < hubs.size(); ++h) forwarded += hubs[h].get("/api/v1/federation").value("objects_forwarded", uint64_t{0});
    report["city_objects"] = count_objects(city_objects);
    report["single_objects"] = count_objects(single_objects);
    report["objects_forwarded"] = forwarded;
    if (!settled) {
      std::fprintf(stderr, "federation: live objects: the city shows %d, the single hub %d, of 3 people (%llu samples forwarded)\n",
                   count_objects(city_objects), count_objects(single_objects), static_cast<unsigned long long>(forwarded));
      ok = false;
    }
  }

  // A district dies: SIGKILL the middle one.
  const int down = static_cast<int>(names.size()) / 2;
  const std::string down_name = names[static_cast<std::size_t>(down)];
  Hub& victim = hubs[static_cast<std::size_t>(1 + down)];
  auto district_live = [&](bool want) {
    const json f = city.get("/api/v1/federation");
    if (!f.is_object()) return false;
    for (const auto& d : f["districts"]) {
      if (d["id"] == down_name) return d["live"].get<bool>() == want;
    }
    return false;
  };
  // The segments the silent district's cameras measured: what their windows told the city
  // is what fades while the district is down (its other segments mostly follow their
  // neighbours, which keep their cameras).
  std::set<std::string> down_observed;
  for (const Camera& c : cams) {
    if (c.district == down) down_observed.insert(c.segments.begin(), c.segments.end());
  }
  auto mean_sd_of_down = [&](bool* stale) {
    const json t = city.get("/api/v1/traffic");
    double sum = 0;
    int n = 0;
    bool all_stale = true;
    for (const auto& s : t["segments"]) {
      const auto* seg = graph->find(s["id"].get<std::string>());
      if (!seg || seg->district != down_name) continue;
      all_stale = all_stale && s.value("stale", false);
      if (!down_observed.count(seg->id)) continue;
      sum += s.value("flow_sd_vph", 0.0);
      ++n;
    }
    if (stale) *stale = n > 0 && all_stale;
    return n ? sum / n : 0.0;
  };
  const double before_sd = mean_sd_of_down(nullptr);
  const double t_kill = wall_s();
  victim.process->signal(SIGKILL);
  (void)victim.process->wait(10s);
  const bool detected = test::eventually([&] { return district_live(false); }, 30s, 50ms);
  const double detect_s = wall_s() - t_kill;
  report["stale_after_s"] = 3;
  report["stale_detected_s"] = detected ? json(detect_s) : json(nullptr);
  ok = ok && detected && detect_s < 10;
  // Windows go on for the other districts; the city stands in for the dead one.
  k = next_boundary();
  const int64_t first_outage = k;
  sleep_until_wall(static_cast<double>(k) * o.period_s + grace + 0.3 * o.period_s);
  json sds = json::array({before_sd});
  bool stale_flags = true;
  for (int w = 0; w < o.outage_windows; ++w, ++k) {
    publish_window(k, down);
    sleep_until_wall(static_cast<double>(k + 1) * o.period_s + grace + 0.3 * o.period_s);
    bool stale = false;
    sds.push_back(mean_sd_of_down(&stale));
    stale_flags = stale_flags && stale;
  }
  bool growing = true;
  for (std::size_t i = 2; i < sds.size(); ++i) growing = growing && sds[i].get<double>() > sds[i - 1].get<double>();
  report["down_district"] = down_name;
  report["down_observed_flow_sd_vph"] = sds;  // before the kill (the cameras' own numbers), then per outage window
  report["down_marked_stale"] = stale_flags;
  ok = ok && stale_flags && growing;
  // Back: restart it on its own database.
  const double t_restart = wall_s();
  if (!victim.start()) return 1;
  const bool back = test::eventually([&] { return district_live(true); }, 30s, 50ms);
  report["back_after_restart_s"] = back ? json(wall_s() - t_restart) : json(nullptr);
  ok = ok && back;
  const int64_t last_outage = k - 1;
  // The outboxes empty into the district that is back; it forwards the windows to the city,
  // whose store then holds every window of the outage.
  for (Camera& c : cams) {
    if (c.district == down) (void)test::eventually([&] { return c.to_district->hub_connected(); }, 20s);
  }
  for (auto& [c, r] : held) (void)c->to_district->publish(r);
  const Camera* down_cam = nullptr;
  for (const Camera& c : cams) {
    if (c.district == down && !c.segments.empty() && c.id.find("-border") == std::string::npos) down_cam = &c;
  }
  int late_at_city = 0;
  if (down_cam) {
    // Every outage window's start must be among the points of one of its segments: the
    // distinct starts (a border camera's windows on the same segment add points of their own).
    std::set<int64_t> expected;
    for (int64_t w = first_outage; w <= last_outage; ++w) {
      expected.insert(std::llround((static_cast<double>(w) * o.period_s - window_s) * 1000));
    }
    const std::string target = "/api/v1/segments/" + down_cam->segments.front() + "/history?step=raw&from=" +
                               std::to_string(*expected.begin()) + "&to=" + std::to_string(*expected.rbegin() + 1);
    (void)test::eventually([&] {
      const json h = city.get(target);
      if (!h.is_object() || !h.contains("points")) return false;
      std::set<int64_t> seen;
      for (const auto& p : h["points"]) {
        if (expected.count(p.value("t_ms", int64_t{-1}))) seen.insert(p["t_ms"].get<int64_t>());
      }
      late_at_city = static_cast<int>(seen.size());
      return late_at_city >= o.outage_windows;
    }, 20s);
  }
  report["outage_windows_of_down_cameras_at_city"] = late_at_city;
  ok = ok && late_at_city == o.outage_windows;
  // Every window of the outage has its state in the city's segment_state (no gaps).
  int gaps = 0;
  json missing_windows = json::array();
  for (int64_t w = first_outage - 1; w <= last_outage; ++w) {
    const double t = static_cast<double>(w) * o.period_s + grace + 0.6 * o.period_s;
    const std::string at = UtcTime::from_ms(static_cast<int64_t>(t * 1000)).iso8601();
    const json s = city.get("/api/v1/traffic?at=" + at);
    auto st = s.is_object() ? parse_iso(s.value("t", "")) : Result<double>(make_error(ErrorCode::kNotFound, "none"));
    if (!st || window_of(*st, o.period_s, grace) != w) {
      ++gaps;
      missing_windows.push_back(at);
    }
  }
  report["outage_windows_stored"] = last_outage - first_outage + 2 - gaps;
  report["rollup_gaps"] = gaps;
  if (gaps) report["gap_times"] = missing_windows;
  ok = ok && gaps == 0;
  report["stand_in_windows"] = city.get("/api/v1/federation").value("stand_in_windows", 0);
  // The city hub dies and comes back: each district replays the windows it received since
  // the city last answered, so the city's store has those of its own outage too.
  {
    const Camera* cam = nullptr;
    for (const Camera& c : cams) {  // a camera of its own district's segments: the only one on its first
      if (c.district != down && !c.segments.empty() && c.id.find("-border") == std::string::npos) cam = &c;
    }
    city.process->signal(SIGKILL);
    (void)city.process->wait(10s);
    constexpr int kCityOutageWindows = 2;
    k = next_boundary();
    const int64_t first_city_outage = k;
    sleep_until_wall(static_cast<double>(k) * o.period_s + grace + 0.3 * o.period_s);
    for (int w = 0; w < kCityOutageWindows; ++w, ++k) {
      publish_window(k, -1);
      if (w + 1 < kCityOutageWindows) sleep_until_wall(static_cast<double>(k + 1) * o.period_s + grace + 0.3 * o.period_s);
    }
    const int64_t last_city_outage = k - 1;
    if (!city.start()) return 1;
    int replayed = 0;
    if (cam) {
      std::set<int64_t> expected;
      for (int64_t w = first_city_outage; w <= last_city_outage; ++w) {
        expected.insert(std::llround((static_cast<double>(w) * o.period_s - window_s) * 1000));
      }
      const std::string target = "/api/v1/segments/" + cam->segments.front() + "/history?step=raw&from=" +
                                 std::to_string(*expected.begin()) + "&to=" + std::to_string(*expected.rbegin() + 1);
      (void)test::eventually([&] {
        const json h = city.get(target);
        if (!h.is_object() || !h.contains("points")) return false;
        std::set<int64_t> seen;
        for (const auto& p : h["points"]) {
          if (expected.count(p.value("t_ms", int64_t{-1}))) seen.insert(p["t_ms"].get<int64_t>());
        }
        replayed = static_cast<int>(seen.size());
        return replayed >= kCityOutageWindows;
      }, 30s);
    }
    report["city_outage_windows_at_city_after_restart"] = replayed;
    ok = ok && replayed == kCityOutageWindows;
  }
  report["ok"] = ok;
  for (Camera& c : cams) {
    c.to_district->stop();
    c.to_single->stop();
  }
  std::printf("%s\n", o.json ? report.dump().c_str() : report.dump(2).c_str());
  if (!ok) {
    for (const Hub& h : hubs) std::fprintf(stderr, "---- %s\n%s\n", h.name.c_str(), test::read_file(h.log).c_str());
  }
  return ok ? 0 : 1;
}

}  // namespace livemap::bench
