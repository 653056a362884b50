// A hostile DDS peer against a real hub process: a participant built on the generated wire
// types (as anyone on the bus could build one) sends what no real edge sends. The hub must
// settle what can never become valid, so one bad record cannot hold a camera's ack back; keep
// its memory bounded under a flood of invented live objects; and count and rate-limit the
// rejects of cameras it does not know.
#include <unistd.h>

#include <cstring>
#include <iterator>
#include <sstream>
#include <fstream>
#include <random>
#include <thread>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/websocket.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/dds/adapters.hpp"
#include "common/dds/cyclone.hpp"
#include "common/dds/link.hpp"
#include "common/sqlite/sqlite.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

// A hub config in `dir` (database beside it) with one registered camera.
void write_hub_config(const test::TempDir& dir, const std::string& hub_id, const std::string& camera, uint16_t port, int domain) {
  test::write_file(dir / "hub.yaml", "id: " + hub_id + "\nsite: {name: h, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
                                     "http: {bind_address: 127.0.0.1, anonymous_scope: objects, port: " + std::to_string(port) + "}\n"
                                     "database: {path: " + (dir / "hub.sqlite3").string() + "}\n"
                                     "cameras: [{id: " + camera + "}]\ndds: {domain_id: " + std::to_string(domain) + "}\nlog_level: info\n");
}

long rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  }
  return -1;
}

// A participant with raw writers on the livemap topics and a reader of the hub's acks.
struct Peer {
  std::unique_ptr<dds::Participant> participant;
  dds_entity_t publisher = 0, subscriber = 0, segments = 0, objects = 0, health = 0, acks = 0, forged_acks = 0;

  explicit Peer(int domain) {
    auto p = dds::Participant::create(domain, {});
    EXPECT_TRUE(p) << p.error().message;
    participant = std::move(*p);
    // In the camera's partition, as an edge publishes (no DDS Security here: anyone can).
    dds_qos_t* pq = dds_create_qos();
    dds_qset_partition1(pq, dds::camera_partition("cam-h").c_str());
    publisher = dds_create_publisher(participant->get(), pq, nullptr);
    dds_qset_partition1(pq, dds::kAckPartition);
    subscriber = dds_create_subscriber(participant->get(), pq, nullptr);
    dds_delete_qos(pq);
    segments = writer(&livemap_wire_SegmentObservation_desc, dds::kTopicSegmentObservation, dds::TopicQos::kEvent);
    objects = writer(&livemap_wire_ObjectState_desc, dds::kTopicObjectState, dds::TopicQos::kLive);
    health = writer(&livemap_wire_EdgeHealth_desc, dds::kTopicEdgeHealth, dds::TopicQos::kState);
    auto qos = dds::make_qos(dds::TopicQos::kState);
    const dds_entity_t topic = dds_create_topic(participant->get(), &livemap_wire_HubAck_desc, dds::kTopicHubAck, qos.get(), nullptr);
    acks = dds_create_reader(subscriber, topic, qos.get(), nullptr);
    // A writer of acks as only a hub should have (in the ack partition).
    dds_qos_t* aq = dds_create_qos();
    dds_qset_partition1(aq, dds::kAckPartition);
    const dds_entity_t ack_publisher = dds_create_publisher(participant->get(), aq, nullptr);
    dds_delete_qos(aq);
    forged_acks = dds_create_writer(ack_publisher, topic, qos.get(), nullptr);
  }
  dds_entity_t writer(const dds_topic_descriptor_t* desc, const char* name, dds::TopicQos kind) {
    auto qos = dds::make_qos(kind);
    const dds_entity_t topic = dds_create_topic(participant->get(), desc, name, qos.get(), nullptr);
    EXPECT_GT(topic, 0) << name;
    const dds_entity_t w = dds_create_writer(publisher, topic, qos.get(), nullptr);
    EXPECT_GT(w, 0) << name;
    return w;
  }
  // The highest ack the hub published for `camera` so far (0: none).
  uint64_t acked(const std::string& camera) {
    void* samples[16] = {};
    dds_sample_info_t infos[16];
    uint64_t best = 0;
    const int n = dds_read(acks, samples, infos, 16, 16);
    for (int i = 0; i < n; ++i) {
      const auto* a = static_cast<const livemap_wire_HubAck*>(samples[i]);
      if (infos[i].valid_data && camera == a->camera_id) best = std::max<uint64_t>(best, a->acked_seq);
    }
    if (n > 0) dds_return_loan(acks, samples, n);
    return best;
  }
  bool wait_matched(dds_entity_t w) {
    return test::eventually([&] {
      dds_publication_matched_status_t st{};
      return dds_get_publication_matched_status(w, &st) == 0 && st.current_count > 0;
    }, 20s);
  }
};

