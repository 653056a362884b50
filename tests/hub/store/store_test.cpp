#include <cmath>
#include <mutex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "hub/store/migrations.hpp"
#include "common/sqlite/sqlite.hpp"
#include "hub/live/live_map.hpp"
#include "hub/store/store.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub {
namespace {

EdgeHealth heartbeat(const std::string& cam, int64_t t_ms, double fps) {
  return EdgeHealth{.camera_id = cam, .t_sent = UtcTime::from_ms(t_ms), .state = EdgeState::kRunning, .fps = fps,
                    .frames_total = static_cast<uint64_t>(t_ms / 100), .uptime_s = 5, .temperature_c = 41.5,
                    .outbox_depth = 3, .last_seq = 7, .software_version = "0.1.0", .board = "rpi5"};
}

TEST(Migrations, FreshDatabaseGetsTheWholeSchemaInWalMode) {
  test::TempDir dir;
  auto db = sql::Database::open(dir / "sub/dir/hub.sqlite3");
  ASSERT_TRUE(db) << db.error().message;
  ASSERT_TRUE(migrate(*db, 1000));
  EXPECT_EQ(*db->query_int("SELECT MAX(version) FROM schema_migrations"), migrations().back().version);
  EXPECT_EQ(*db->query_text("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(*db->query_int("PRAGMA synchronous"), 1) << "NORMAL";
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM sqlite_master WHERE name IN ('camera_status', 'edge_health')"), 2);
  // Running again changes nothing.
  ASSERT_TRUE(migrate(*db, 2000));
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM schema_migrations"), static_cast<int64_t>(migrations().size()));
}

// The README's schema table lists the status and health tables' columns in the database's
// order (people write `SELECT *` against it): every column, none extra, in order.
TEST(Migrations, TheReadmeListsTheStatusColumnsInTheDatabasesOrder) {
  test::TempDir dir;
  auto db = sql::Database::open(dir / "hub.sqlite3");
  ASSERT_TRUE(db) << db.error().message;
  ASSERT_TRUE(migrate(*db, 1000));
  const std::string readme = test::read_file(test::source_dir() / "README.md");
  for (const std::string table : {"camera_status", "edge_health"}) {
    std::vector<std::string> actual;
    auto st = db->prepare("SELECT name FROM pragma_table_info('" + table + "') ORDER BY cid");
    ASSERT_TRUE(st) << st.error().message;
    for (;;) {
      auto more = st->step();
      ASSERT_TRUE(more);
      if (!*more) break;
      actual.push_back(st->column_text(0));
    }
    // The row "| `table` | what | columns | …": the backticked names of its third cell, up to
    // its indexes.
    const auto row_at = readme.find("\n| `" + table + "` |");
    ASSERT_NE(row_at, std::string::npos) << table;
    const std::string row = readme.substr(row_at + 1, readme.find('\n', row_at + 1) - row_at - 1) + " ";
    std::vector<std::string> cells;
    for (std::size_t a = 1, b; (b = row.find(" | ", a)) != std::string::npos; a = b + 3) cells.push_back(row.substr(a, b - a));
    ASSERT_GE(cells.size(), 3u) << row;
    std::string columns = cells[2];
    columns = columns.substr(0, columns.find("; index"));
    std::vector<std::string> documented;
    for (std::size_t a = 0; (a = columns.find('`', a)) != std::string::npos;) {
      const std::size_t b = columns.find('`', a + 1);
      documented.push_back(columns.substr(a + 1, b - a - 1));
      a = b + 1;
    }
    EXPECT_EQ(documented, actual) << table << ": " << row;
  }
}

TEST(Migrations, Version7SplitsTheRollupsByCameraAndKeepsWhatItCannotSplit) {
  test::TempDir dir;
  auto db = sql::Database::open(dir / "hub.sqlite3");
  ASSERT_TRUE(db) << db.error().message;
  // A database of version 6: two cameras' windows of one minute summed into one rollup row,
  // and an older bucket whose windows retention already deleted.
  std::vector<Migration> up_to_6(migrations().begin(), migrations().begin() + 6);
  ASSERT_EQ(up_to_6.back().version, 6);
  for (const Migration& m : up_to_6) {
    ASSERT_TRUE(db->exec(m.sql)) << m.name;
  }
  ASSERT_TRUE(db->exec("CREATE TABLE schema_migrations (version INTEGER PRIMARY KEY, name TEXT NOT NULL, applied_ms INTEGER NOT NULL) STRICT"));
  ASSERT_TRUE(db->exec("INSERT INTO schema_migrations VALUES (1, 'v', 0), (2, 'v', 0), (3, 'v', 0), (4, 'v', 0), (5, 'v', 0), (6, 'v', 0)"));
  const char* window = "INSERT INTO segment_observation (camera_id, seq, segment_id, window_start_ms, window_ms, count, n_unknown,"
                       " n_person, n_bicycle, n_car, n_motorcycle, n_bus, n_truck, flow_vph, speed_mean_mps, speed_sd_mps,"
                       " density_vpkm, occupancy, samples, t_received_ms) VALUES ";
  ASSERT_TRUE(db->exec(std::string(window) + "('a', 1, 's1', 1800000060000, 60000, 12, 0, 0, 0, 12, 0, 0, 0, 720, 10, 1, 20, 0.1, 12, 0),"
                                             "('b', 1, 's1', 1800000060000, 60000, 10, 0, 0, 0, 10, 0, 0, 0, 600, 10, 1, 17, 0.1, 10, 0)"));
  ASSERT_TRUE(db->exec("INSERT INTO segment_1m VALUES ('s1', 1800000060000, 2, 22, 120000, 79200000, 2220000, 12000, 22, 220, 2222),"
                       " ('s1', 1799999940000, 1, 7, 60000, 25200000, 0, 0, 7, 70, 707)"));
  ASSERT_TRUE(migrate(*db, 1000));
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_1m WHERE bucket_ms = 1800000060000"), 2) << "one row per camera";
  EXPECT_EQ(*db->query_int("SELECT count FROM segment_1m WHERE bucket_ms = 1800000060000 AND camera_id = 'a'"), 12);
  EXPECT_EQ(*db->query_int("SELECT count FROM segment_1m WHERE bucket_ms = 1799999940000 AND camera_id = ''"), 7)
      << "a bucket without its windows is kept as it was";
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_15m WHERE bucket_ms = 1800000000000"), 2) << "the 15-min table, rebuilt per camera";
}

TEST(Migrations, ADatabaseFromANewerHubIsRefused) {
  test::TempDir dir;
  auto db = sql::Database::open(dir / "hub.sqlite3");
  ASSERT_TRUE(db);
  ASSERT_TRUE(migrate(*db, 1000));
  ASSERT_TRUE(db->exec("INSERT INTO schema_migrations VALUES (999, 'future', 0)"));
  auto st = migrate(*db, 1000);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("schema version 999, newer than this hub's"), std::string::npos) << st.error().message;
}

TEST(SqliteStore, AFileThatIsNotADatabaseIsRefusedAndLeftAlone) {
  test::TempDir dir;
  const std::string garbage(4096, 'G');
  test::write_file(dir / "hub.sqlite3", garbage);
  SystemClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_FALSE(store);
  EXPECT_EQ(store.error().code, ErrorCode::kCorrupt) << store.error().message;
  EXPECT_NE(store.error().message.find("hub.sqlite3"), std::string::npos);
  EXPECT_EQ(test::read_file(dir / "hub.sqlite3"), garbage);
}

TEST(SqliteStore, CameraGeometryIsKeptPerCameraWithSinceWhenItHasBeenThatGeometry) {
  test::TempDir dir;
  FakeClock clock;
  CameraInfo info{.camera_id = "cam-a", .t_sent = UtcTime::from_ms(900),
                  .pose = CameraPose{.position_in_site_m = {1, 2, 9.5}, .yaw_deg = 271.5, .pitch_deg = -25, .roll_deg = 0.5},
                  .hfov_deg = 60, .vfov_deg = 35, .width_px = 1280, .height_px = 720, .fps = 10,
                  .geometry_hash = 0x8000'0000'0000'0001ULL, .coverage_area_m2 = 150,
                  .coverage_in_site_m = {{0, 0}, {15, 0}, {15, 10}, {0, 10}}};
  {
    auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
    ASSERT_TRUE(store) << store.error().message;
    ASSERT_TRUE((*store)->start());
    ASSERT_TRUE((*store)->put(info, UtcTime::from_ms(1000)));
    CameraInfo faster = info;  // the same geometry at another frame rate
    faster.fps = 12.5;
    ASSERT_TRUE((*store)->put(faster, UtcTime::from_ms(2000)));
    CameraInfo stale = info;   // received before the last one: ignored
    stale.fps = 1;
    ASSERT_TRUE((*store)->put(stale, UtcTime::from_ms(1500)));
    ASSERT_TRUE((*store)->put(CameraInfo{.camera_id = "cam-h", .t_sent = UtcTime::from_ms(5), .width_px = 320, .height_px = 240},
                              UtcTime::from_ms(1200)));
    ASSERT_TRUE((*store)->flush());
    auto rows = (*store)->camera_info();
    ASSERT_TRUE(rows) << rows.error().message;
    ASSERT_EQ(rows->size(), 2u);
    const StoredCameraInfo& a = (*rows)[0];
    EXPECT_EQ(a.info.camera_id, "cam-a");
    EXPECT_DOUBLE_EQ(a.info.fps, 12.5);
    EXPECT_EQ(a.t_received.ms(), 2000);
    EXPECT_EQ(a.geometry_since.ms(), 1000) << "the geometry is unchanged since the first";
    EXPECT_EQ(a.info.geometry_hash, 0x8000'0000'0000'0001ULL) << "all 64 bits survive SQLite's signed integers";
    ASSERT_TRUE(a.info.pose);
    EXPECT_DOUBLE_EQ(a.info.pose->yaw_deg, 271.5);
    EXPECT_DOUBLE_EQ(a.info.pose->position_in_site_m.z, 9.5);
    ASSERT_EQ(a.info.coverage_in_site_m.size(), 4u);
    EXPECT_DOUBLE_EQ(a.info.coverage_in_site_m[2].x, 15);
    EXPECT_FALSE((*rows)[1].info.pose) << "a homography camera has no pose";
    EXPECT_TRUE((*rows)[1].info.coverage_in_site_m.empty());
    CameraInfo moved = info;  // re-calibrated: a new geometry from now on
    moved.geometry_hash = 42;
    moved.pose->yaw_deg = 10;
    ASSERT_TRUE((*store)->put(moved, UtcTime::from_ms(3000)));
    ASSERT_TRUE((*store)->flush());
    (*store)->stop();
  }
  // On disk: a new store on the same file reads it back.
  auto again = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(again) << again.error().message;
  auto rows = (*again)->camera_info();
  ASSERT_TRUE(rows);
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0].geometry_since.ms(), 3000);
  EXPECT_DOUBLE_EQ((*rows)[0].info.pose->yaw_deg, 10);
}

TEST(SqliteStore, HeartbeatsAreStoredAndTheLatestStatusKept) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store) << store.error().message;
  ASSERT_TRUE((*store)->start());
  for (int i = 1; i <= 50; ++i) ASSERT_TRUE((*store)->put(heartbeat("cam-a", 1000 * i, i), UtcTime::from_ms(1000 * i + 5)));
  ASSERT_TRUE((*store)->put(heartbeat("cam-b", 7000, 3.5), UtcTime::from_ms(7005)));
  // The newest by the hub's receipt wins: an edge clock that stepped back (t_sent 500 ms)
  // still updates the status, and a heartbeat the hub received earlier does not.
  EdgeHealth stepped = heartbeat("cam-a", 500, 50);
  stepped.clock_sync = ClockSync::kSynchronised;
  stepped.clock_max_error_ms = 16;
  ASSERT_TRUE((*store)->put(stepped, UtcTime::from_ms(51'000)));
  ASSERT_TRUE((*store)->put(heartbeat("cam-a", 99'000, 99), UtcTime::from_ms(40'000)));
  ASSERT_TRUE((*store)->flush());

  auto status = (*store)->camera_status();
  ASSERT_TRUE(status) << status.error().message;
  ASSERT_EQ(status->size(), 2u);
  EXPECT_EQ((*status)[0].health.camera_id, "cam-a");
  EXPECT_DOUBLE_EQ((*status)[0].health.fps, 50.0);
  EXPECT_EQ((*status)[0].health.board, "rpi5");
  ASSERT_TRUE((*status)[0].health.temperature_c);
  EXPECT_DOUBLE_EQ(*(*status)[0].health.temperature_c, 41.5);
  EXPECT_EQ((*status)[0].t_received.ms(), 51'000);
  EXPECT_EQ((*status)[0].health.t_sent.ms(), 500);
  EXPECT_EQ((*status)[0].health.clock_sync, ClockSync::kSynchronised) << "the edge's clock state is kept";
  EXPECT_EQ((*status)[0].health.clock_max_error_ms, 16u);
  EXPECT_DOUBLE_EQ((*status)[1].health.fps, 3.5);

  auto history = (*store)->health_history("cam-a", UtcTime::from_ms(10'000), UtcTime::from_ms(20'000), 100);
  ASSERT_TRUE(history);
  ASSERT_EQ(history->size(), 10u);
  EXPECT_EQ(history->front().health.t_sent.ms(), 10'000);
  EXPECT_EQ(history->back().health.t_sent.ms(), 19'000);

  const StoreStats s = (*store)->stats();
  EXPECT_EQ(s.committed, 53u);
  EXPECT_EQ(s.failed, 0u);
  EXPECT_GT(s.db_bytes, 0);
  (*store)->stop();
}

TEST(SqliteStore, DataSurvivesReopeningAndTheFileChecksOut) {
  test::TempDir dir;
  FakeClock clock;
  {
    auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
    ASSERT_TRUE(store);
    ASSERT_TRUE((*store)->start());
    const int64_t t0 = clock.utc_now().ms();
    for (int i = 0; i < 1000; ++i) ASSERT_TRUE((*store)->put(heartbeat("cam-" + std::to_string(i % 7), t0 + i, 1), UtcTime::from_ms(t0 + i)));
    (*store)->stop();  // commits what is queued
  }
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store) << store.error().message;
  auto status = (*store)->camera_status();
  ASSERT_TRUE(status);
  EXPECT_EQ(status->size(), 7u);
  auto db = sql::Database::open(dir / "hub.sqlite3");
  ASSERT_TRUE(db);
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM edge_health"), 1000);
  EXPECT_EQ(*db->query_text("PRAGMA integrity_check"), "ok");
}

TEST(SqliteStore, PutBeforeStartOrAfterStopIsRefusedNotLost) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  auto st = (*store)->put(heartbeat("c", 1, 1), UtcTime::from_ms(1));
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, ErrorCode::kUnavailable);
  ASSERT_TRUE((*store)->start());
  ASSERT_TRUE((*store)->put(heartbeat("c", 1, 1), UtcTime::from_ms(1)));
  (*store)->stop();
  EXPECT_FALSE((*store)->put(heartbeat("c", 2, 1), UtcTime::from_ms(2)));
  EXPECT_EQ((*store)->stats().committed, 1u);
}

TEST(SqliteStore, AFullQueuePushesBackInsteadOfGrowingWithoutBound) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3", .max_queue = 10}, clock);
  ASSERT_TRUE(store);
  ASSERT_TRUE((*store)->start());
  // Hold the write lock from another connection so the writer cannot drain.
  auto blocker = sql::Database::open(dir / "hub.sqlite3");
  ASSERT_TRUE(blocker);
  ASSERT_TRUE(blocker->exec("BEGIN IMMEDIATE"));
  int refused = 0;
  for (int i = 0; i < 200; ++i) {
    if (!(*store)->put(heartbeat("c", i, 1), UtcTime::from_ms(i))) ++refused;
  }
  EXPECT_GT(refused, 0);
  ASSERT_TRUE(blocker->exec("COMMIT"));
  ASSERT_TRUE((*store)->flush());
  const StoreStats s = (*store)->stats();
  EXPECT_EQ(s.committed + s.failed, s.queued);
  EXPECT_EQ(s.failed, 0u) << "a busy database is retried, not dropped";
  EXPECT_EQ(s.queued, 200u - static_cast<uint64_t>(refused));
  (*store)->stop();
}


SegmentObservation segment(const std::string& cam, uint64_t seq, const std::string& seg, int64_t t_ms, double flow,
                           double speed, double sd, uint16_t samples) {
  SegmentObservation o;
  o.camera_id = cam;
  o.seq = seq;
  o.segment_id = seg;
  o.window_start = UtcTime::from_ms(t_ms);
  o.window = std::chrono::seconds(20);
  o.count = 5;
  o.counts_by_class[static_cast<int>(ObjectClass::kCar)] = 5;
  o.flow_vph = flow;
  o.speed_mean_mps = speed;
  o.speed_sd_mps = sd;
  o.density_vpkm = flow / (speed * 3.6);
  o.occupancy = 0.1;
  o.samples = samples;
  return o;
}

struct AckLog {
  std::mutex mu;
  std::vector<std::pair<std::string, uint64_t>> acks;
  uint64_t last(const std::string& cam) {
    std::lock_guard l(mu);
    uint64_t v = 0;
    for (auto& [c, s] : acks) if (c == cam) v = s;
    return v;
  }
};

TEST(SqliteStore, ReliableRecordsAreIdempotentAndAckedOnlyAfterCommitUpToTheFirstGap) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  AckLog log;
  (*store)->set_ack_listener([&](const std::string& c, uint64_t s) {
    // Called after commit: what it acknowledges is already readable from another connection.
    auto db = sql::Database::open(dir / "hub.sqlite3", true);
    auto n = db->query_int("SELECT COUNT(*) FROM segment_observation WHERE camera_id = '" + c + "' AND seq <= " + std::to_string(s));
    EXPECT_TRUE(n);
    EXPECT_EQ(*n, static_cast<int64_t>(s)) << "ack " << s << " sent before its rows were committed";
    std::lock_guard l(log.mu);
    log.acks.emplace_back(c, s);
  });
  ASSERT_TRUE((*store)->start());
  for (uint64_t seq : {1, 2, 3, 5, 6}) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 60'000 * seq, 600, 10, 1, 4), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), 3u) << "4 is missing: the ack stops before the gap";
  // Duplicates (a replay after reconnect) change nothing but are acknowledged again.
  for (uint64_t seq : {2, 3}) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 0, 1, 1, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-a", 4, "s1", 240'000, 600, 10, 1, 4), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), 6u);
  EXPECT_EQ((*store)->stats().duplicates, 2u);
  EXPECT_EQ((*store)->acked_seqs().at("cam-a"), 6u);
  auto db = sql::Database::open(dir / "hub.sqlite3", true);
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_observation"), 6);
  EXPECT_EQ(*db->query_int("SELECT COUNT(DISTINCT seq) FROM segment_observation"), 6);
  EXPECT_DOUBLE_EQ(*db->query_int("SELECT CAST(SUM(flow_vph) AS INTEGER) FROM segment_observation"), 3600)
      << "the duplicate with flow 1 did not overwrite the original";
  (*store)->stop();
}

