// livemap-bench capacity: how many cameras one hub holds. A real livemap-hub on a road grid;
// simulated cameras with a street camera's rates (live objects at --hz, a segment window every
// --segment-period, a heartbeat a second, CameraInfo at start), published by a few loader
// processes over loopback DDS (each camera in its own partition, as an edge); live-stream
// clients reading every update. The number of cameras rises by --step, each step held for
// --hold seconds, until the hub falls behind: the p99 time from a segment window's write to
// the hub's acknowledgement (stored on disk) reaches 1 s, a window stays unacknowledged, the
// live objects the hub holds (their mean over the hold) fall 5 % short of those published, or
// a stream client is dropped.
//
// A loader process (the internal `capacity-loader` subcommand) writes one JSON line a second
// to its --out file: the windows it sent and the acks it received that second, with their
// send times, so the parent scores exactly the windows sent inside each step's hold.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>
#include <unordered_map>

#include <Eigen/Core>
#include <dds/dds.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/signals.hpp"
#include "common/dds/adapters.hpp"
#include "common/dds/cyclone.hpp"
#include "common/dds/link.hpp"
#include "tests/bench/bench.hpp"
#include "tests/bench/sse_clients.hpp"
#include "tests/support/records.hpp"
#include "tests/support/support.hpp"

namespace livemap::bench {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr double kCell = 100;   // m: each camera's square
constexpr double kRadius = 20;  // its walkers' circle
constexpr double kWalk = 1.4;   // m/s
constexpr int kCellsPerRow = 32;
constexpr double kIdLife = 45;  // s: a wire track id's life

Eigen::Vector2d cell_centre(int camera) { return {(camera % kCellsPerRow) * kCell, (camera / kCellsPerRow) * kCell + kCell}; }
std::string camera_id(int c) { return "cap-" + std::to_string(c); }
// Camera c's segments of the grid (the grid has at least segments_per_camera per camera).
std::string segment_of(int camera, int k, int per_camera) { return "seg-" + std::to_string(camera * per_camera + k); }

int64_t wall_us() { return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch()).count(); }
int64_t wall_ms() { return wall_us() / 1000; }

// What one loader reported over a time range.
struct LoaderLines {
  std::vector<std::pair<int64_t, double>> acks;  // (send time µs, latency ms) of acknowledged windows
  std::vector<int64_t> sent;                     // send times (µs) of every window
  double late_max_ms = 0;                        // the loader behind its own rate, worst tick
  // Objects published (cumulative) at the last report at or before from and to, and when.
  uint64_t objects_from = 0, objects_to = 0;
  int64_t objects_from_ms = 0, objects_to_ms = 0;
  bool ready = false;
};

LoaderLines read_loader(const fs::path& file, int64_t from_ms, int64_t to_ms) {
  LoaderLines out;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    const json j = json::parse(line, nullptr, false);
    if (!j.is_object()) continue;  // a line still being written
    if (j.value("ready", false)) out.ready = true;
    if (!j.contains("t_ms")) continue;
    const int64_t t = j["t_ms"].get<int64_t>();
    for (const auto& s : j["sent"]) out.sent.push_back(s.get<int64_t>());
    for (const auto& a : j["acks"]) out.acks.emplace_back(a[0].get<int64_t>(), a[1].get<double>());
    if (t >= from_ms && t <= to_ms) out.late_max_ms = std::max(out.late_max_ms, j.value("late_max_ms", 0.0));
    if (j.contains("objects") && t <= from_ms) {
      out.objects_from = j["objects"].get<uint64_t>();
      out.objects_from_ms = t;
    }
    if (j.contains("objects") && t <= to_ms) {
      out.objects_to = j["objects"].get<uint64_t>();
      out.objects_to_ms = t;
    }
  }
  return out;
}

