#include <cmath>
#include <limits>
#include <optional>

#include <gtest/gtest.h>

#include "common/sqlite/sqlite.hpp"
#include "hub/ingest/ingest.hpp"
#include "tests/support/records.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub {
namespace {

const config::IngestConfig kCfg{.offline_after_s = 3.0, .max_clock_skew_s = 300};

EdgeHealth hb(const std::string& cam, UtcTime t, double fps = 7) {
  return EdgeHealth{.camera_id = cam, .t_sent = t, .state = EdgeState::kRunning, .fps = fps, .frames_total = 10};
}

TEST(Validate, TableOfBadHeartbeats) {
  const UtcTime now = UtcTime::from_ms(1'700'000'000'000);
  struct Case {
    const char* why;
    EdgeHealth h;
    RejectReason reason;
  };
  EdgeHealth hot = hb("c", now);
  hot.temperature_c = 500;
  const Case cases[] = {
      {"no timestamp", hb("c", UtcTime::from_ms(0)), RejectReason::kOutOfRange},
      {"negative fps", hb("c", now, -1), RejectReason::kOutOfRange},
      {"NaN fps", hb("c", now, std::nan("")), RejectReason::kOutOfRange},
      {"absurd fps", hb("c", now, 1e6), RejectReason::kOutOfRange},
      {"500 °C", hot, RejectReason::kOutOfRange},
  };
  for (const auto& c : cases) {
    auto r = validate(c.h, now, kCfg);
    ASSERT_TRUE(r) << c.why;
    EXPECT_EQ(r->first, c.reason) << c.why << ": " << r->second;
  }
  EXPECT_FALSE(validate(hb("c", now - std::chrono::hours(5)), now, kCfg)) << "old is fine (replayed after an outage)";
  EXPECT_FALSE(validate(hb("c", now + std::chrono::seconds(10)), now, kCfg)) << "small skew is fine";
  EXPECT_FALSE(validate(hb("c", now + std::chrono::hours(1)), now, kCfg))
      << "a heartbeat is never refused for its clock: it is how the hub measures the camera's offset";
}

SegmentObservation seg(const std::string& cam, uint64_t seq, UtcTime t, const std::string& segment = "s1") {
  return test::segment_observation(cam, seq, segment, t, {.flow_vph = 480, .speed_mps = 12, .count = 4, .window = std::chrono::seconds(30)});
}

TEST(Validate, TableOfBadReliableRecordsAndObjects) {
  const UtcTime now = UtcTime::from_ms(1'700'000'000'000);
  auto reason_of = [&](const auto& r) -> std::optional<RejectReason> {
    auto v = validate(r, now, kCfg);
    if (!v) return std::nullopt;
    return v->first;
  };
  EXPECT_FALSE(reason_of(seg("c", 1, now)));
  auto s = seg("c", 0, now);
  EXPECT_EQ(reason_of(s), RejectReason::kBadSequence);
  s = seg("c", 1, now + std::chrono::hours(1));
  EXPECT_EQ(reason_of(s), RejectReason::kClockSkew);
  s = seg("c", 1, now - std::chrono::hours(24 * 31));
  EXPECT_EQ(reason_of(s), RejectReason::kTooOld);
  s = seg("c", 1, now);
  s.flow_vph = std::numeric_limits<double>::infinity();
  EXPECT_EQ(reason_of(s), RejectReason::kOutOfRange);
  s = seg("c", 1, now);
  s.occupancy = 1.5;
  EXPECT_EQ(reason_of(s), RejectReason::kOutOfRange);
  s = seg("c", 1, now);
  s.counts_by_class[0] = 99;
  EXPECT_EQ(reason_of(s), RejectReason::kOutOfRange);
  s = seg("c", 1, now);
  s.window = std::chrono::milliseconds(10);
  EXPECT_EQ(reason_of(s), RejectReason::kOutOfRange);
  s = seg("c", 1, now);  // 4 objects over 30 s: at most 121 object-seconds
  s.time_spent_s = 120;
  EXPECT_FALSE(reason_of(s));
  s.time_spent_s = 500;
  EXPECT_EQ(reason_of(s), RejectReason::kOutOfRange) << "a view cannot claim more time than its objects had";
  s.time_spent_s = std::nan("");
  EXPECT_EQ(reason_of(s), RejectReason::kOutOfRange);

  SkyObservation sky{.camera_id = "c", .window_start = now, .seq = 3, .window = std::chrono::seconds(30), .cloud_fraction = 0.4};
  EXPECT_FALSE(reason_of(sky));
  sky.samples = {{{1e9, 0}, 0.5}};
  EXPECT_EQ(reason_of(sky), RejectReason::kOutOfRange);

  MovableObjectEvent ev{.camera_id = "c", .object_id = 1, .seq = 2, .t_event = now, .t_first_seen = now - std::chrono::seconds(60),
                        .t_last_seen = now, .footprint_in_site_m = {{1, 1}, {2, 1}, {2, 2}}};
  EXPECT_FALSE(reason_of(ev));
  ev.t_first_seen = now + std::chrono::seconds(5);
  EXPECT_EQ(reason_of(ev), RejectReason::kOutOfRange);

  ObjectState o{.camera_id = "c", .track_id = 7, .t_capture = now, .position_in_site_m = {3, 4, 0}, .confidence = 0.9};
  EXPECT_FALSE(reason_of(o));
  o.position_in_site_m.x = std::nan("");
  EXPECT_EQ(reason_of(o), RejectReason::kOutOfRange);
  o.position_in_site_m.x = 3;
  o.velocity_in_site_mps = {400, 0};
  EXPECT_EQ(reason_of(o), RejectReason::kOutOfRange);
}

const char* kGraph = R"({"type": "FeatureCollection", "features": [
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.94, 51.44], [-0.939, 51.441]]},
   "properties": {"id": "s1", "from": "a", "to": "b", "lanes": 2}}]})";