TEST(SqliteStore, TheEdgesOutboxFloorLetsTheAckPassDroppedRecords) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  AckLog log;
  (*store)->set_ack_listener([&](const std::string& c, uint64_t s) { std::lock_guard l(log.mu); log.acks.emplace_back(c, s); });
  ASSERT_TRUE((*store)->start());
  for (uint64_t seq : {1, 2, 10, 11}) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 1000, 1, 1, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), 2u);
  EdgeHealth h = heartbeat("cam-a", clock.utc_now().ms(), 7);
  h.outbox_floor_seq = 10;  // the edge dropped 3..9 when its outbox was full
  ASSERT_TRUE((*store)->put(h, clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), 11u);
  EXPECT_EQ((*store)->stats().lost_at_edge, 7u);

  // A new outbox of the same camera starts from the clock (ms x 1000): its floor moves the
  // ack past the unused seqs between the two, which are no loss.
  const uint64_t start = 1'797'000'000'000'001ULL;
  for (uint64_t seq = start; seq < start + 3; ++seq) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 1000, 1, 1, 1, 1), clock.utc_now()));
  h.outbox_floor_seq = start;
  h.last_seq = start + 2;
  ASSERT_TRUE((*store)->put(h, clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), start + 2);
  EXPECT_EQ((*store)->stats().lost_at_edge, 7u) << "a sequence restart is not counted as lost";
  (*store)->stop();
}