livemap_wire_SegmentObservation segment(const std::string& camera, uint64_t seq, int64_t t_ms) {
  livemap_wire_SegmentObservation w{};
  const SegmentObservation o{.camera_id = camera, .segment_id = "s1", .window_start = UtcTime::from_ms(t_ms), .seq = seq,
                             .window = std::chrono::seconds(30), .count = 3, .flow_vph = 360, .speed_mean_mps = 10};
  EXPECT_TRUE(dds::to_wire(o, w));
  return w;
}

TEST(HostilePeer, CannotBlockAcksGrowTheHubOrFloodItsLog) {
  test::TempDir dir;
  const int domain = test::unique_domain_id();
  const uint16_t port = test::free_port();
  write_hub_config(dir, "hub-h", "cam-h", port, domain);
  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s));
  Peer peer(domain);
  ASSERT_TRUE(peer.wait_matched(peer.segments));
  ASSERT_TRUE(peer.wait_matched(peer.health));
  const int64_t now_ms = SystemClock().utc_now().ms();
  livemap_wire_EdgeHealth h{};
  ASSERT_TRUE(dds::to_wire(EdgeHealth{.camera_id = "cam-h", .t_sent = UtcTime::from_ms(now_ms), .state = EdgeState::kRunning}, h));
  ASSERT_EQ(dds_write(peer.health, &h), 0);

  // 1 valid; 2 occupancy 5000 permille; 3 schema_version 0; 4 a window start in the year
  // 2554; 5 valid. Before, seq 2 was never settled and the ack stayed at 1 for ever. (A sample
  // Cyclone DDS cannot deserialize at all, such as an unterminated bounded string, never
  // reaches the hub's code; only a peer impersonating the camera can send one.)
  auto s1 = segment("cam-h", 1, now_ms);
  auto s2 = segment("cam-h", 2, now_ms);
  s2.occupancy_permille = 5000;
  auto s3 = segment("cam-h", 3, now_ms);
  s3.schema_version = 0;
  auto s4 = segment("cam-h", 4, now_ms);
  s4.window_start_ms = 18'446'744'073'709'551;
  auto s5 = segment("cam-h", 5, now_ms);
  for (auto* s : {&s1, &s2, &s3, &s4, &s5}) ASSERT_EQ(dds_write(peer.segments, s), 0);
  EXPECT_TRUE(test::eventually([&] { return peer.acked("cam-h") >= 5; }, 15s)) << "the ack moved past every bad seq";
  {
    auto db = sql::Database::open(dir / "hub.sqlite3", true);
    ASSERT_TRUE(db);
    EXPECT_EQ(*db->query_text("SELECT group_concat(seq || ':' || reason, ' ') FROM (SELECT * FROM rejected_record ORDER BY seq)"),
              "2:out_of_range 3:malformed 4:malformed");
    EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_observation"), 2);
  }

  // A heartbeat no real edge sends: its outbox floor 5 million seqs past its records. Before,
  // the hub moved its ack there and the camera's next records counted as duplicates.
  livemap_wire_EdgeHealth forged{};
  ASSERT_TRUE(dds::to_wire(EdgeHealth{.camera_id = "cam-h", .t_sent = UtcTime::from_ms(now_ms + 1000), .state = EdgeState::kRunning,
                                      .last_seq = 5'000'000, .outbox_floor_seq = 5'000'000},
                           forged));
  ASSERT_EQ(dds_write(peer.health, &forged), 0);
  EXPECT_TRUE(test::eventually([&] { return test::metric(port, "livemap_store_floors_held_total") >= 1; }, 10s));
  auto s6 = segment("cam-h", 6, now_ms);
  ASSERT_EQ(dds_write(peer.segments, &s6), 0);
  EXPECT_TRUE(test::eventually([&] { return peer.acked("cam-h") >= 6; }, 10s));
  EXPECT_EQ(peer.acked("cam-h"), 6u) << "the ack follows the records, not the forged floor";
  {
    auto db = sql::Database::open(dir / "hub.sqlite3", true);
    ASSERT_TRUE(db);
    EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_observation"), 3) << "seq 6 is stored, not taken for a duplicate";
    EXPECT_EQ(*db->query_int("SELECT acked_seq FROM camera_ack WHERE camera_id = 'cam-h'"), 6);
  }

  // A flood of invented live objects from the registered camera.
  ASSERT_TRUE(peer.wait_matched(peer.objects));
  const long rss_before = rss_kib(hub.pid());
  std::mt19937_64 rng(7);
  for (int i = 0; i < 150'000; ++i) {
    livemap_wire_ObjectState o{};
    ASSERT_TRUE(dds::to_wire(ObjectState{.camera_id = "cam-h", .track_id = rng(), .t_capture = SystemClock().utc_now(),
                                         .object_class = ObjectClass::kCar, .position_in_site_m = {10, 20, 0}, .confidence = 0.5},
                             o));
    (void)dds_write(peer.objects, &o);
  }
  // Records naming other cameras, each a new id, from cam-h's partition: refused as
  // impersonation (and, were they in their own partitions, as unknown cameras).
  for (int i = 0; i < 5000; ++i) {
    livemap_wire_EdgeHealth u{};
    ASSERT_TRUE(dds::to_wire(EdgeHealth{.camera_id = "intruder-" + std::to_string(i), .t_sent = UtcTime::from_ms(now_ms)}, u));
    (void)dds_write(peer.health, &u);
  }
  std::this_thread::sleep_for(2s);
  const long rss_after = rss_kib(hub.pid());
  const double live = test::metric(port, "livemap_live_objects");
  const double refused = test::metric(port, "livemap_live_objects_refused_total");
  std::printf("object flood: 150000 invented tracks; live objects %.0f, refused %.0f; hub RSS %ld -> %ld KiB (+%ld)\n", live, refused,
              rss_before, rss_after, rss_after - rss_before);
  EXPECT_LE(live, 2000) << "at most ingest.max_objects_per_camera";
  EXPECT_GT(refused, 1000) << "past its bound the camera's new tracks are refused";
  EXPECT_LT(rss_after - rss_before, 48 * 1024) << "the flood grows the hub by less than 48 MiB (DDS holds at most 50 000 live instances)";
  const std::string log = test::read_file(dir / "hub.log");
  std::size_t lines = 0;
  for (std::size_t at = log.find("[hub.ingest]"); at != std::string::npos; at = log.find("[hub.ingest]", at + 1)) ++lines;
  std::printf("hub.ingest log lines after 5000 invented camera ids and the flood: %zu\n", lines);
  EXPECT_GE(test::metric(port, "livemap_ingest_rejected_total{reason=\"impersonation\"}"), 5000);
  EXPECT_LE(lines, 1100u) << "rejects are logged once per camera and reason, with a bound on the pairs";
  EXPECT_EQ(test::http_get(port, "/healthz").status, 200);
  hub.signal(SIGTERM);
  EXPECT_TRUE(hub.wait(30s));
}