struct IngestFixture {
  IngestFixture() : registry({{.id = "cam-a", .name = "A"}}, std::chrono::seconds(3), std::chrono::seconds(2)) {
    auto opened = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
    EXPECT_TRUE(opened);
    store = std::move(opened).value();
    EXPECT_TRUE(store->start());
    auto parsed = RoadGraph::parse_geojson(kGraph, "test graph");
    EXPECT_TRUE(parsed);
    graph = std::move(parsed).value();
    auto p = geometry::SiteProjection::create({.name = "t", .crs_epsg = 27700, .origin_in_crs = {473600, 171600, 0}});
    EXPECT_TRUE(p);
    projection.emplace(std::move(p).value());
    ingest.emplace(kCfg, registry, *store, live, graph, *projection, clock);
  }
  ~IngestFixture() { store->stop(); }
  test::TempDir dir;
  FakeClock clock;
  CameraRegistry registry;
  std::unique_ptr<Store> store;
  LiveMap live{std::chrono::seconds(3), 2000, std::chrono::seconds(60)};
  RoadGraph graph;
  std::optional<geometry::SiteProjection> projection;
  std::optional<Ingest> ingest;
};

TEST(Ingest, AcceptsRegisteredCamerasAndCountsRejectsByReason) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  ingest.on_record(hb("cam-a", f.clock.utc_now()));
  ingest.on_record(hb("intruder", f.clock.utc_now()));
  ingest.on_record(hb("intruder", f.clock.utc_now()));
  ingest.on_record(hb("cam-a", f.clock.utc_now() + std::chrono::hours(2)));
  ingest.on_record(seg("cam-b", 1, f.clock.utc_now()));
  ingest.on_record(SegmentObservation{.camera_id = "intruder"});
  ingest.on_record(seg("cam-a", 1, f.clock.utc_now(), "not-in-graph"));
  ingest.on_malformed("livemap_EdgeHealth", {}, make_error(ErrorCode::kInvalidArgument, "state has the unknown value 9"));
  ASSERT_TRUE(f.store->flush());

  const IngestCounters c = ingest.counters();
  EXPECT_EQ(c.accepted_total(), 2u) << "both heartbeats of cam-a, the one from a clock two hours ahead too";
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kUnknownCamera)], 4u);
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kMalformed)], 1u);
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kUnknownSegment)], 1u);
  auto rows = f.store->camera_status();
  ASSERT_TRUE(rows);
  ASSERT_EQ(rows->size(), 1u);
  EXPECT_EQ((*rows)[0].health.camera_id, "cam-a");
}