TEST(SqliteStore, AFloorPastEverythingReceivedIsHeldBackToTheRecordsStored) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  AckLog log;
  (*store)->set_ack_listener([&](const std::string& c, uint64_t s) { std::lock_guard l(log.mu); log.acks.emplace_back(c, s); });
  ASSERT_TRUE((*store)->start());
  for (uint64_t seq : {1, 2, 3, 9}) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 1000, 1, 1, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  ASSERT_EQ(log.last("cam-a"), 3u);
  // A heartbeat no real edge sends: its floor is 5 million seqs past the last record.
  EdgeHealth forged = heartbeat("cam-a", clock.utc_now().ms(), 7);
  forged.outbox_floor_seq = forged.last_seq = 5'000'000;
  ASSERT_TRUE((*store)->put(forged, clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), 9u) << "the floor skips only the gap below a stored seq";
  EXPECT_EQ((*store)->stats().floors_held, 1u);
  EXPECT_EQ((*store)->stats().lost_at_edge, 5u);
  // The edge's own records after 9 are still waited for and acknowledged in order.
  for (uint64_t seq = 10; seq <= 12; ++seq) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 1000, 1, 1, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), 12u);
  EXPECT_EQ((*store)->acked_seqs().at("cam-a"), 12u);
  auto db = sql::Database::open(dir / "hub.sqlite3", true);
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_observation"), 7);
  (*store)->stop();
}