TEST(HostilePeer, ForgedAcksDeleteNothingFromARealEdgesOutbox) {
  // A real edge (livemap-bench edge-sim: the outbox, sender and link) with no hub on its
  // domain, and a peer publishing acks for its camera far past anything it sent. Before, a
  // forged HubAck made an edge delete 1 743 unacknowledged records.
  test::TempDir dir;
  const int domain = test::unique_domain_id();
  Peer peer(domain);
  test::Process edge(test::bin_dir() / "livemap-bench",
                     {"edge-sim", "--camera", "cam-f", "--domain", std::to_string(domain), "--outbox-dir", (dir / "outbox").string(),
                      "--rate", "100", "--seconds", "4"},
                     dir / "edge.log");
  ASSERT_TRUE(test::eventually([&] {
    dds_publication_matched_status_t st{};
    return dds_get_publication_matched_status(peer.forged_acks, &st) == 0 && st.current_count > 0;
  }, 20s)) << "the edge's ack reader matched the forger";
  livemap_wire_HubAck ack{};
  ASSERT_TRUE(dds::to_wire(HubAck{.camera_id = "cam-f", .acked_seq = ~0ULL >> 2, .t_ack = SystemClock().utc_now(), .hub_id = "hub-x"}, ack));
  int sent = 0;
  while (edge.running() && sent < 200) {
    sent += dds_write(peer.forged_acks, &ack) == 0 ? 1 : 0;
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_TRUE(edge.wait(30s));
  const std::string out = test::read_file(dir / "edge.log");
  const auto j = nlohmann::json::parse(out.substr(out.rfind("{\"")));
  const uint64_t made = j["last_seq"].get<uint64_t>() - j["first_seq"].get<uint64_t>() + 1;
  std::printf("forged acks: %d published; the edge made %llu records and holds %llu\n", sent, static_cast<unsigned long long>(made),
              static_cast<unsigned long long>(j["depth"].get<uint64_t>()));
  EXPECT_GT(sent, 50);
  EXPECT_GE(made, 300u);
  EXPECT_EQ(j["depth"].get<uint64_t>(), made) << "every record is still in the outbox";
  EXPECT_EQ(j["acked_seq"].get<uint64_t>(), 0u);
}

TEST(HostilePeer, AWriterWhoseTypesDifferIsCountedAndNamed) {
  // A peer whose ids may be 63 characters (the hub's are at most 31): DDS never matches its
  // writer to the hub's reader, so its samples, here with a 32-character camera id, are
  // dropped before any hub code sees them. Before, nothing counted them.
  test::TempDir dir;
  const int domain = test::unique_domain_id();
  const uint16_t port = test::free_port();
  write_hub_config(dir, "hub-t", "cam-t", port, domain);
  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s));
  EXPECT_EQ(test::metric(port, "livemap_dds_unmatched_writers"), 0);
  const std::string long_id(32, 'c');
  test::Process peer(test::bin_dir() / "livemap-test-foreign-peer", {std::to_string(domain), long_id, "100"}, dir / "peer.log");
  ASSERT_TRUE(test::eventually([&] { return test::read_file(dir / "peer.log").find("written 100") != std::string::npos; }, 20s))
      << test::read_file(dir / "peer.log");
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(test::eventually([&] { return test::metric(port, "livemap_dds_unmatched_writers") == 1; }, 15s));
  std::printf("foreign writer counted %.1f s after its 100 records were written\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  const std::string log = test::read_file(dir / "hub.log");
  EXPECT_NE(log.find("on livemap_SegmentObservation with type livemap::wire::SegmentObservation does not match this hub's reader"),
            std::string::npos) << log;
  {
    auto db = sql::Database::open(dir / "hub.sqlite3", true);
    ASSERT_TRUE(db);
    EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_observation"), 0);
  }
  peer.signal(SIGTERM);
  ASSERT_TRUE(peer.wait(10s));
  EXPECT_TRUE(test::eventually([&] { return test::metric(port, "livemap_dds_unmatched_writers") == 0; }, 15s)) << "a writer gone is no longer counted";
  hub.signal(SIGTERM);
  EXPECT_TRUE(hub.wait(30s));
}