TEST(Ingest, AcceptedRecordsReachTheStoreAndTheLiveMap) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  const UtcTime t = f.clock.utc_now();
  ingest.on_record(seg("cam-a", 1, t - std::chrono::seconds(30)));
  ingest.on_record(seg("cam-a", 2, t));
  ingest.on_record(SkyObservation{.camera_id = "cam-a", .window_start = t, .seq = 3, .window = std::chrono::seconds(30), .cloud_fraction = 0.4});
  ingest.on_record(MovableObjectEvent{.camera_id = "cam-a", .object_id = 9, .seq = 4, .t_event = t, .t_first_seen = t,
                                      .t_last_seen = t, .footprint_in_site_m = {{1, 1}}});
  ingest.on_record(ObjectState{.camera_id = "cam-a", .track_id = 77, .t_capture = t, .position_in_site_m = {10, 20, 0}, .confidence = 0.5});
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().at("cam-a"), 4u);
  auto state = f.live.segment("s1");
  ASSERT_TRUE(state);
  EXPECT_EQ(state->window_start, t);
  const auto objects = f.live.objects(f.clock.mono_now());
  ASSERT_EQ(objects.size(), 1u);
  // gdaltransform -s_srs EPSG:27700 -t_srs EPSG:4326 of (473610, 171620): -0.942357172, 51.438802862
  EXPECT_NEAR(objects[0].lon, -0.942357172, 1e-7) << "site (10, 20) plus the origin, British National Grid";
  EXPECT_NEAR(objects[0].lat, 51.438802862, 1e-7);
  f.clock.advance(std::chrono::seconds(4));
  EXPECT_TRUE(f.live.objects(f.clock.mono_now()).empty()) << "objects expire after object_ttl";
  EXPECT_EQ(ingest.counters().accepted_total(), 5u);
}

TEST(Ingest, ALiveObjectIsRefusedForItsReasonACameraAtItsBoundOrATrackIdPastItsAge) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  auto object = [&](uint64_t track) {
    return ObjectState{.camera_id = "cam-a", .track_id = track, .t_capture = f.clock.utc_now(), .position_in_site_m = {10, 20, 0}, .confidence = 0.5};
  };
  auto rejected = [&](RejectReason r) { return ingest.counters().rejected[static_cast<std::size_t>(r)]; };
  // One track for 61 s at 5 Hz (an edge that never rotates its ids), another from 30 s on.
  for (int i = 0; i <= 305; ++i) {
    ingest.on_record(object(1));
    if (i >= 150) ingest.on_record(object(2));
    f.clock.advance(std::chrono::milliseconds(200));
  }
  EXPECT_GE(rejected(RejectReason::kTrackIdAge), 1u) << "track 1 is past hub_privacy.max_track_id_age_s";
  EXPECT_EQ(rejected(RejectReason::kOutOfRange), 0u) << "not reported as a camera at its bound";
  EXPECT_EQ(ingest.counters().accepted[static_cast<std::size_t>(RecordKind::kObject)], 301u + 156u)
      << "track 1 until its 60 s, track 2 throughout";
  // The expiry pass drops retired track 1; track 2 stays live. 2000 new tracks: the camera
  // reaches its bound with the 1999th, and the last is refused for that.
  (void)f.live.take_changes(f.clock.mono_now());
  for (uint64_t t = 100; t < 2100; ++t) ingest.on_record(object(t));
  EXPECT_EQ(rejected(RejectReason::kOutOfRange), 1u) << "2000 live (track 2 among them): one refused";
  EXPECT_EQ(std::string(to_string(RejectReason::kTrackIdAge)), "track_id_age");
}