struct Step {
  int cameras = 0;
  bool held = false;
  std::string verdict;  // why it was not held ("" when held)
  double p50_ack_ms = 0, p99_ack_ms = 0, max_ack_ms = 0;
  std::size_t windows = 0, unacked = 0;
  double records_per_s = 0, object_updates_per_s = 0;
  double live_objects = 0, live_objects_min = 0, expected_objects = 0;  // the fused objects' mean and lowest over the hold
  double store_queue_max = 0;
  double stream_dropped = 0;
  double hub_cpu_cores = 0, loader_late_max_ms = 0;
  double fusion_update_mean_ms = 0;
  json to_json() const {
    return {{"cameras", cameras},
            {"held", held},
            {"verdict", verdict},
            {"p50_ack_latency_ms", p50_ack_ms},
            {"p99_ack_latency_ms", p99_ack_ms},
            {"max_ack_latency_ms", max_ack_ms},
            {"windows", windows},
            {"unacked", unacked},
            {"records_per_s", records_per_s},
            {"object_updates_per_s", object_updates_per_s},
            {"live_objects", live_objects},
            {"live_objects_min", live_objects_min},
            {"expected_objects", expected_objects},
            {"store_queue_max", store_queue_max},
            {"stream_dropped_clients", stream_dropped},
            {"hub_cpu_cores", hub_cpu_cores},
            {"loader_late_max_ms", loader_late_max_ms},
            {"fusion_update_mean_ms", fusion_update_mean_ms}};
  }
};

}  // namespace

// ---- one loader process --------------------------------------------------------------------

