#include <gtest/gtest.h>

#include "hub/ingest/ingest.hpp"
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
      {"an hour in the future", hb("c", now + std::chrono::hours(1)), RejectReason::kClockSkew},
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
}

TEST(Ingest, AcceptsRegisteredCamerasAndCountsRejectsByReason) {
  test::TempDir dir;
  FakeClock clock;
  auto store = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store);
  ASSERT_TRUE((*store)->start());
  CameraRegistry registry({{.id = "cam-a", .name = "A"}}, std::chrono::seconds(3));
  Ingest ingest(kCfg, registry, **store, clock);

  ingest.on_record(hb("cam-a", clock.utc_now()));
  ingest.on_record(hb("intruder", clock.utc_now()));
  ingest.on_record(hb("intruder", clock.utc_now()));
  ingest.on_record(hb("cam-a", clock.utc_now() + std::chrono::hours(2)));
  ingest.on_record(SegmentObservation{.camera_id = "intruder"});
  ingest.on_malformed("livemap_EdgeHealth", make_error(ErrorCode::kInvalidArgument, "state has the unknown value 9"));
  ASSERT_TRUE((*store)->flush());

  const IngestCounters c = ingest.counters();
  EXPECT_EQ(c.accepted, 1u);
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kUnknownCamera)], 3u);
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kClockSkew)], 1u);
  EXPECT_EQ(c.rejected[static_cast<std::size_t>(RejectReason::kMalformed)], 1u);
  auto rows = (*store)->camera_status();
  ASSERT_TRUE(rows);
  ASSERT_EQ(rows->size(), 1u);
  EXPECT_EQ((*rows)[0].health.camera_id, "cam-a");
  (*store)->stop();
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