TEST(Ingest, ACamerasGeometryReachesTheRegistryTheStoreAndFusionAndBadGeometryIsRefused) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  const UtcTime t = f.clock.utc_now();
  const CameraInfo good{.camera_id = "cam-a", .t_sent = t, .pose = CameraPose{.position_in_site_m = {0, 0, 8}, .yaw_deg = 45},
                        .hfov_deg = 60, .vfov_deg = 40, .width_px = 640, .height_px = 480, .fps = 7,
                        .coverage_in_site_m = {{0, 0}, {30, 0}, {30, 30}, {0, 30}}};
  struct Case {
    const char* why;
    CameraInfo info;
  };
  CameraInfo far = good, flat = good, fov = good, empty = good, unregistered = good;
  far.coverage_in_site_m[2] = {3e6, 30};
  flat.coverage_in_site_m = {{0, 0}, {10, 0}, {20, 0}};
  fov.hfov_deg = std::nan("");
  empty.width_px = 0;
  unregistered.camera_id = "cam-x";
  for (const Case& c : {Case{"coverage 3000 km away", far}, Case{"a ring with no area", flat}, Case{"NaN field of view", fov},
                        Case{"no image", empty}}) {
    auto v = validate(c.info, t, kCfg);
    ASSERT_TRUE(v) << c.why;
    EXPECT_EQ(v->first, RejectReason::kOutOfRange) << c.why << ": " << v->second;
  }
  ingest.on_record(flat);
  ingest.on_record(unregistered);
  ingest.on_record(good);
  ASSERT_TRUE(f.store->flush());
  const auto c = ingest.counters();
  EXPECT_EQ(c.accepted[static_cast<std::size_t>(RecordKind::kInfo)], 1u);
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kOutOfRange)], 1u);
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kUnknownCamera)], 1u);
  const auto views = f.registry.snapshot(f.clock.mono_now());
  ASSERT_EQ(views.size(), 1u);
  ASSERT_TRUE(views[0].info);
  EXPECT_EQ(views[0].info->coverage_in_site_m.size(), 4u);
  auto stored = f.store->camera_info();
  ASSERT_TRUE(stored);
  ASSERT_EQ(stored->size(), 1u);
  EXPECT_DOUBLE_EQ((*stored)[0].info.pose->yaw_deg, 45);
  // Fusion now keeps out what the camera cannot see: an object 100 m outside its coverage.
  ingest.on_record(ObjectState{.camera_id = "cam-a", .track_id = 1, .t_capture = t, .position_in_site_m = {130, 10, 0}, .confidence = 0.5});
  ingest.on_record(ObjectState{.camera_id = "cam-a", .track_id = 2, .t_capture = t, .position_in_site_m = {10, 10, 0}, .confidence = 0.5});
  EXPECT_EQ(f.live.fusion_input_stats().at("cam-a").outside_coverage, 1u);
  EXPECT_EQ(f.live.fusion_input_stats().at("cam-a").samples, 2u);
}

TEST(Ingest, RefusedReliableRecordsAreSettledSoTheAckMovesOn) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  const UtcTime t = f.clock.utc_now();
  ingest.on_record(seg("cam-a", 1, t));
  // Seq 2 can never become valid (the edge's motion estimate is absurd): resending would
  // block every later seq behind it.
  SkyObservation wild{.camera_id = "cam-a", .window_start = t, .seq = 2, .window = std::chrono::seconds(60), .cloud_fraction = 0.4};
  wild.cloud_velocity_mps = {400, 0};
  ingest.on_record(wild);
  ingest.on_record(seg("cam-a", 3, t));
  // Unknown cameras are never acknowledged, even for bad content.
  SkyObservation stranger = wild;
  stranger.camera_id = "intruder";
  ingest.on_record(stranger);
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().at("cam-a"), 3u);
  EXPECT_EQ(f.store->acked_seqs().count("intruder"), 0u);
  EXPECT_EQ(ingest.counters().rejected[static_cast<std::size_t>(RejectReason::kOutOfRange)], 1u);
  // The refusal is kept for the operator.
  auto db = sql::Database::open(f.dir.path() / "hub.sqlite3", true);
  ASSERT_TRUE(db) << db.error().message;
  auto n = db->query_int("SELECT COUNT(*) FROM rejected_record WHERE camera_id = 'cam-a' AND seq = 2 AND reason = 'out_of_range'");
  ASSERT_TRUE(n);
  EXPECT_EQ(*n, 1);
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM sky_observation"), 0);
}

int64_t count_rows(const test::TempDir& dir, const std::string& sql) {
  auto db = sql::Database::open(dir.path() / "hub.sqlite3", true);
  EXPECT_TRUE(db) << db.error().message;
  auto n = db->query_int(sql);
  EXPECT_TRUE(n) << sql;
  return n ? *n : -1;
}

