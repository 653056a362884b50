// livemap-bench fusion-load: the hub's multi-camera fusion at city load, end to end. A real
// livemap-hub; one DDS participant publishing for every simulated camera, each in its own
// partition as an edge does (one participant per camera would measure Cyclone's discovery,
// not the hub); /api/v1/objects polled as a city client would.
//
// Cameras come in pairs over one 100 m square each: both see the pair's walkers (circling at
// 1.4 m/s), each with its own 0.1 m noise and track ids, so every walker is one fused object
// of two tracks. Each pair also sees a probe that stands still and steps 1 m east or west once
// a second; the time from the capture of a step's first sample to the poll that first shows
// the fused probe on its new side is the latency (it includes up to one polling period).
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <mutex>
#include <random>
#include <thread>

#include <dds/dds.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/dds/adapters.hpp"
#include "common/dds/cyclone.hpp"
#include "common/dds/link.hpp"
#include "common/geometry/crs.hpp"
#include "tests/bench/bench.hpp"
#include "tests/bench/sse_clients.hpp"
#include "tests/support/support.hpp"

namespace livemap::bench {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr double kCell = 100;          // m, one square per pair
constexpr double kRadius = 15;         // walkers' circle
constexpr double kWalk = 1.4;          // m/s
constexpr double kProbeDx = 30, kProbeDy = -40;  // the probe's place in its square
constexpr int kPairsPerRow = 10;

Eigen::Vector2d cell_centre(int pair) { return {(pair % kPairsPerRow) * kCell, (pair / kPairsPerRow) * kCell + kCell}; }

// Writers for every simulated camera in one participant.
struct Loader {
  std::unique_ptr<dds::Participant> participant;
  dds_entity_t object_topic = 0, info_topic = 0, health_topic = 0;
  struct Cam {
    std::string id;
    dds_entity_t objects = 0, info = 0, health = 0;
  };
  std::vector<Cam> cams;

  Status open(int domain, int cameras) {
    auto p = dds::Participant::create(domain, {});
    if (!p) return std::move(p).error();
    participant = std::move(*p);
    auto live = dds::make_qos(dds::TopicQos::kLive), state = dds::make_qos(dds::TopicQos::kState);
    object_topic = dds_create_topic(participant->get(), &livemap_wire_ObjectState_desc, dds::kTopicObjectState, live.get(), nullptr);
    info_topic = dds_create_topic(participant->get(), &livemap_wire_CameraInfo_desc, dds::kTopicCameraInfo, state.get(), nullptr);
    health_topic = dds_create_topic(participant->get(), &livemap_wire_EdgeHealth_desc, dds::kTopicEdgeHealth, state.get(), nullptr);
    if (object_topic < 0 || info_topic < 0 || health_topic < 0) return make_error(ErrorCode::kInternal, "creating the topics");
    for (int c = 0; c < cameras; ++c) {
      Cam cam{.id = "load-" + std::to_string(c)};
      dds_qos_t* pq = dds_create_qos();
      dds_qset_partition1(pq, dds::camera_partition(cam.id).c_str());
      const dds_entity_t pub = dds_create_publisher(participant->get(), pq, nullptr);
      dds_delete_qos(pq);
      cam.objects = dds_create_writer(pub, object_topic, live.get(), nullptr);
      cam.info = dds_create_writer(pub, info_topic, state.get(), nullptr);
      cam.health = dds_create_writer(pub, health_topic, state.get(), nullptr);
      if (pub < 0 || cam.objects < 0 || cam.info < 0 || cam.health < 0) return make_error(ErrorCode::kInternal, "creating the writers of " + cam.id);
      cams.push_back(cam);
    }
    return ok();
  }
  bool matched() const {
    for (const Cam& c : cams) {
      dds_publication_matched_status_t st{};
      if (dds_get_publication_matched_status(c.objects, &st) < 0 || st.current_count == 0) return false;
    }
    return true;
  }
};

}  // namespace

