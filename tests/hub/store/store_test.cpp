#include <gtest/gtest.h>

#include "hub/store/migrations.hpp"
#include "common/sqlite/sqlite.hpp"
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

TEST(SqliteStore, HeartbeatsAreStoredAndTheLatestStatusKept) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store) << store.error().message;
  ASSERT_TRUE((*store)->start());
  for (int i = 1; i <= 50; ++i) ASSERT_TRUE((*store)->put(heartbeat("cam-a", 1000 * i, i), UtcTime::from_ms(1000 * i + 5)));
  ASSERT_TRUE((*store)->put(heartbeat("cam-b", 7000, 3.5), UtcTime::from_ms(7005)));
  // An older heartbeat arriving late does not overwrite the newest status.
  ASSERT_TRUE((*store)->put(heartbeat("cam-a", 500, 99), UtcTime::from_ms(51'000)));
  ASSERT_TRUE((*store)->flush());

  auto status = (*store)->camera_status();
  ASSERT_TRUE(status) << status.error().message;
  ASSERT_EQ(status->size(), 2u);
  EXPECT_EQ((*status)[0].health.camera_id, "cam-a");
  EXPECT_DOUBLE_EQ((*status)[0].health.fps, 50.0);
  EXPECT_EQ((*status)[0].health.board, "rpi5");
  ASSERT_TRUE((*status)[0].health.temperature_c);
  EXPECT_DOUBLE_EQ(*(*status)[0].health.temperature_c, 41.5);
  EXPECT_EQ((*status)[0].t_received.ms(), 50'005);
  EXPECT_DOUBLE_EQ((*status)[1].health.fps, 3.5);

  auto history = (*store)->health_history("cam-a", UtcTime::from_ms(10'000), UtcTime::from_ms(20'000), 100);
  ASSERT_TRUE(history);
  ASSERT_EQ(history->size(), 10u);
  EXPECT_EQ(history->front().health.t_sent.ms(), 10'000);
  EXPECT_EQ(history->back().health.t_sent.ms(), 19'000);

  const StoreStats s = (*store)->stats();
  EXPECT_EQ(s.committed, 52u);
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
    for (int i = 0; i < 1000; ++i) ASSERT_TRUE((*store)->put(heartbeat("cam-" + std::to_string(i % 7), i, 1), UtcTime::from_ms(i)));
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

}  // namespace
}  // namespace livemap::hub