TEST(Ingest, ACameraWhoseClockRunsAnHourAheadLosesNothing) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  const Duration ahead = std::chrono::hours(1);
  auto edge_now = [&] { return f.clock.utc_now() + ahead; };
  // Before the hub has heard a heartbeat it cannot tell a wrong clock from a wrong record:
  // the record is refused but not settled, so the edge keeps it and sends it again.
  ingest.on_record(seg("cam-a", 1, edge_now()));
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().count("cam-a"), 0u) << "not acknowledged: the edge must keep seq 1";
  EXPECT_EQ(count_rows(f.dir, "SELECT COUNT(*) FROM rejected_record"), 0);
  EXPECT_EQ(ingest.counters().rejected[static_cast<std::size_t>(RejectReason::kClockSkew)], 1u);

  // Heartbeats give the offset; then everything is stored, times corrected and flagged.
  for (int i = 0; i < 3; ++i) {
    ingest.on_record(hb("cam-a", edge_now()));
    f.clock.advance(std::chrono::seconds(1));
  }
  const auto offset = f.registry.clock_offset("cam-a");
  ASSERT_TRUE(offset);
  EXPECT_EQ(std::chrono::duration_cast<std::chrono::seconds>(*offset).count(), 3600);
  ingest.on_record(seg("cam-a", 1, edge_now() - std::chrono::seconds(30)));  // the resend
  for (uint64_t seq = 2; seq <= 5; ++seq) ingest.on_record(seg("cam-a", seq, edge_now()));
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().at("cam-a"), 5u);
  EXPECT_EQ(count_rows(f.dir, "SELECT COUNT(*) FROM segment_observation WHERE clock_correction_ms = 3600000"), 5);
  const int64_t hub_ms = f.clock.utc_now().ms();
  EXPECT_EQ(count_rows(f.dir, "SELECT COUNT(*) FROM segment_observation WHERE window_start_ms BETWEEN " +
                                  std::to_string(hub_ms - 60'000) + " AND " + std::to_string(hub_ms)),
            5)
      << "stored at the hub's time, not an hour ahead";
  const auto views = f.registry.snapshot(f.clock.mono_now());
  ASSERT_EQ(views.size(), 1u);
  EXPECT_TRUE(views[0].online) << "the camera is seen";
  EXPECT_TRUE(views[0].clock.fault);
}

TEST(Ingest, ACameraWhoseClockIsAYearBehindIsCorrectedNotRefusedAsTooOld) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  const Duration behind = std::chrono::hours(24 * 365);
  ingest.on_record(seg("cam-a", 1, f.clock.utc_now() - behind));
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().count("cam-a"), 0u) << "too old by an unknown clock: kept at the edge";
  ingest.on_record(hb("cam-a", f.clock.utc_now() - behind));
  ingest.on_record(seg("cam-a", 1, f.clock.utc_now() - behind));
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().at("cam-a"), 1u);
  // A record that is old by the camera's corrected clock is old: settled, kept as a refusal.
  ingest.on_record(seg("cam-a", 2, f.clock.utc_now() - behind - std::chrono::hours(24 * 40)));
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().at("cam-a"), 2u);
  EXPECT_EQ(count_rows(f.dir, "SELECT COUNT(*) FROM rejected_record WHERE seq = 2 AND reason = 'too_old'"), 1);
}

TEST(Ingest, AMalformedReliableRecordIsSettledSoTheAckMovesOn) {
  IngestFixture f;
  Ingest& ingest = *f.ingest;
  const UtcTime t = f.clock.utc_now();
  ingest.on_record(seg("cam-a", 1, t));
  ingest.on_malformed("livemap_SegmentObservation", {.camera_id = "cam-a", .seq = 2},
                      make_error(ErrorCode::kInvalidArgument, "segment_id is not terminated"));
  ingest.on_record(seg("cam-a", 3, t));
  // Unreadable camera or a seq beyond SQLite's integers: counted, nothing settled.
  ingest.on_malformed("livemap_SegmentObservation", {.camera_id = "", .seq = 4}, make_error(ErrorCode::kInvalidArgument, "x"));
  ingest.on_malformed("livemap_SegmentObservation", {.camera_id = "cam-a", .seq = ~0ULL}, make_error(ErrorCode::kInvalidArgument, "x"));
  ASSERT_TRUE(f.store->flush());
  EXPECT_EQ(f.store->acked_seqs().at("cam-a"), 3u);
  EXPECT_EQ(count_rows(f.dir, "SELECT COUNT(*) FROM rejected_record WHERE seq = 2 AND reason = 'malformed'"), 1);
  EXPECT_EQ(ingest.counters().rejected[static_cast<std::size_t>(RejectReason::kMalformed)], 3u);
}

