// livemap-bench ingest and edge-sim: the edge-hub link under load, and a simulated edge unit
// for fault tests and demos without a camera.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <random>
#include <thread>

#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <sqlite3.h>

#include "common/core/log.hpp"
#include "common/core/signals.hpp"
#include "common/core/version.hpp"
#include "common/dds/link.hpp"
#include "edge/outbox/sender.hpp"
#include "edge/provision/site_ca.hpp"
#include "tests/bench/bench.hpp"
#include "tests/support/records.hpp"
#include "tests/support/support.hpp"

namespace livemap::bench {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// A plausible 10 s window that just ended: 1..8 cars at 5..20 m/s.
SegmentObservation synthetic(const std::string& segment, UtcTime now, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  const auto count = static_cast<uint32_t>(1 + u(rng) * 8);
  const auto window = std::chrono::seconds(10);
  const double flow = count * 360.0, speed = 5 + u(rng) * 15;
  return test::segment_observation("", 0, segment, now - window,
                                   {.flow_vph = flow, .speed_mps = speed, .speed_sd_mps = 1 + u(rng) * 2, .count = count,
                                    .window = window, .occupancy = std::min(1.0, flow / (speed * 3.6) / 150)});
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5));
  return v[i];
}

}  // namespace

fs::path self_dir() {
  std::error_code ec;
  return fs::read_symlink("/proc/self/exe", ec).parent_path();
}

// Tests set CYCLONEDDS_URI to the loopback config; run by hand, the bench does the same.
void ensure_loopback_dds() {
  if (!std::getenv("CYCLONEDDS_URI")) {
    setenv("CYCLONEDDS_URI", (std::string("file://") + LIVEMAP_SOURCE_DIR + "/config/dds/loopback.xml").c_str(), 1);
  }
}