TEST(SqliteStore, AcksSurviveARestart) {
  test::TempDir dir;
  FakeClock clock;
  {
    auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
    ASSERT_TRUE(store);
    ASSERT_TRUE((*store)->start());
    for (uint64_t seq = 1; seq <= 100; ++seq) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 1000, 1, 1, 1, 1), clock.utc_now()));
    (*store)->stop();
  }
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  EXPECT_EQ((*store)->acked_seqs().at("cam-a"), 100u);
  AckLog log;
  (*store)->set_ack_listener([&](const std::string& c, uint64_t s) { std::lock_guard l(log.mu); log.acks.emplace_back(c, s); });
  ASSERT_TRUE((*store)->start());
  // The edge never heard the last ack and replays 90..100: re-acknowledged at 100, not stored twice.
  for (uint64_t seq = 90; seq <= 101; ++seq) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", 1000, 1, 1, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  EXPECT_EQ(log.last("cam-a"), 101u);
  EXPECT_EQ((*store)->stats().duplicates, 11u);
  (*store)->stop();
}

TEST(SqliteStore, RollupsMergeWindowsExactlyAndCountASegmentOnce) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  ASSERT_TRUE((*store)->start());
  const int64_t t0 = 1'700'000'100'000 - 1'700'000'100'000 % 900'000;  // a 15-min boundary
  // Three 20 s windows of cam-a in the first minute; cam-b sees the same vehicles, worse (2
  // objects measured). In the next minute cam-b has the better view (9 against 8).
  ASSERT_TRUE((*store)->put(segment("cam-a", 1, "s1", t0, 600, 10, 1, 4), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-a", 2, "s1", t0 + 20'000, 900, 12, 2, 6), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-a", 3, "s1", t0 + 40'000, 300, 8, 0, 2), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-b", 1, "s1", t0, 500, 9, 1, 2), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-a", 4, "s1", t0 + 60'000, 1200, 14, 1, 8), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-b", 2, "s1", t0 + 60'000, 1100, 13, 1, 9), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-a", 5, "other", t0, 50, 5, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());

  auto raw = (*store)->segment_series("s1", UtcTime::from_ms(t0), UtcTime::from_ms(t0 + 900'000), SeriesSource::kRaw, {}, 100);
  ASSERT_TRUE(raw) << raw.error().message;
  ASSERT_EQ(raw->size(), 6u) << "raw: every camera's window";

  auto m1 = (*store)->segment_series("s1", UtcTime::from_ms(t0), UtcTime::from_ms(t0 + 900'000), SeriesSource::kRollup1m,
                                     std::chrono::minutes(1), 100);
  ASSERT_TRUE(m1) << m1.error().message;
  ASSERT_EQ(m1->size(), 2u);
  const SegmentPoint& p = (*m1)[0];
  EXPECT_EQ(p.t.ms(), t0);
  EXPECT_EQ(p.observations, 3u) << "cam-a's three windows, not cam-b's as well";
  EXPECT_EQ(p.count, 15u) << "counted once: not 20";
  EXPECT_NEAR(p.flow_vph, (600 + 900 + 300) / 3.0, 1e-9);  // equal windows: the mean
  EXPECT_EQ(p.samples, 12u);
  const double mean = (10 * 4 + 12 * 6 + 8 * 2) / 12.0;
  EXPECT_NEAR(p.speed_mean_mps, mean, 1e-9);
  const double m2 = (4 * (1 + 100) + 6 * (4 + 144) + 2 * (0 + 64)) / 12.0;
  EXPECT_NEAR(p.speed_sd_mps, std::sqrt(m2 - mean * mean), 1e-9) << "pooled sd of the three windows";
  EXPECT_EQ((*m1)[1].count, 5u);
  EXPECT_DOUBLE_EQ((*m1)[1].flow_vph, 1100) << "the second minute is cam-b's, the better view";

  // Over 15 min cam-a measured more (20 objects against 11): its four windows; a 15-min step
  // over the 1-min table agrees with the 15-min table.
  auto m15 = (*store)->segment_series("s1", UtcTime::from_ms(t0), UtcTime::from_ms(t0 + 900'000), SeriesSource::kRollup15m,
                                      std::chrono::minutes(15), 100);
  auto m1as15 = (*store)->segment_series("s1", UtcTime::from_ms(t0), UtcTime::from_ms(t0 + 900'000), SeriesSource::kRollup1m,
                                         std::chrono::minutes(15), 100);
  ASSERT_TRUE(m15);
  ASSERT_TRUE(m1as15);
  ASSERT_EQ(m15->size(), 1u);
  ASSERT_EQ(m1as15->size(), 1u);
  EXPECT_EQ((*m15)[0].observations, 4u);
  EXPECT_EQ((*m15)[0].count, 20u);
  EXPECT_NEAR((*m15)[0].flow_vph, 750, 1e-9);
  EXPECT_EQ((*m1as15)[0].count, 20u);
  EXPECT_NEAR((*m15)[0].speed_mean_mps, (*m1as15)[0].speed_mean_mps, 1e-12);

  auto latest = (*store)->latest_segment_observations(UtcTime::from_ms(t0));
  ASSERT_TRUE(latest);
  ASSERT_EQ(latest->size(), 3u) << "one per (segment, camera)";
  EXPECT_EQ((*latest)[1].segment_id, "s1");
  EXPECT_EQ((*latest)[1].camera_id, "cam-a");
  EXPECT_DOUBLE_EQ((*latest)[1].flow_vph, 1200) << "cam-a's newest window";
  EXPECT_EQ((*latest)[2].camera_id, "cam-b");
  (*store)->stop();
}

TEST(SqliteStore, AChosenViewGivesTheSeriesItsCountsWhereItHasThem) {
  test::TempDir dir;
  FakeClock clock;
  // s1 takes cam-b's counts (fusion.count_views), though cam-a measures more.
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3", .count_views = {{"s1", "cam-b"}}}, clock);
  ASSERT_TRUE(store);
  ASSERT_TRUE((*store)->start());
  const int64_t t0 = 1'700'000'100'000 - 1'700'000'100'000 % 900'000;
  ASSERT_TRUE((*store)->put(segment("cam-a", 1, "s1", t0, 600, 10, 1, 8), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-b", 1, "s1", t0, 500, 9, 1, 3), clock.utc_now()));
  // The next minute only cam-a saw: its view, the chosen one having no row.
  ASSERT_TRUE((*store)->put(segment("cam-a", 2, "s1", t0 + 60'000, 1200, 14, 1, 8), clock.utc_now()));
  // s2 has no chosen view: the best one.
  ASSERT_TRUE((*store)->put(segment("cam-a", 3, "s2", t0, 600, 10, 1, 8), clock.utc_now()));
  ASSERT_TRUE((*store)->put(segment("cam-b", 2, "s2", t0, 500, 9, 1, 3), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  auto s1 = (*store)->segment_series("s1", UtcTime::from_ms(t0), UtcTime::from_ms(t0 + 900'000), SeriesSource::kRollup1m,
                                     std::chrono::minutes(1), 100);
  ASSERT_TRUE(s1) << s1.error().message;
  ASSERT_EQ(s1->size(), 2u);
  EXPECT_DOUBLE_EQ((*s1)[0].flow_vph, 500) << "cam-b's window, though cam-a measured more";
  EXPECT_EQ((*s1)[0].samples, 3u);
  EXPECT_DOUBLE_EQ((*s1)[1].flow_vph, 1200) << "where cam-b has no window, the best view";
  auto s2 = (*store)->segment_series("s2", UtcTime::from_ms(t0), UtcTime::from_ms(t0 + 900'000), SeriesSource::kRollup1m,
                                     std::chrono::minutes(1), 100);
  ASSERT_TRUE(s2);
  ASSERT_EQ(s2->size(), 1u);
  EXPECT_DOUBLE_EQ((*s2)[0].flow_vph, 600) << "no chosen view: the best (cam-a, 8 objects against 3)";
  (*store)->stop();
}

TEST(SqliteStore, TheSeriesCountsFromTheViewThatFollowsEachObjectLongest) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  ASSERT_TRUE((*store)->start());
  const int64_t t0 = 1'700'000'100'000 - 1'700'000'100'000 % 900'000;
  auto timed = [](SegmentObservation o, double seconds) {
    o.time_spent_s = seconds;
    return o;
  };
  // Minute 1: cam-a measures 10 objects of 4 s, cam-b 9 of 8 s: cam-b counts (as live).
  ASSERT_TRUE((*store)->put(timed(segment("cam-a", 1, "s1", t0, 700, 10, 1, 10), 40), clock.utc_now()));
  ASSERT_TRUE((*store)->put(timed(segment("cam-b", 1, "s1", t0, 540, 10, 1, 9), 72), clock.utc_now()));
  // Minute 2: cam-b saw only 5 of cam-a's 10, however long: cam-a counts.
  ASSERT_TRUE((*store)->put(timed(segment("cam-a", 2, "s1", t0 + 60'000, 700, 10, 1, 10), 40), clock.utc_now()));
  ASSERT_TRUE((*store)->put(timed(segment("cam-b", 2, "s1", t0 + 60'000, 300, 10, 1, 5), 60), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  auto m1 = (*store)->segment_series("s1", UtcTime::from_ms(t0), UtcTime::from_ms(t0 + 900'000), SeriesSource::kRollup1m,
                                     std::chrono::minutes(1), 100);
  ASSERT_TRUE(m1) << m1.error().message;
  ASSERT_EQ(m1->size(), 2u);
  EXPECT_DOUBLE_EQ((*m1)[0].flow_vph, 540) << "cam-b's window: it follows each object twice as long";
  EXPECT_DOUBLE_EQ((*m1)[1].flow_vph, 700) << "cam-a's: cam-b measured fewer than 80 % of its objects";
  // The live state agrees with the history (one rule).
  std::vector<std::pair<SegmentObservation, UtcTime>> minute1 = {{timed(segment("cam-a", 1, "s1", t0, 700, 10, 1, 10), 40), clock.utc_now()},
                                                                 {timed(segment("cam-b", 1, "s1", t0, 540, 10, 1, 9), 72), clock.utc_now()}};
  EXPECT_EQ(fuse("s1", minute1).count_camera, "cam-b");
  // The times are on disk.
  auto db = sql::Database::open(dir / "hub.sqlite3", true);
  ASSERT_TRUE(db);
  EXPECT_EQ(*db->query_int("SELECT CAST(time_spent_s AS INTEGER) FROM segment_15m WHERE camera_id = 'cam-a'"), 80) << "40 s in each minute";
  (*store)->stop();
}

TEST(SqliteStore, RetentionDeletesOnlyWhatIsOlderThanThePolicy) {
  test::TempDir dir;
  FakeClock clock;
  RetentionPolicy policy;
  policy.raw = std::chrono::hours(1);
  policy.every = std::chrono::milliseconds(50);
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3", .retention = policy}, clock);
  ASSERT_TRUE(store);
  ASSERT_TRUE((*store)->start());
  for (uint64_t seq = 1; seq <= 10; ++seq) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", clock.utc_now().ms(), 1, 1, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  clock.advance(std::chrono::minutes(90));
  for (uint64_t seq = 11; seq <= 13; ++seq) ASSERT_TRUE((*store)->put(segment("cam-a", seq, "s1", clock.utc_now().ms(), 1, 1, 1, 1), clock.utc_now()));
  ASSERT_TRUE((*store)->flush());
  auto db = sql::Database::open(dir / "hub.sqlite3", true);
  // The writer applies the policy every 50 ms of the (fake) clock: keep it moving.
  ASSERT_TRUE(test::eventually([&] {
    clock.advance(std::chrono::milliseconds(100));
    return *db->query_int("SELECT COUNT(*) FROM segment_observation") == 3;
  }, std::chrono::seconds(5), std::chrono::milliseconds(20)));
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_1m"), 2) << "rollups follow their own, longer retention";
  EXPECT_TRUE(test::eventually([&] { return (*store)->stats().retention_deleted == 10u; }, std::chrono::seconds(2)));
  (*store)->stop();
}

}  // namespace
}  // namespace livemap::hub