int run_capacity_loader(const CapacityLoaderOptions& o) {
  ensure_loopback_dds();
  TerminationSignals signals;  // before any thread
  std::atomic<bool> terminated{false};
  std::thread waiter([&] {
    signals.wait();
    terminated = true;
  });
  waiter.detach();  // the process ends on return; a signal only sets the flag
  auto p = dds::Participant::create(o.domain, {});
  if (!p) {
    std::fprintf(stderr, "capacity-loader: %s\n", p.error().message.c_str());
    return 1;
  }
  auto participant = std::move(*p);
  const dds_entity_t pp = participant->get();
  auto live = dds::make_qos(dds::TopicQos::kLive), state = dds::make_qos(dds::TopicQos::kState), event = dds::make_qos(dds::TopicQos::kEvent);
  const dds_entity_t object_topic = dds_create_topic(pp, &livemap_wire_ObjectState_desc, dds::kTopicObjectState, live.get(), nullptr);
  const dds_entity_t segment_topic = dds_create_topic(pp, &livemap_wire_SegmentObservation_desc, dds::kTopicSegmentObservation, event.get(), nullptr);
  const dds_entity_t info_topic = dds_create_topic(pp, &livemap_wire_CameraInfo_desc, dds::kTopicCameraInfo, state.get(), nullptr);
  const dds_entity_t health_topic = dds_create_topic(pp, &livemap_wire_EdgeHealth_desc, dds::kTopicEdgeHealth, state.get(), nullptr);
  const dds_entity_t ack_topic = dds_create_topic(pp, &livemap_wire_HubAck_desc, dds::kTopicHubAck, state.get(), nullptr);
  if (object_topic < 0 || segment_topic < 0 || info_topic < 0 || health_topic < 0 || ack_topic < 0) {
    std::fprintf(stderr, "capacity-loader: creating the topics failed\n");
    return 1;
  }
  struct Cam {
    int index = 0;
    std::string id;
    dds_entity_t objects = 0, segments = 0, info = 0, health = 0;
    uint64_t seq = 0;
    double phase_s = 0;           // its windows end at phase + k · period
    int64_t next_window = 0;      // k of the next window
    std::map<uint64_t, int64_t> pending;  // seq → wall µs sent
    uint64_t acked = 0;
    // Each object's wire track id, rotated to a new random one every kIdLife s (staggered), as
    // an edge does for privacy (the hub retires ids older than hub_privacy.max_track_id_age_s).
    std::vector<uint64_t> track_ids;
    std::vector<double> id_since;
  };
  std::vector<Cam> cams;
  std::unordered_map<std::string, std::size_t> by_id;
  std::mt19937_64 rng(static_cast<uint64_t>(o.first) * 7919 + 1);
  for (int c = o.first; c < o.first + o.count; ++c) {
    Cam cam{.index = c, .id = camera_id(c)};
    dds_qos_t* pq = dds_create_qos();
    dds_qset_partition1(pq, dds::camera_partition(cam.id).c_str());
    const dds_entity_t pub = dds_create_publisher(pp, pq, nullptr);
    dds_delete_qos(pq);
    cam.objects = dds_create_writer(pub, object_topic, live.get(), nullptr);
    cam.segments = dds_create_writer(pub, segment_topic, event.get(), nullptr);
    cam.info = dds_create_writer(pub, info_topic, state.get(), nullptr);
    cam.health = dds_create_writer(pub, health_topic, state.get(), nullptr);
    if (pub < 0 || cam.objects < 0 || cam.segments < 0 || cam.info < 0 || cam.health < 0) {
      std::fprintf(stderr, "capacity-loader: creating the writers of %s failed\n", cam.id.c_str());
      return 1;
    }
    cam.phase_s = std::uniform_real_distribution<double>(0, o.segment_period_s)(rng);
    for (int k = 0; k < o.objects; ++k) {
      cam.track_ids.push_back(rng());
      cam.id_since.push_back(-std::uniform_real_distribution<double>(0, kIdLife)(rng));  // rotations spread over cameras and objects
    }
    by_id.emplace(cam.id, cams.size());
    cams.push_back(std::move(cam));
  }
  dds_qos_t* sq = dds_create_qos();
  dds_qset_partition1(sq, dds::kAckPartition);
  const dds_entity_t sub = dds_create_subscriber(pp, sq, nullptr);
  dds_delete_qos(sq);
  const dds_entity_t ack_reader = dds_create_reader(sub, ack_topic, state.get(), nullptr);
  if (sub < 0 || ack_reader < 0) {
    std::fprintf(stderr, "capacity-loader: creating the ack reader failed\n");
    return 1;
  }
  // Wait for the hub to match every writer (windows written before would be lost to it).
  const auto match_deadline = Clock::now() + std::chrono::seconds(60);
  for (;;) {
    bool all = true;
    for (const Cam& c : cams) {
      dds_publication_matched_status_t a{}, b{};
      if (dds_get_publication_matched_status(c.objects, &a) < 0 || a.current_count == 0 ||
          dds_get_publication_matched_status(c.segments, &b) < 0 || b.current_count == 0) {
        all = false;
        break;
      }
    }
    if (all) break;
    if (Clock::now() > match_deadline || terminated) {
      std::fprintf(stderr, "capacity-loader: the hub never matched every camera's writers\n");
      return 1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::ofstream out(o.out, std::ios::app);
  out << json{{"ready", true}, {"t_ms", wall_ms()}, {"sent", json::array()}, {"acks", json::array()}}.dump() << "\n" << std::flush;

  SystemClock clock;
  std::mutex mu;  // cams' pending/acked, and the second's report
  json second_sent = json::array(), second_acks = json::array();
  for (const Cam& cam : cams) {
    const Eigen::Vector2d m = cell_centre(cam.index);
    const double h = kCell / 2;
    CameraInfo info{.camera_id = cam.id, .t_sent = clock.utc_now(),
                    .pose = CameraPose{.position_in_site_m = {m.x(), m.y() - h, 10}, .yaw_deg = 0, .pitch_deg = -20},
                    .hfov_deg = 90, .vfov_deg = 60, .width_px = 1280, .height_px = 720, .fps = 10, .geometry_hash = 1,
                    .coverage_area_m2 = kCell * kCell,
                    .coverage_in_site_m = {{m.x() - h, m.y() - h}, {m.x() + h, m.y() - h}, {m.x() + h, m.y() + h}, {m.x() - h, m.y() + h}}};
    livemap_wire_CameraInfo w;
    dds::WireStorage storage;
    if (dds::to_wire(info, w, storage)) (void)dds_write(cam.info, &w);
  }

  // Acks on their own thread, so that their latency does not include the publishing tick.
  std::atomic<bool> stop{false};
  std::thread acker([&] {
    const dds_entity_t ws = dds_create_waitset(pp);
    const dds_entity_t rc = dds_create_readcondition(ack_reader, DDS_ANY_STATE);
    dds_waitset_attach(ws, rc, 0);
    std::array<void*, 64> samples{};
    std::array<dds_sample_info_t, 64> infos{};
    while (!stop) {
      dds_attach_t triggered;
      (void)dds_waitset_wait(ws, &triggered, 1, DDS_MSECS(200));
      for (;;) {
        samples[0] = nullptr;
        const dds_return_t n = dds_take(ack_reader, samples.data(), infos.data(), samples.size(), samples.size());
        if (n <= 0) break;
        const int64_t now = wall_us();
        std::lock_guard lock(mu);
        for (dds_return_t i = 0; i < n; ++i) {
          if (!infos[static_cast<std::size_t>(i)].valid_data) continue;
          auto ack = dds::from_wire(*static_cast<const livemap_wire_HubAck*>(samples[static_cast<std::size_t>(i)]));
          if (!ack) continue;
          auto it = by_id.find(ack->camera_id);
          if (it == by_id.end()) continue;
          Cam& cam = cams[it->second];
          for (auto q = cam.pending.begin(); q != cam.pending.end() && q->first <= ack->acked_seq;) {
            second_acks.push_back({q->second, static_cast<double>(now - q->second) / 1000});
            q = cam.pending.erase(q);
          }
          cam.acked = std::max(cam.acked, ack->acked_seq);
        }
        dds_return_loan(ack_reader, samples.data(), n);
      }
    }
    dds_delete(ws);
  });

  std::normal_distribution<double> noise(0, 0.1);
  std::uniform_real_distribution<double> u(0, 1);
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o.hz));
  const auto t_start = Clock::now();
  auto next = t_start;
  auto last_health = t_start - std::chrono::hours(1);
  auto last_report = t_start;
  double late_max = 0;
  uint64_t objects_sent = 0;
  const auto end = o.seconds > 0 ? t_start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.seconds))
                                 : Clock::time_point::max();
  while (!terminated && Clock::now() < end) {
    std::this_thread::sleep_until(next);
    const auto tick = Clock::now();
    late_max = std::max(late_max, std::chrono::duration<double, std::milli>(tick - next).count());
    next += period;
    if (next < tick) next = tick;  // behind: no burst
    const double t = std::chrono::duration<double>(tick - t_start).count();
    const UtcTime now = clock.utc_now();
    for (Cam& cam : cams) {
      const Eigen::Vector2d m = cell_centre(cam.index);
      for (int k = 0; k < o.objects; ++k) {
        const double a = t * kWalk / kRadius + 6.283185307179586 * k / o.objects;
        const bool car = k % 4 == 0;
        const auto kk = static_cast<std::size_t>(k);
        if (t - cam.id_since[kk] >= kIdLife) {
          // The old id: unregistered, as an edge retires an ended track.
          ObjectState gone{.camera_id = cam.id, .track_id = cam.track_ids[kk]};
          livemap_wire_ObjectState g;
          if (dds::to_wire(gone, g)) (void)dds_unregister_instance(cam.objects, &g);
          cam.track_ids[kk] = rng();
          cam.id_since[kk] = t;
        }
        ObjectState s{.camera_id = cam.id, .track_id = cam.track_ids[kk], .t_capture = now, .object_class = car ? ObjectClass::kCar : ObjectClass::kPerson,
                      .position_in_site_m = {m.x() + kRadius * std::cos(a) + noise(rng), m.y() + kRadius * std::sin(a) + noise(rng), 0},
                      .velocity_in_site_mps = {-kWalk * std::sin(a), kWalk * std::cos(a)},
                      .length_m = car ? 4.2 : 0.5, .width_m = car ? 1.8 : 0.5, .height_m = car ? 1.5 : 1.7, .confidence = 0.9, .position_sd = ErrorEllipse{0.3, 0.2, 0}};
        livemap_wire_ObjectState w;
        if (dds::to_wire(s, w) && dds_write(cam.objects, &w) >= 0) ++objects_sent;
      }
      // Segment windows: every period, one record per segment the camera sees.
      const int64_t due = static_cast<int64_t>(std::floor((t - cam.phase_s) / o.segment_period_s));
      if (due >= 0 && due >= cam.next_window) {
        cam.next_window = due + 1;
        const auto window = std::chrono::duration_cast<Duration>(std::chrono::duration<double>(o.segment_period_s));
        for (int k = 0; k < o.segments_per_camera; ++k) {
          const auto count = static_cast<uint32_t>(1 + u(rng) * 20);
          const double speed = 4 + u(rng) * 10;
          std::lock_guard lock(mu);
          SegmentObservation r = test::segment_observation(cam.id, ++cam.seq, segment_of(cam.index, k, o.segments_per_camera), now - window,
                                                           {.flow_vph = count * 3600.0 / o.segment_period_s, .speed_mps = speed,
                                                            .speed_sd_mps = 1.5, .count = count, .window = window});
          livemap_wire_SegmentObservation w;
          const int64_t sent = wall_us();
          if (dds::to_wire(r, w) && dds_write(cam.segments, &w) >= 0) {
            cam.pending.emplace(r.seq, sent);
            second_sent.push_back(sent);
          }
        }
      }
    }
    if (tick - last_health >= std::chrono::seconds(1)) {
      last_health = tick;
      for (const Cam& cam : cams) {
        livemap_wire_EdgeHealth w;
        if (dds::to_wire(EdgeHealth{.camera_id = cam.id, .t_sent = now, .state = EdgeState::kRunning, .fps = o.hz,
                                    .software_version = "bench", .board = "x86-generic"}, w)) {
          (void)dds_write(cam.health, &w);
        }
      }
    }
    if (tick - last_report >= std::chrono::seconds(1)) {
      last_report = tick;
      std::lock_guard lock(mu);
      out << json{{"t_ms", wall_ms()}, {"sent", second_sent}, {"acks", second_acks}, {"late_max_ms", late_max}, {"objects", objects_sent}}.dump()
          << "\n" << std::flush;
      second_sent = json::array();
      second_acks = json::array();
      late_max = 0;
    }
  }
  stop = true;
  acker.join();
  return 0;
}