TEST(HostilePeer, ObjectsFarOutsideTheCamerasOwnCoverageAreKeptOutOfFusionCountedAndLogged) {
  // The camera says it sees a 40 m square at the origin, then reports objects 300 m away (a
  // calibration gone wrong, or a forged stream): the hub keeps them off the fused map, counts
  // them for that camera and says so in its log; objects inside the square are fused.
  test::TempDir dir;
  const int domain = test::unique_domain_id();
  const uint16_t port = test::free_port();
  write_hub_config(dir, "hub-c", "cam-h", port, domain);
  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s));
  Peer peer(domain);
  const dds_entity_t info = peer.writer(&livemap_wire_CameraInfo_desc, dds::kTopicCameraInfo, dds::TopicQos::kState);
  ASSERT_TRUE(peer.wait_matched(info));
  ASSERT_TRUE(peer.wait_matched(peer.objects));
  const int64_t now_ms = SystemClock().utc_now().ms();
  livemap_wire_CameraInfo wi{};
  dds::WireStorage storage;
  ASSERT_TRUE(dds::to_wire(CameraInfo{.camera_id = "cam-h", .t_sent = UtcTime::from_ms(now_ms), .width_px = 640, .height_px = 480,
                                      .fps = 5, .coverage_area_m2 = 1600,
                                      .coverage_in_site_m = {{-20, -20}, {20, -20}, {20, 20}, {-20, 20}}},
                           wi, storage));
  ASSERT_EQ(dds_write(info, &wi), 0);
  ASSERT_TRUE(test::eventually([&] {
    const auto cams = nlohmann::json::parse(test::http_get(port, "/api/v1/cameras").body);
    return cams["cameras"][0]["geometry"].is_object();
  }, 10s)) << test::read_file(dir / "hub.log");
  for (int k = 0; k < 25; ++k) {
    const UtcTime t = UtcTime::from_ms(SystemClock().utc_now().ms());
    for (const auto& [track, x] : {std::pair<uint64_t, double>{1, 300}, std::pair<uint64_t, double>{2, 5}}) {
      livemap_wire_ObjectState o{};
      ASSERT_TRUE(dds::to_wire(ObjectState{.camera_id = "cam-h", .track_id = track, .t_capture = t, .object_class = ObjectClass::kPerson,
                                           .position_in_site_m = {x, 0, 0}, .confidence = 0.9},
                               o));
      (void)dds_write(peer.objects, &o);
    }
    std::this_thread::sleep_for(100ms);
  }
  nlohmann::json fusion;
  ASSERT_TRUE(test::eventually([&] {
    fusion = nlohmann::json::parse(test::http_get(port, "/api/v1/cameras").body)["cameras"][0]["fusion"];
    return fusion.is_object() && fusion["refused_outside_coverage"].get<int>() >= 20;
  }, 10s)) << fusion.dump();
  const auto objects = nlohmann::json::parse(test::http_get(port, "/api/v1/objects").body);
  ASSERT_EQ(objects["features"].size(), 1u) << objects.dump();
  EXPECT_EQ(objects["features"][0]["properties"]["cameras_expected"], nlohmann::json::array({"cam-h"})) << "the one inside its square";
  ASSERT_TRUE(test::eventually([&] { return test::read_file(dir / "hub.log").find("outside its own coverage") != std::string::npos; }, 10s))
      << test::read_file(dir / "hub.log");
  const std::string log = test::read_file(dir / "hub.log");
  EXPECT_NE(log.find("camera \"cam-h\": fusion refused"), std::string::npos) << log;
  hub.signal(SIGTERM);
  EXPECT_TRUE(hub.wait(30s));
}