int run_fusion_load(const FusionLoadOptions& o) {
  ensure_loopback_dds();
  if (o.cameras % 2 != 0) {
    std::fprintf(stderr, "livemap-bench fusion-load: --cameras must be even (they come in pairs)\n");
    return 2;
  }
  const int domain = o.domain >= 0 ? o.domain : test::unique_domain_id();
  const int pairs = o.cameras / 2;
  test::TempDir dir;
  const uint16_t port = test::free_port();
  const config::SiteConfig site{.name = "load", .crs_epsg = 27700, .origin_in_crs = {473600, 171600, 0}};
  {
    std::ofstream cfg(dir / "hub.yaml");
    cfg << "id: hub-load\nsite: {name: load, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
        << "http: {bind_address: 127.0.0.1, port: " << port << ", threads: 2, anonymous_scope: objects, rate_limit_per_s: 0}\n"
        << "database: {path: " << (dir / "hub.sqlite3").string() << "}\ncameras:\n";
    for (int c = 0; c < o.cameras; ++c) {
      const Eigen::Vector2d centre = cell_centre(c / 2);
      cfg << "  - {id: load-" << c << ", position: [" << centre.x() << ", " << centre.y() - kCell / 2 << "]}\n";
    }
    cfg << "ingest: {max_clock_skew_s: 300, max_objects_per_camera: " << 4 * o.objects + 10 << "}\ndds: {domain_id: " << domain
        << "}\nlog_level: warn\n";
  }
  test::Process hub(self_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  if (!test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, std::chrono::seconds(20))) {
    std::fprintf(stderr, "livemap-bench fusion-load: the hub did not start (log: %s)\n", test::read_file(dir / "hub.log").c_str());
    return 1;
  }
  Loader loader;
  if (auto st = loader.open(domain, o.cameras); !st) {
    std::fprintf(stderr, "livemap-bench fusion-load: %s\n", st.error().message.c_str());
    return 1;
  }
  if (!test::eventually([&] { return loader.matched(); }, std::chrono::seconds(30), std::chrono::milliseconds(50))) {
    std::fprintf(stderr, "livemap-bench fusion-load: the hub's reader never matched every camera's writer\n");
    return 1;
  }
  SystemClock clock;
  // Each camera's geometry: its pair's square.
  for (int c = 0; c < o.cameras; ++c) {
    const Eigen::Vector2d m = cell_centre(c / 2);
    const double h = kCell / 2;
    CameraInfo info{.camera_id = loader.cams[static_cast<std::size_t>(c)].id, .t_sent = clock.utc_now(),
                    .pose = CameraPose{.position_in_site_m = {m.x(), m.y() - h, 10}, .yaw_deg = 0, .pitch_deg = -20},
                    .hfov_deg = 90, .vfov_deg = 60, .width_px = 1280, .height_px = 720, .fps = 10, .geometry_hash = 1,
                    .coverage_area_m2 = kCell * kCell,
                    .coverage_in_site_m = {{m.x() - h, m.y() - h}, {m.x() + h, m.y() - h}, {m.x() + h, m.y() + h}, {m.x() - h, m.y() + h}}};
    livemap_wire_CameraInfo w;
    dds::WireStorage storage;
    if (dds::to_wire(info, w, storage)) (void)dds_write(loader.cams[static_cast<std::size_t>(c)].info, &w);
  }

  // The probes: pair p's stands at A or B (1 m apart, A west) and switches every second.
  struct Probe {
    Eigen::Vector2d a, b;
    Eigen::Vector2d a_ll, b_ll;
  };
  auto projection = geometry::SiteProjection::create(site);
  if (!projection) return 1;
  const int probes = std::min(pairs, kPairsPerRow);  // one row: one thin bbox holds them all
  std::vector<Probe> probe(static_cast<std::size_t>(probes));
  for (int p = 0; p < probes; ++p) {
    const Eigen::Vector2d base = cell_centre(p) + Eigen::Vector2d(kProbeDx, kProbeDy);
    Probe& q = probe[static_cast<std::size_t>(p)];
    q.a = base;
    q.b = base + Eigen::Vector2d(1, 0);
    q.a_ll = *projection->to_lonlat(q.a);
    q.b_ll = *projection->to_lonlat(q.b);
  }
  // Steps: (probe, step index) → steady time of the step's first published sample.
  std::mutex steps_mu;
  std::map<std::pair<int, int64_t>, Clock::time_point> step_sent;
  std::map<std::pair<int, int64_t>, Clock::time_point> step_seen;

  std::atomic<bool> stop{false}, measuring{false};
  std::atomic<uint64_t> published{0}, publish_failures{0};
  std::atomic<double> behind_max_ms{0};
  const auto t_start = Clock::now();
  std::thread producer([&] {
    std::mt19937_64 rng(7);
    std::normal_distribution<double> noise(0, 0.1);
    const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o.hz));
    auto next = Clock::now();
    auto last_health = Clock::now() - std::chrono::hours(1);
    while (!stop) {
      std::this_thread::sleep_until(next);
      const auto tick = Clock::now();
      const double late_ms = std::chrono::duration<double, std::milli>(tick - next).count();
      if (measuring) behind_max_ms = std::max(behind_max_ms.load(), late_ms);
      next += period;
      if (next < tick) next = tick;  // fell behind: do not burst
      const double t = std::chrono::duration<double>(tick - t_start).count();
      const int64_t step = static_cast<int64_t>(std::floor(t));
      const UtcTime now = clock.utc_now();
      for (int c = 0; c < o.cameras; ++c) {
        const int pair = c / 2;
        const Eigen::Vector2d m = cell_centre(pair);
        auto send = [&](uint64_t track, const Eigen::Vector2d& p, const Eigen::Vector2d& v, ObjectClass cls) {
          ObjectState s{.camera_id = loader.cams[static_cast<std::size_t>(c)].id, .track_id = track, .t_capture = now, .object_class = cls,
                        .position_in_site_m = {p.x() + noise(rng), p.y() + noise(rng), 0}, .velocity_in_site_mps = {v.x(), v.y()},
                        .length_m = 0.5, .width_m = 0.5, .height_m = 1.7, .confidence = 0.9,
                        .position_sd = ErrorEllipse{0.1, 0.1, 0}};
          livemap_wire_ObjectState w;
          if (!dds::to_wire(s, w) || dds_write(loader.cams[static_cast<std::size_t>(c)].objects, &w) < 0) {
            ++publish_failures;
            return;
          }
          ++published;
        };
        for (int k = 0; k < o.objects; ++k) {
          const double a = t * kWalk / kRadius + 6.283185307179586 * k / o.objects;
          const Eigen::Vector2d p = m + kRadius * Eigen::Vector2d(std::cos(a), std::sin(a));
          const Eigen::Vector2d v = kWalk * Eigen::Vector2d(-std::sin(a), std::cos(a));
          // Track ids: distinct per camera, never shared between the pair's two cameras.
          send((static_cast<uint64_t>(c) << 32) | static_cast<uint64_t>(k + 1), p, v, ObjectClass::kPerson);
        }
        if (pair < probes) {
          const Probe& q = probe[static_cast<std::size_t>(pair)];
          // The probe stands still (no velocity to predict with): positions are exact, no noise.
          ObjectState s{.camera_id = loader.cams[static_cast<std::size_t>(c)].id, .track_id = (static_cast<uint64_t>(c) << 32) | 0xffffu,
                        .t_capture = now, .object_class = ObjectClass::kCar,
                        .position_in_site_m = {(step % 2 ? q.b : q.a).x(), (step % 2 ? q.b : q.a).y(), 0},
                        .length_m = 4, .width_m = 1.8, .height_m = 1.5, .confidence = 0.9, .position_sd = ErrorEllipse{0.05, 0.05, 0}};
          livemap_wire_ObjectState w;
          if (dds::to_wire(s, w) && dds_write(loader.cams[static_cast<std::size_t>(c)].objects, &w) >= 0) {
            ++published;
            if (c % 2 == 1 && measuring) {
              std::lock_guard lock(steps_mu);
              step_sent.try_emplace({pair, step}, Clock::now());
            }
          }
        }
      }
      if (tick - last_health >= std::chrono::seconds(1)) {
        last_health = tick;
        for (const auto& cam : loader.cams) {
          livemap_wire_EdgeHealth w;
          if (dds::to_wire(EdgeHealth{.camera_id = cam.id, .t_sent = now, .state = EdgeState::kRunning, .fps = o.hz,
                                      .software_version = "bench", .board = "x86-generic"}, w)) {
            (void)dds_write(cam.health, &w);
          }
        }
      }
    }
  });

  // The poller: the fused probes, through the API a city client uses.
  // The strip along the probes, as a lon/lat box around its four corners (the grid's north is
  // not true north).
  Eigen::Vector2d lo_ll = Eigen::Vector2d::Constant(1e9), hi_ll = Eigen::Vector2d::Constant(-1e9);
  for (const Eigen::Vector2d& corner : std::initializer_list<Eigen::Vector2d>{cell_centre(0) + Eigen::Vector2d(kProbeDx - 5, kProbeDy - 5), cell_centre(0) + Eigen::Vector2d(kProbeDx - 5, kProbeDy + 5),
                                        cell_centre(probes - 1) + Eigen::Vector2d(kProbeDx + 6, kProbeDy - 5),
                                        cell_centre(probes - 1) + Eigen::Vector2d(kProbeDx + 6, kProbeDy + 5)}) {
    const Eigen::Vector2d ll = *projection->to_lonlat(corner);
    lo_ll = lo_ll.cwiseMin(ll);
    hi_ll = hi_ll.cwiseMax(ll);
  }
  const std::string target = fmt::format("/api/v1/objects?bbox={:.7f},{:.7f},{:.7f},{:.7f}", lo_ll.x(), lo_ll.y(), hi_ll.x(), hi_ll.y());
  std::atomic<uint64_t> polls{0}, poll_failures{0};
  std::thread poller([&] {
    const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(o.poll_ms));
    auto next = Clock::now();
    while (!stop) {
      std::this_thread::sleep_until(next);
      next += period;
      const auto r = test::http_get(port, target);
      const auto seen_at = Clock::now();
      if (r.status != 200) {
        if (poll_failures++ == 0) std::fprintf(stderr, "livemap-bench fusion-load: GET %s: %d %s\n", target.c_str(), r.status, r.body.substr(0, 300).c_str());
        continue;
      }
      ++polls;
      const json body = json::parse(r.body, nullptr, false);
      if (!body.is_object() || !body.contains("features")) continue;
      // The side each probe is on now, from the objects nearest it.
      std::vector<int> side(static_cast<std::size_t>(probes), -1);
      for (const auto& f : body["features"]) {
        const auto& c = f["geometry"]["coordinates"];
        const Eigen::Vector2d ll(c[0].get<double>(), c[1].get<double>());
        for (int p = 0; p < probes; ++p) {
          const Probe& q = probe[static_cast<std::size_t>(p)];
          const double da = (ll - q.a_ll).norm(), db = (ll - q.b_ll).norm(), ab = (q.a_ll - q.b_ll).norm();
          if (std::min(da, db) > 2 * ab) continue;
          side[static_cast<std::size_t>(p)] = da < db ? 0 : 1;
        }
      }
      std::lock_guard lock(steps_mu);
      for (const auto& [key, sent] : step_sent) {
        if (step_seen.count(key)) continue;
        const int want = static_cast<int>(key.second % 2);
        if (side[static_cast<std::size_t>(key.first)] == want && seen_at >= sent) step_seen.emplace(key, seen_at);
      }
    }
  });

  std::this_thread::sleep_for(std::chrono::duration<double>(o.warmup_s));
  const double cpu0 = test::cpu_seconds(hub.pid());
  const double updates0 = test::metric(port, "livemap_fusion_updates_total");
  const double fuse_s0 = test::metric(port, "livemap_fusion_update_seconds_total");
  const uint64_t published0 = published.load();
  const auto m0 = Clock::now();
  measuring = true;
  std::this_thread::sleep_for(std::chrono::duration<double>(o.seconds));
  measuring = false;
  const auto m1 = Clock::now();
  const double cpu1 = test::cpu_seconds(hub.pid());
  const double updates1 = test::metric(port, "livemap_fusion_updates_total");
  const double fuse_s1 = test::metric(port, "livemap_fusion_update_seconds_total");
  const double live_objects = test::metric(port, "livemap_live_objects");
  const double rejected_outside = [&] {
    const auto cams = json::parse(test::http_get(port, "/api/v1/cameras").body, nullptr, false);
    double n = 0;
    if (cams.is_object()) {
      for (const auto& c : cams["cameras"]) {
        if (c["fusion"].is_object()) n += c["fusion"].value("refused_outside_coverage", 0.0);
      }
    }
    return n;
  }();
  const uint64_t published1 = published.load();
  // Let the last steps of the window be seen.
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  stop = true;
  producer.join();
  poller.join();
  hub.signal(SIGTERM);
  (void)hub.wait(std::chrono::seconds(10));

  const double wall = std::chrono::duration<double>(m1 - m0).count();
  std::vector<double> latencies;
  int64_t missed = 0;
  {
    std::lock_guard lock(steps_mu);
    for (const auto& [key, sent] : step_sent) {
      if (sent > m1) continue;
      auto it = step_seen.find(key);
      if (it == step_seen.end()) {
        ++missed;
        continue;
      }
      latencies.push_back(std::chrono::duration<double, std::milli>(it->second - sent).count());
    }
  }
  const double updates = updates1 - updates0;
  const double p99 = nearest_rank(latencies, 0.99);
  const double expected_objects = pairs * o.objects + probes;
  const bool good = !latencies.empty() && missed <= static_cast<int64_t>(latencies.size() / 20) && publish_failures == 0 && polls > 0 &&
                    std::abs(live_objects - expected_objects) <= 0.05 * expected_objects + 2;
  json out = {{"bench", "fusion-load"},
              {"ok", good},
              {"cameras", o.cameras},
              {"objects_per_camera", o.objects},
              {"hz", o.hz},
              {"seconds", wall},
              {"object_updates_per_s", static_cast<double>(published1 - published0) / wall},
              {"publisher_late_max_ms", behind_max_ms.load()},
              {"live_objects", live_objects},
              {"expected_objects", expected_objects},
              {"refused_outside_coverage", rejected_outside},
              {"latency_samples", latencies.size()},
              {"missed_steps", missed},
              {"p50_latency_ms", nearest_rank(latencies, 0.5)},
              {"p99_latency_ms", p99},
              {"max_latency_ms", nearest_rank(latencies, 1.0)},
              {"poll_period_ms", o.poll_ms},
              {"polls", polls.load()},
              {"poll_failures", poll_failures.load()},
              {"hub_cpu_cores", (cpu1 - cpu0) / wall},
              {"fusion_updates_per_s", updates / wall},
              {"fusion_update_mean_ms", updates > 0 ? (fuse_s1 - fuse_s0) / updates * 1000 : 0.0},
              {"fusion_share_of_one_core", (fuse_s1 - fuse_s0) / wall}};
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  if (!good) std::fprintf(stderr, "livemap-bench fusion-load: hub log:\n%s\n", test::read_file(dir / "hub.log").c_str());
  return good ? 0 : 1;
}

}  // namespace livemap::bench