// ---- the ramp ------------------------------------------------------------------------------

int run_capacity(const CapacityOptions& o) {
  ensure_loopback_dds();
  const int domain = o.domain >= 0 ? o.domain : test::unique_domain_id();
  test::TempDir dir;
  const uint16_t port = test::free_port();
  // The road grid: every camera's segments, and as many again that no camera sees.
  write_grid(dir / "roads.geojson", std::max(100, 2 * o.max_cameras * o.segments_per_camera));
  {
    std::ofstream cfg(dir / "hub.yaml");
    cfg << "id: hub-capacity\nsite: {name: capacity, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
        << "http: {bind_address: 127.0.0.1, port: " << port << ", threads: 2, anonymous_scope: objects, rate_limit_per_s: 0}\n"
        << "database: {path: " << (dir / "hub.sqlite3").string() << "}\n"
        << "road_graph: " << (dir / "roads.geojson").string() << "\n"
        << "traffic: {update_period_s: " << o.update_period_s << ", update_grace_s: " << std::min(5.0, 0.5 * o.update_period_s) << "}\ncameras:\n";
    for (int c = 0; c < o.max_cameras; ++c) {
      const Eigen::Vector2d centre = cell_centre(c);
      cfg << "  - {id: " << camera_id(c) << ", position: [" << centre.x() << ", " << centre.y() - kCell / 2 << "]}\n";
    }
    cfg << "ingest: {max_clock_skew_s: 300, max_objects_per_camera: " << 2 * o.objects + 10 << "}\ndds: {domain_id: " << domain
        << "}\nlog_level: warn\n";
  }
  test::Process hub(self_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  if (!test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, std::chrono::seconds(60))) {
    std::fprintf(stderr, "livemap-bench capacity: the hub did not start (log: %s)\n", test::read_file(dir / "hub.log").c_str());
    return 1;
  }
  std::atomic<uint64_t> stream_events{0};
  SseClients readers(port, o.stream_clients, [&](std::size_t, std::string_view event) {
    if (event.find("event: update") != std::string_view::npos) ++stream_events;
  });
  readers.start();
  if (!test::eventually([&] { return readers.connected() == o.stream_clients; }, std::chrono::seconds(20))) {
    std::fprintf(stderr, "livemap-bench capacity: %d of %d stream clients connected\n", readers.connected(), o.stream_clients);
    return 1;
  }

  struct Loader {
    std::unique_ptr<test::Process> process;
    fs::path out;
    int first = 0, count = 0;
  };
  std::vector<Loader> loaders;
  std::vector<Step> steps;
  int active = 0;
  int cameras = o.start;
  const double dropped0 = test::metric(port, "livemap_stream_dropped_clients_total");
  while (cameras <= o.max_cameras) {
    // New loader processes for the cameras this step adds, at most --per-loader each.
    for (int first = active; first < cameras; first += o.per_loader) {
      Loader l;
      l.first = first;
      l.count = std::min(o.per_loader, cameras - first);
      l.out = dir / fmt::format("loader-{}.jsonl", first);
      l.process = std::make_unique<test::Process>(
          self_dir() / "livemap-bench",
          std::vector<std::string>{"capacity-loader", "--domain", std::to_string(domain), "--first", std::to_string(l.first), "--count",
                                   std::to_string(l.count), "--objects", std::to_string(o.objects), "--hz", fmt::format("{}", o.hz),
                                   "--segments-per-camera", std::to_string(o.segments_per_camera), "--segment-period",
                                   fmt::format("{}", o.segment_period_s), "--out", l.out.string()},
          dir / fmt::format("loader-{}.log", first));
      loaders.push_back(std::move(l));
    }
    active = cameras;
    if (!test::eventually([&] {
          return std::all_of(loaders.begin(), loaders.end(), [](const Loader& l) { return read_loader(l.out, 0, 0).ready; });
        }, std::chrono::seconds(90), std::chrono::milliseconds(200))) {
      std::fprintf(stderr, "livemap-bench capacity: a loader never saw the hub match its writers\n");
      for (const Loader& l : loaders) std::fprintf(stderr, "%s", test::read_file(l.out.parent_path() / fmt::format("loader-{}.log", l.first)).c_str());
      return 1;
    }
    // Warm-up: the new cameras' objects reach the live map and their first windows go out.
    std::this_thread::sleep_for(std::chrono::duration<double>(o.warmup_s));
    Step step{.cameras = cameras};
    const int64_t from = wall_ms();
    const double cpu0 = test::cpu_seconds(hub.pid());
    const double fu0 = test::metric(port, "livemap_fusion_updates_total"), fs0 = test::metric(port, "livemap_fusion_update_seconds_total");
    const double rec0 = test::metric(port, "livemap_store_committed_total");
    const auto hold_end = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.hold_s));
    double live_min = 1e300, live_sum = 0;
    int live_n = 0;
    while (Clock::now() < hold_end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      step.store_queue_max = std::max(step.store_queue_max, test::metric(port, "livemap_store_queue_depth"));
      const double live = test::metric(port, "livemap_live_objects");
      live_min = std::min(live_min, live);
      live_sum += live;
      ++live_n;
    }
    const int64_t to = wall_ms();
    const double wall = (to - from) / 1000.0;
    step.hub_cpu_cores = (test::cpu_seconds(hub.pid()) - cpu0) / wall;
    const double fu1 = test::metric(port, "livemap_fusion_updates_total"), fs1 = test::metric(port, "livemap_fusion_update_seconds_total");
    step.fusion_update_mean_ms = fu1 > fu0 ? (fs1 - fs0) / (fu1 - fu0) * 1000 : 0;
    step.records_per_s = (test::metric(port, "livemap_store_committed_total") - rec0) / wall;
    step.live_objects = live_n ? live_sum / live_n : 0;
    step.live_objects_min = live_n ? live_min : 0;
    step.expected_objects = static_cast<double>(cameras) * o.objects;
    step.stream_dropped = test::metric(port, "livemap_stream_dropped_clients_total") - dropped0 + readers.closed();
    // Windows sent inside the hold, and their acks up to 1 s after it (a later ack is > 1 s anyway).
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    std::vector<double> lat;
    double objects = 0;
    for (const Loader& l : loaders) {
      const LoaderLines lines = read_loader(l.out, from, to);
      auto inside = [&](int64_t us) { return us >= from * 1000 && us < to * 1000; };
      const auto sent_count = static_cast<std::size_t>(std::count_if(lines.sent.begin(), lines.sent.end(), inside));
      std::size_t acked_in = 0;
      for (const auto& [sent, ms] : lines.acks) {
        if (!inside(sent)) continue;
        lat.push_back(ms);
        ++acked_in;
      }
      step.windows += sent_count;
      step.unacked += sent_count > acked_in ? sent_count - acked_in : 0;
      step.loader_late_max_ms = std::max(step.loader_late_max_ms, lines.late_max_ms);
      if (lines.objects_to_ms > lines.objects_from_ms) {
        objects += static_cast<double>(lines.objects_to - lines.objects_from) / ((lines.objects_to_ms - lines.objects_from_ms) / 1000.0);
      }
    }
    step.object_updates_per_s = objects;
    step.p50_ack_ms = nearest_rank(lat, 0.5);
    step.p99_ack_ms = nearest_rank(lat, 0.99);
    step.max_ack_ms = nearest_rank(lat, 1.0);
    const double period_ms = 1000 / o.hz;
    if (step.windows == 0) {
      step.verdict = "no segment windows sent in the hold (hold shorter than --segment-period?)";
    } else if (step.unacked > 0) {
      step.verdict = fmt::format("{} of {} windows unacknowledged", step.unacked, step.windows);
    } else if (step.p99_ack_ms >= 1000) {
      step.verdict = fmt::format("p99 ack latency {:.0f} ms", step.p99_ack_ms);
    } else if (step.live_objects < 0.95 * step.expected_objects) {
      step.verdict = fmt::format("the hub held {:.0f} of {:.0f} live objects on average", step.live_objects, step.expected_objects);
    } else if (step.stream_dropped > 0) {
      step.verdict = fmt::format("{:.0f} stream clients dropped", step.stream_dropped);
    } else if (step.loader_late_max_ms > 5 * period_ms) {
      // The load generator itself fell behind: the hub's limit is not measured beyond here.
      step.verdict = fmt::format("load generator behind its rate by {:.0f} ms", step.loader_late_max_ms);
    }
    step.held = step.verdict.empty();
    {  // progress on stderr, the result on stdout
      std::fprintf(stderr, "%5d cameras: %s (p99 ack %.0f ms over %zu windows, %.0f object updates/s, hub %.2f cores)\n", cameras,
                   step.held ? "held" : step.verdict.c_str(), step.p99_ack_ms, step.windows, step.object_updates_per_s, step.hub_cpu_cores);
    }
    steps.push_back(step);
    if (!step.held) {
      const std::string log = test::read_file(dir / "hub.log");
      std::fprintf(stderr, "livemap-bench capacity: the hub's log ends:\n%s\n", log.substr(log.size() > 3000 ? log.size() - 3000 : 0).c_str());
      break;
    }
    cameras += o.step;
  }
  for (Loader& l : loaders) l.process->signal(SIGTERM);
  for (Loader& l : loaders) (void)l.process->wait(std::chrono::seconds(10));
  readers.stop();
  hub.signal(SIGTERM);
  (void)hub.wait(std::chrono::seconds(20));

  const Step* best = nullptr;
  for (const Step& s : steps) {
    if (s.held) best = &s;
  }
  const bool limited = !steps.empty() && !steps.back().held && steps.back().verdict.rfind("load generator", 0) == 0;
  json all = json::array();
  for (const Step& s : steps) all.push_back(s.to_json());
  json out = {{"bench", "capacity"},
              {"cameras_held", best ? best->cameras : 0},
              {"p99_ack_latency_ms", best ? best->p99_ack_ms : 0.0},
              {"records_per_s", best ? best->records_per_s : 0.0},
              {"object_updates_per_s", best ? best->object_updates_per_s : 0.0},
              {"hub_cpu_cores", best ? best->hub_cpu_cores : 0.0},
              {"limit", steps.empty() ? "" : steps.back().held ? "--max-cameras reached" : steps.back().verdict},
              {"limited_by_load_generator", limited},
              {"objects_per_camera", o.objects},
              {"hz", o.hz},
              {"segments_per_camera", o.segments_per_camera},
              {"segment_period_s", o.segment_period_s},
              {"hold_s", o.hold_s},
              {"stream_clients", o.stream_clients},
              {"stream_events_read", stream_events.load()},
              {"steps", all}};
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  return best ? 0 : 1;
}

}  // namespace livemap::bench