namespace {

// One pass of the ingest bench; fills `out` and returns whether every record arrived intact.
bool ingest_pass(const IngestOptions& o, bool secure, int domain, json& out) {
  test::TempDir dir;
  const uint16_t port = test::free_port();
  // With security: a site CA for the run, the hub's identity and one per simulated camera.
  if (secure) {
    const UtcTime now = SystemClock().utc_now();
    if (auto st = provision::init_ca({.dir = dir / "ca", .site = "bench", .now = now}); !st) {
      std::fprintf(stderr, "livemap-bench ingest: %s\n", st.error().message.c_str());
      return false;
    }
    auto hub_id = provision::issue_identity({.ca = dir / "ca", .hub_id = "hub-bench", .out = dir / "sec-hub", .now = now});
    if (!hub_id) {
      std::fprintf(stderr, "livemap-bench ingest: %s\n", hub_id.error().message.c_str());
      return false;
    }
    for (int c = 0; c < o.cameras; ++c) {
      const std::string cam = "bench-" + std::to_string(c);
      if (auto r = provision::issue_identity({.ca = dir / "ca", .camera_id = cam, .out = dir / ("sec-" + cam), .now = now}); !r) {
        std::fprintf(stderr, "livemap-bench ingest: %s\n", r.error().message.c_str());
        return false;
      }
    }
  }
  {
    std::ofstream cfg(dir / "hub.yaml");
    cfg << "id: hub-bench\nsite: {name: bench, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
        << "http: {bind_address: 127.0.0.1, port: " << port << ", threads: 2}\n"
        << "database: {path: " << (dir / "hub.sqlite3").string() << "}\ncameras:\n";
    for (int c = 0; c < o.cameras; ++c) cfg << "  - {id: bench-" << c << "}\n";
    cfg << "ingest: {max_clock_skew_s: 300}\ndds: {domain_id: " << domain
        << (secure ? ", security_dir: " + (dir / "sec-hub").string() : std::string()) << "}\nlog_level: warn\n";
  }
  test::Process hub(self_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  if (!test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, std::chrono::seconds(20))) {
    std::fprintf(stderr, "livemap-bench ingest: the hub did not start (log: %s)\n", test::read_file(dir / "hub.log").c_str());
    return false;
  }

  struct Camera {
    std::string id;
    std::unique_ptr<dds::EdgeLink> link;
    std::vector<int64_t> sent_ns;  // by seq - 1
    std::atomic<uint64_t> sent{0};
    std::mutex mu;
    uint64_t acked = 0;
    std::vector<double> latencies_ms;
  };
  std::vector<std::unique_ptr<Camera>> cams;
  const auto per_camera = static_cast<std::size_t>(o.rate * o.seconds / o.cameras * 1.1 + 1000);
  const auto t0 = std::chrono::steady_clock::now();
  auto ns_since = [t0] { return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count(); };
  std::atomic<int64_t> last_ack_ns{0};
  for (int c = 0; c < o.cameras; ++c) {
    auto cam = std::make_unique<Camera>();
    cam->id = "bench-" + std::to_string(c);
    cam->sent_ns.assign(per_camera, 0);
    Camera* raw = cam.get();
    const dds::SecurityFiles security = secure ? dds::SecurityFiles::in_dir(dir / ("sec-" + cam->id)) : dds::SecurityFiles{};
    auto link = dds::EdgeLink::open({domain, {}, o.write_batch, security}, cam->id, [raw, &ns_since, &last_ack_ns](const HubAck& ack) {
      const int64_t now = ns_since();
      std::lock_guard lock(raw->mu);
      const uint64_t upto = std::min<uint64_t>(ack.acked_seq, raw->sent.load());
      for (uint64_t s = raw->acked + 1; s <= upto; ++s) raw->latencies_ms.push_back((now - raw->sent_ns[s - 1]) / 1e6);
      if (upto > raw->acked) {
        raw->acked = upto;
        last_ack_ns = std::max<int64_t>(last_ack_ns, now);
      }
    });
    if (!link) {
      std::fprintf(stderr, "livemap-bench ingest: %s\n", link.error().message.c_str());
      return false;
    }
    cam->link = std::move(*link);
    if (auto st = cam->link->start(); !st) return false;
    cams.push_back(std::move(cam));
  }
  // Wait until every link sees the hub, so the first records are not published to nobody.
  if (!test::eventually([&] { return std::all_of(cams.begin(), cams.end(), [](auto& c) { return c->link->hub_connected(); }); },
                        std::chrono::seconds(20), std::chrono::milliseconds(20))) {
    std::fprintf(stderr, "livemap-bench ingest: the edges never matched the hub (hub log: %s)\n", test::read_file(dir / "hub.log").c_str());
    return false;
  }

  std::atomic<uint64_t> publish_retries{0};
  const auto start_ns = ns_since();
  std::vector<std::thread> senders;
  const int threads = std::min(o.cameras, 2);
  for (int t = 0; t < threads; ++t) {
    senders.emplace_back([&, t] {
      std::mt19937 rng(static_cast<unsigned>(t + 1));
      const double rate_per_camera = o.rate / o.cameras;
      for (;;) {
        const double elapsed = (ns_since() - start_ns) / 1e9;
        if (elapsed >= o.seconds) break;
        const UtcTime now = SystemClock().utc_now();
        for (int c = t; c < o.cameras; c += threads) {
          Camera& cam = *cams[static_cast<std::size_t>(c)];
          const auto due = std::min<uint64_t>(static_cast<uint64_t>(rate_per_camera * elapsed), cam.sent_ns.size());
          while (cam.sent < due) {
            const uint64_t seq = cam.sent + 1;
            SegmentObservation r = synthetic("seg-" + std::to_string((seq * 7 + static_cast<uint64_t>(c)) % static_cast<uint64_t>(o.segments)), now, rng);
            r.camera_id = cam.id;
            r.seq = seq;
            cam.sent_ns[seq - 1] = ns_since();
            if (!cam.link->publish(r)) {
              ++publish_retries;  // writer full for 100 ms: try this seq again
              break;
            }
            cam.sent = seq;
          }
          cam.link->flush();
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      }
    });
  }
  for (auto& s : senders) s.join();
  const int64_t end_send_ns = ns_since();
  uint64_t sent = 0;
  for (auto& c : cams) sent += c->sent;
  // Bounded well inside the smoke test's timeout, so a missing ack is reported, not waited out.
  const bool all_acked = test::eventually([&] {
    return std::all_of(cams.begin(), cams.end(), [](auto& c) { std::lock_guard l(c->mu); return c->acked == c->sent.load(); });
  }, std::chrono::seconds(60), std::chrono::milliseconds(10));
  if (!all_acked) {
    for (auto& c : cams) {
      std::lock_guard l(c->mu);
      std::fprintf(stderr, "livemap-bench ingest: camera %s sent %llu, acked %llu (hub connected: %d)\n", c->id.c_str(),
                   static_cast<unsigned long long>(c->sent.load()), static_cast<unsigned long long>(c->acked), c->link->hub_connected() ? 1 : 0);
    }
    std::fprintf(stderr, "livemap-bench ingest: metrics after the wait:\n%s\n", test::http_get(port, "/metrics").body.c_str());
  }
  const int64_t final_ack_ns = last_ack_ns.load();
  (void)test::http_get(port, "/metrics");  // the hub still answers after the load
  hub.signal(SIGTERM);
  hub.wait(std::chrono::seconds(30));
  for (auto& c : cams) c->link->stop();

  int64_t persisted = 0, distinct = 0;
  std::string integrity;
  sqlite3* db = nullptr;
  if (sqlite3_open_v2((dir / "hub.sqlite3").c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    auto one = [&](const char* sql) -> std::string {
      sqlite3_stmt* s = nullptr;
      std::string v;
      if (sqlite3_prepare_v2(db, sql, -1, &s, nullptr) == SQLITE_OK && sqlite3_step(s) == SQLITE_ROW) {
        v = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
      }
      sqlite3_finalize(s);
      return v;
    };
    persisted = std::stoll(one("SELECT COUNT(*) FROM segment_observation"));
    distinct = std::stoll(one("SELECT COUNT(*) FROM (SELECT DISTINCT camera_id, seq FROM segment_observation)"));
    integrity = one("PRAGMA integrity_check");
  }
  sqlite3_close(db);

  std::vector<double> lat;
  for (auto& c : cams) lat.insert(lat.end(), c->latencies_ms.begin(), c->latencies_ms.end());
  const double send_s = (end_send_ns - start_ns) / 1e9;
  const double total_s = (std::max(final_ack_ns, end_send_ns) - start_ns) / 1e9;
  out = json{{"bench", "ingest"},
           {"dds_security", secure},
           {"cameras", o.cameras},
           {"segments", o.segments},
           {"target_rate", o.rate},
           {"seconds", o.seconds},
           {"sent", sent},
           {"send_rate", sent / send_s},
           {"acked", lat.size()},
           {"all_acked", all_acked},
           {"persisted", persisted},
           {"distinct_camera_seq", distinct},
           {"lost", static_cast<int64_t>(sent) - distinct},
           {"rows_per_s", persisted / total_s},
           {"drain_after_send_s", (final_ack_ns - end_send_ns) / 1e9},
           {"p50_latency_ms", percentile(lat, 0.50)},
           {"p99_latency_ms", percentile(lat, 0.99)},
           {"max_latency_ms", percentile(lat, 1.0)},
           {"publish_retries", publish_retries.load()},
           {"write_batch", o.write_batch},
           {"integrity_check", integrity}};
  return all_acked && distinct == static_cast<int64_t>(sent) && integrity == "ok";
}

}  // namespace

int run_ingest(const IngestOptions& o) {
  ensure_loopback_dds();
  log::set_level("warn");
  if ((o.security || o.compare_security) && o.cameras > 1) {
    // Cyclone 0.10's access-control plugin holds one local participant's permissions per
    // process, and each camera's identity carries its own: one secured edge per process.
    std::fprintf(stderr, "livemap-bench ingest: with DDS Security the simulated edges share one process, so --cameras must be 1\n");
    return 2;
  }
  const int domain = o.domain >= 0 ? o.domain : test::unique_domain_id();
  json out;
  bool good = true;
  if (o.compare_security) {
    // The same load without and with DDS Security, one after the other in this run.
    json plain, secured;
    good = ingest_pass(o, false, domain, plain);
    good = ingest_pass(o, true, domain, secured) && good;
    const double base = plain.value("rows_per_s", 0.0);
    out = {{"bench", "ingest"},
           {"plain", plain},
           {"secured", secured},
           {"secured_vs_plain_rows_per_s", base > 0 ? secured.value("rows_per_s", 0.0) / base : 0.0},
           {"secured_vs_plain_p99_latency", plain.value("p99_latency_ms", 0.0) > 0
                                                ? secured.value("p99_latency_ms", 0.0) / plain.value("p99_latency_ms", 0.0)
                                                : 0.0}};
  } else {
    good = ingest_pass(o, o.security, domain, out);
  }
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  return good ? 0 : 1;
}

int run_edge_sim(const EdgeSimOptions& o) {
  ensure_loopback_dds();
  TerminationSignals signals;  // before any thread
  SystemClock clock;
  auto log = log::component("bench.edge-sim");
  auto outbox = edge::Outbox::open(o.outbox_dir / (o.camera + ".sqlite3"), o.camera, {.max_records = o.max_records}, clock);
  if (!outbox) {
    std::fprintf(stderr, "edge-sim: %s\n", outbox.error().message.c_str());
    return 1;
  }
  std::unique_ptr<edge::OutboxSender> sender;
  // --link-camera: the link (its partition, its identity's camera) differs from the camera the
  // records name, as a misbehaving unit speaking for another would.
  auto link = dds::EdgeLink::open({o.domain, {}, true, dds::SecurityFiles::in_dir(o.security_dir)},
                                  o.link_camera.empty() ? o.camera : o.link_camera, [&sender](const HubAck& ack) {
    if (sender) sender->on_ack(ack);
  });
  if (!link) {
    std::fprintf(stderr, "edge-sim: %s\n", link.error().message.c_str());
    return 1;
  }
  sender = std::make_unique<edge::OutboxSender>(
      **outbox, **link, clock,
      edge::SenderOptions{.resend_after = from_seconds(o.resend_after_s)});
  if (auto st = (*link)->start(); !st) return 1;
  sender->start();
  {
    // Its geometry: a camera 12 m up over the origin looking straight down the circle its
    // objects drive, covering a 16-gon 40 m across it.
    CameraInfo info{.camera_id = o.camera, .t_sent = clock.utc_now(),
                    .pose = CameraPose{.position_in_site_m = {0, -45, 12}, .yaw_deg = 0, .pitch_deg = -15},
                    .hfov_deg = 90, .vfov_deg = 60, .width_px = 1280, .height_px = 720, .fps = 10, .geometry_hash = 0x5e55};
    for (int k = 0; k < 16; ++k) {
      const double a = 6.283185307179586 * k / 16;
      info.coverage_in_site_m.push_back({40 * std::cos(a), 40 * std::sin(a)});
    }
    info.coverage_area_m2 = 0.5 * 16 * 40 * 40 * std::sin(6.283185307179586 / 16);
    if (auto st = (*link)->publish(info); !st) log->warn("CameraInfo not sent: {}", st.error().message);
  }

  std::atomic<bool> stop{false};
  const auto t_start = std::chrono::steady_clock::now();
  std::thread producer([&] {
    std::mt19937 rng(std::random_device{}());
    std::vector<uint64_t> tracks(static_cast<std::size_t>(o.objects));
    for (auto& t : tracks) t = (static_cast<uint64_t>(rng()) << 32) | rng();
    double produced = 0;
    auto last_health = std::chrono::steady_clock::now() - std::chrono::hours(1);
    auto last_objects = last_health;
    while (!stop) {
      const auto now_mono = std::chrono::steady_clock::now();
      const double elapsed = std::chrono::duration<double>(now_mono - t_start).count();
      if (o.seconds > 0 && elapsed >= o.seconds) break;
      const UtcTime now = clock.utc_now();
      std::vector<edge::ReliableRecord> batch;
      while (produced < o.rate * elapsed) {
        batch.emplace_back(synthetic("seg-" + std::to_string(static_cast<long>(produced) % o.segments), now, rng));
        produced += 1;
      }
      if (!batch.empty()) {
        if (auto st = sender->submit(batch); !st) log->error("outbox: {}", st.error().message);
      }
      if (o.objects > 0 && now_mono - last_objects >= std::chrono::milliseconds(200)) {
        last_objects = now_mono;
        for (std::size_t i = 0; i < tracks.size(); ++i) {
          const double a = elapsed * 0.2 + 6.283 * static_cast<double>(i) / static_cast<double>(tracks.size());
          ObjectState s{.camera_id = o.camera, .track_id = tracks[i], .t_capture = now, .object_class = i % 3 ? ObjectClass::kCar : ObjectClass::kPerson,
                        .position_in_site_m = {30 * std::cos(a), 30 * std::sin(a), 0},
                        .velocity_in_site_mps = {-6 * std::sin(a), 6 * std::cos(a)},
                        .heading_deg = std::fmod(360 + 90 - (a + 1.5708) * 57.2958, 360.0),
                        .length_m = 4.2, .width_m = 1.8, .height_m = 1.5, .confidence = 0.9};
          (void)(*link)->publish(s);
        }
      }
      if (now_mono - last_health >= std::chrono::duration<double>(o.health_period_s)) {
        last_health = now_mono;
        const edge::OutboxStats st = (*outbox)->stats();
        EdgeHealth h{.camera_id = o.camera, .t_sent = now, .state = EdgeState::kRunning, .fps = 10,
                     .frames_total = static_cast<uint64_t>(elapsed * 10), .uptime_s = static_cast<uint64_t>(elapsed),
                     .outbox_depth = static_cast<uint32_t>(st.depth), .last_seq = st.last_seq,
                     .software_version = kVersion, .board = "x86-generic", .outbox_floor_seq = st.floor_seq};
        (void)(*link)->publish(h);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  if (o.seconds > 0) {
    producer.join();
  } else {
    signals.wait();
    stop = true;
    producer.join();
  }
  // Measuring has stopped; keep sending (and heartbeating the outbox floor) until the hub has
  // acknowledged everything, or give up after drain_s.
  const auto drain_until = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.drain_s);
  while ((*outbox)->stats().depth > 0 && std::chrono::steady_clock::now() < drain_until) {
    const edge::OutboxStats st = (*outbox)->stats();
    EdgeHealth h{.camera_id = o.camera, .t_sent = clock.utc_now(), .state = EdgeState::kRunning, .outbox_depth = static_cast<uint32_t>(st.depth),
                 .last_seq = st.last_seq, .software_version = kVersion, .board = "x86-generic", .outbox_floor_seq = st.floor_seq};
    (void)(*link)->publish(h);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  sender->stop();
  (*link)->stop();
  const edge::OutboxStats s = (*outbox)->stats();
  std::printf("%s\n", json{{"camera", o.camera}, {"last_seq", s.last_seq}, {"acked_seq", s.acked_seq}, {"depth", s.depth},
                           {"dropped", s.dropped}, {"first_seq", s.first_seq}}.dump().c_str());
  std::fflush(stdout);
  return 0;
}

}  // namespace livemap::bench