TEST(HostileHttp, OutOfDescriptorsTheHubPausesAcceptingInsteadOfSpinning) {
  test::TempDir dir;
  const uint16_t port = test::free_port();
  write_hub_config(dir, "hub-fd", "a", port, test::unique_domain_id());
  // 128 descriptors: the systemd default of 1024 scaled down, so a few hundred clients exhaust it.
  test::Process hub("/usr/bin/prlimit", {"--nofile=128:128", (test::bin_dir() / "livemap-hub").string(), "--config", (dir / "hub.yaml").string()},
                    dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s));
  boost::asio::io_context ioc;
  std::vector<std::unique_ptr<boost::asio::ip::tcp::socket>> clients;
  for (int i = 0; i < 400; ++i) {
    auto s = std::make_unique<boost::asio::ip::tcp::socket>(ioc);
    boost::system::error_code ec;
    s->connect({boost::asio::ip::make_address("127.0.0.1"), port}, ec);
    if (!ec) clients.push_back(std::move(s));
  }
  std::this_thread::sleep_for(1s);
  const double cpu0 = test::cpu_seconds(hub.pid());
  std::this_thread::sleep_for(4s);
  const double cpu = (test::cpu_seconds(hub.pid()) - cpu0) / 4.0;
  const std::string log = test::read_file(dir / "hub.log");
  std::size_t accept_lines = 0;
  for (std::size_t at = log.find("accept failed"); at != std::string::npos; at = log.find("accept failed", at + 1)) ++accept_lines;
  std::printf("descriptors exhausted by %zu clients: hub CPU %.0f %% of a core over 4 s, %zu accept log lines\n", clients.size(), cpu * 100,
              accept_lines);
  EXPECT_GT(accept_lines, 0u) << "the limit was reached";
  EXPECT_LT(cpu, 0.3) << "the hub does not spin on accept";
  EXPECT_LE(accept_lines, 8u) << "at most one line a second";
  clients.clear();
  EXPECT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 10s)) << "serving again once clients leave";
  hub.signal(SIGTERM);
  EXPECT_TRUE(hub.wait(30s));
}