TEST(ClockFilter, TakesTheLeastDelayedSampleAndConfirmsStepsBack) {
  ClockFilter f;
  EXPECT_FALSE(f.offset_ms());
  for (int64_t s : {-40, -15, -90, -22}) f.add(s);  // offset 0, delays 15..90 ms
  EXPECT_EQ(*f.offset_ms(), -15);
  f.add(-60'000);  // one heartbeat delivered a minute late (after a reconnect)
  EXPECT_EQ(*f.offset_ms(), -15) << "one late sample moves nothing";
  f.add(-20);
  f.add(-3'600'010);  // the edge clock steps back an hour
  f.add(-3'600'030);
  EXPECT_EQ(*f.offset_ms(), -15) << "not yet confirmed";
  f.add(-3'600'020);
  EXPECT_EQ(*f.offset_ms(), -3'600'010) << "three in a row: the step is taken";
  EXPECT_EQ(f.steps(), 1u);
  f.add(5'000);  // and forward again: the maximum takes it at once
  EXPECT_EQ(*f.offset_ms(), 5'000);
  EXPECT_EQ(f.steps(), 2u);
}

TEST(CameraRegistry, AnEdgeClockSteppingBackKeepsTheCameraOnline) {
  FakeClock clock;
  CameraRegistry registry({{.id = "a"}}, std::chrono::seconds(3));
  for (int i = 0; i < 10; ++i) {
    // The edge clock jumps back an hour after the fifth heartbeat; heartbeats keep coming.
    const UtcTime edge = clock.utc_now() - (i >= 5 ? std::chrono::hours(1) : Duration{});
    registry.on_heartbeat(hb("a", edge), clock.utc_now(), clock.mono_now());
    clock.advance(std::chrono::seconds(1));
    const auto v = registry.snapshot(clock.mono_now());
    EXPECT_TRUE(v[0].online) << "heartbeat " << i;
    EXPECT_EQ(v[0].health->t_sent, edge) << "the newest heartbeat by receipt is shown";
  }
  EXPECT_EQ(std::chrono::duration_cast<std::chrono::minutes>(*registry.clock_offset("a")).count(), -60);
  EXPECT_TRUE(registry.snapshot(clock.mono_now())[0].clock.fault);
}

TEST(CameraRegistry, OnlineFollowsTheMonotonicAgeOfTheLastHeartbeat) {
  FakeClock clock;
  CameraRegistry registry({{.id = "a"}, {.id = "b"}}, std::chrono::seconds(3));
  auto view = [&](const std::string& id) {
    for (const auto& v : registry.snapshot(clock.mono_now())) {
      if (v.camera.id == id) return v;
    }
    return CameraView{};
  };
  EXPECT_FALSE(view("a").online);
  EXPECT_FALSE(view("a").health.has_value());
  registry.on_heartbeat(hb("a", clock.utc_now()), clock.utc_now(), clock.mono_now());
  EXPECT_TRUE(view("a").online);
  EXPECT_FALSE(view("b").online);
  clock.advance(std::chrono::milliseconds(2900));
  EXPECT_TRUE(view("a").online);
  clock.advance(std::chrono::milliseconds(200));
  EXPECT_FALSE(view("a").online);
  EXPECT_TRUE(view("a").health.has_value()) << "the last known status stays visible";

  // A stopping edge is offline at once.
  EdgeHealth stopping = hb("a", clock.utc_now());
  stopping.state = EdgeState::kStopping;
  registry.on_heartbeat(stopping, clock.utc_now(), clock.mono_now());
  EXPECT_FALSE(view("a").online);

  // Restored status (after a hub restart) is shown but offline.
  registry.restore(hb("b", UtcTime::from_ms(5)), UtcTime::from_ms(6));
  EXPECT_FALSE(view("b").online);
  EXPECT_EQ(view("b").t_last_heartbeat->ms(), 6);
}

}  // namespace
}  // namespace livemap::hub