TEST(HostileHttp, UnfinishedHugeWebSocketFramesAreRefusedAtTheirHeader) {
  // Ten live-stream clients each announce a 15 MiB frame and send part of it. Before, the hub
  // buffered them (+154 MB for ten); now each is closed with 1009 at the frame header.
  test::TempDir dir;
  const uint16_t port = test::free_port();
  write_hub_config(dir, "hub-ws", "a", port, test::unique_domain_id());
  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s));
  const long rss_before = rss_kib(hub.pid());
  boost::asio::io_context ioc;
  using Ws = boost::beast::websocket::stream<boost::asio::ip::tcp::socket>;
  std::vector<std::unique_ptr<Ws>> clients;
  std::string frame = {static_cast<char>(0x81), static_cast<char>(0x80 | 127)};
  const uint64_t len = 15ULL << 20;
  for (int i = 7; i >= 0; --i) frame.push_back(static_cast<char>((len >> (8 * i)) & 0xff));
  frame += std::string(4, '\x11') + std::string(256 << 10, 'a');
  int closed_1009 = 0;
  for (int i = 0; i < 10; ++i) {
    auto ws = std::make_unique<Ws>(ioc);
    ws->next_layer().connect({boost::asio::ip::make_address("127.0.0.1"), port});
    ws->handshake("127.0.0.1", "/api/v1/stream");
    const timeval five_s{5, 0};
    ASSERT_EQ(setsockopt(ws->next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &five_s, sizeof five_s), 0);
    boost::system::error_code ec;
    boost::asio::write(ws->next_layer(), boost::asio::buffer(frame), ec);  // may fail once the hub closed
    std::string reply;
    std::array<char, 256> buf{};
    boost::system::error_code rec;
    while (!rec) {
      const std::size_t n = ws->next_layer().read_some(boost::asio::buffer(buf), rec);
      reply.append(buf.data(), n);
      const auto close = reply.find('\x88');
      if (close != std::string::npos && reply.size() >= close + 4) {
        if (((static_cast<unsigned char>(reply[close + 2]) << 8) | static_cast<unsigned char>(reply[close + 3])) == 1009) ++closed_1009;
        break;
      }
    }
    clients.push_back(std::move(ws));  // kept open on the client's side
  }
  std::this_thread::sleep_for(1s);
  const long rss_after = rss_kib(hub.pid());
  std::printf("10 unfinished 15 MiB WebSocket frames: %d closed with 1009; hub RSS %ld -> %ld KiB (+%ld)\n", closed_1009, rss_before,
              rss_after, rss_after - rss_before);
  EXPECT_EQ(closed_1009, 10);
  EXPECT_LT(rss_after - rss_before, 16 * 1024) << "the frames are not buffered (before: +154 MB)";
  EXPECT_EQ(test::http_get(port, "/healthz").status, 200);
  hub.signal(SIGTERM);
  EXPECT_TRUE(hub.wait(30s));
}

}  // namespace
}  // namespace livemap
