#include <cmath>

#include <gtest/gtest.h>

#include "hub/live/live_map.hpp"

namespace livemap::hub {
namespace {

SegmentObservation obs(const std::string& cam, int64_t t_s, double flow, double speed, double sd, uint16_t n, int window_s = 60) {
  SegmentObservation o;
  o.camera_id = cam;
  o.segment_id = "s1";
  o.window_start = UtcTime::from_ms(t_s * 1000);
  o.window = std::chrono::seconds(window_s);
  o.count = n;
  o.flow_vph = flow;
  o.speed_mean_mps = speed;
  o.speed_sd_mps = sd;
  o.density_vpkm = flow / (speed * 3.6);
  o.samples = n;
  // Camera a counts cars, camera b people.
  o.counts_by_class[static_cast<int>(cam == "a" ? ObjectClass::kCar : ObjectClass::kPerson)] = n;
  return o;
}

TEST(Fuse, OverlappingCamerasCountOnceAndStaleOnesAreLeftOut) {
  const UtcTime t = UtcTime::from_ms(1'000'000);
  // Two cameras over the same minute: the count is the best view's (b measured 30 objects, a 10),
  // never the sum; speeds are pooled, weighted by samples.
  SegmentState s = fuse("s1", {{obs("a", 1000, 600, 10, 1, 10), t}, {obs("b", 1000, 900, 14, 2, 30), t}});
  EXPECT_EQ(s.cameras, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(s.count_camera, "b");
  EXPECT_EQ(s.count, 30u) << "not 40: the two cameras see the same vehicles";
  EXPECT_DOUBLE_EQ(s.flow_vph, 900);
  EXPECT_DOUBLE_EQ(s.speed_mps, (10 * 10 + 14 * 30) / 40.0);
  const double m2 = (10 * (1 + 100) + 30 * (4 + 196)) / 40.0;
  EXPECT_NEAR(s.speed_spread_mps, std::sqrt(m2 - s.speed_mps * s.speed_mps), 1e-12);
  EXPECT_NEAR(s.speed_sd_mps, s.speed_spread_mps / std::sqrt(40.0), 1e-12);
  EXPECT_NEAR(s.flow_sd_vph, std::sqrt(30.0) * 60, 1e-9);
  EXPECT_EQ(s.counts_by_class[static_cast<int>(ObjectClass::kPerson)], 30u);
  EXPECT_EQ(s.counts_by_class[static_cast<int>(ObjectClass::kCar)], 0u) << "a's classes are not added to b's";
  // The same vehicles through two equal views: the count stays the one camera's.
  SegmentState same = fuse("s1", {{obs("a", 1000, 600, 10, 1, 12), t}, {obs("c", 1000, 600, 10, 1, 12), t}});
  EXPECT_EQ(same.count, 12u);
  EXPECT_EQ(same.count_camera, "a") << "ties go to the first id, so the choice is stable";
  // A camera whose last window is two windows old no longer counts.
  SegmentState t2 = fuse("s1", {{obs("a", 1000, 600, 10, 1, 10), t}, {obs("b", 1180, 900, 14, 2, 30), t}});
  EXPECT_EQ(t2.cameras, (std::vector<std::string>{"b"}));
  EXPECT_DOUBLE_EQ(t2.flow_vph, 900);
}

TEST(Fuse, TheCountViewIsTheOneThatFollowsEachObjectLongestAmongThoseThatSeeThemAll) {
  const UtcTime t = UtcTime::from_ms(1'000'000);
  auto timed = [](SegmentObservation o, double seconds) {
    o.time_spent_s = seconds;
    return o;
  };
  // a loses cars in a queue and finds them again as new ones: 34 objects of 6 s each; b
  // follows 30 for 9 s each. More objects is no better view: b counts.
  SegmentState s = fuse("s1", {{timed(obs("a", 1000, 600, 10, 1, 34), 34 * 6.0), t}, {timed(obs("b", 1000, 600, 10, 1, 30), 30 * 9.0), t}});
  EXPECT_EQ(s.count_camera, "b");
  EXPECT_EQ(s.count, 30u);
  // ... but a view that measured fewer than 80 % of the most misses objects, however long it
  // follows the ones it sees: c (20 of 30) does not count.
  SegmentState far = fuse("s1", {{timed(obs("b", 1000, 600, 10, 1, 30), 30 * 9.0), t}, {timed(obs("c", 1000, 600, 10, 1, 20), 20 * 15.0), t}});
  EXPECT_EQ(far.count_camera, "b");
  SegmentState near = fuse("s1", {{timed(obs("b", 1000, 600, 10, 1, 30), 30 * 9.0), t}, {timed(obs("c", 1000, 600, 10, 1, 25), 25 * 15.0), t}});
  EXPECT_EQ(near.count_camera, "c") << "25 of 30 is at least 80 %";
  // An edge from before the field sends no time: it ranks after the timed views, and among
  // untimed views by objects measured, as before.
  SegmentState old = fuse("s1", {{obs("a", 1000, 600, 10, 1, 34), t}, {timed(obs("b", 1000, 600, 10, 1, 30), 30 * 9.0), t}});
  EXPECT_EQ(old.count_camera, "b");
  EXPECT_EQ(fuse("s1", {{obs("a", 1000, 600, 10, 1, 34), t}, {obs("b", 1000, 600, 10, 1, 30), t}}).count_camera, "a");
}

TEST(Fuse, AChosenViewCountsWhenItHasACurrentWindow) {
  const UtcTime t = UtcTime::from_ms(1'000'000);
  // b measures more, but the segment takes a's counts (fusion.count_views); speeds stay pooled.
  SegmentState s = fuse("s1", {{obs("a", 1000, 600, 10, 1, 10), t}, {obs("b", 1000, 900, 14, 2, 30), t}}, "a");
  EXPECT_EQ(s.count_camera, "a");
  EXPECT_EQ(s.count, 10u);
  EXPECT_DOUBLE_EQ(s.flow_vph, 600);
  EXPECT_DOUBLE_EQ(s.speed_mps, (10 * 10 + 14 * 30) / 40.0);
  // The chosen camera's window is two windows old: the best current view counts.
  SegmentState stale = fuse("s1", {{obs("a", 1000, 600, 10, 1, 10), t}, {obs("b", 1180, 900, 14, 2, 30), t}}, "a");
  EXPECT_EQ(stale.count_camera, "b");
  // A chosen camera that does not see the segment changes nothing.
  EXPECT_EQ(fuse("s1", {{obs("a", 1000, 600, 10, 1, 10), t}, {obs("b", 1000, 900, 14, 2, 30), t}}, "z").count_camera, "b");
}

TEST(LiveMap, CountViewsApplyToTheLiveSegmentsAtOnce) {
  LiveMap live;
  ASSERT_TRUE(live.on_segment(obs("a", 1000, 600, 10, 1, 10), UtcTime::from_ms(1'000'000)));
  ASSERT_TRUE(live.on_segment(obs("b", 1000, 900, 14, 2, 30), UtcTime::from_ms(1'000'000)));
  (void)live.take_changes(MonoTime{});
  ASSERT_EQ(live.segment("s1")->count_camera, "b");
  live.set_count_views({{"s1", "a"}});
  EXPECT_EQ(live.segment("s1")->count_camera, "a");
  const auto changes = live.take_changes(MonoTime{});
  ASSERT_EQ(changes.segments.size(), 1u) << "the changed segment goes out to the stream";
  EXPECT_EQ(changes.segments[0].count, 10u);
}

const LonLatFn kLonLat = [](double x, double y) { return std::optional<std::pair<double, double>>({x / 1000, y / 1000}); };

fusion::FusionConfig shown_at_once() {
  fusion::FusionConfig c;
  c.confirm_single = Duration::zero();
  return c;
}

TEST(LiveMap, NewerWindowsReplaceOlderOnesAndChangesAreDrainedOnce) {
  LiveMap live(std::chrono::seconds(2), 2000, Duration::zero(), shown_at_once());
  EXPECT_TRUE(live.on_segment(obs("a", 1000, 600, 10, 1, 10), UtcTime::from_ms(1)));
  EXPECT_FALSE(live.on_segment(obs("a", 940, 100, 3, 1, 10), UtcTime::from_ms(2))) << "a replayed older window is ignored";
  EXPECT_DOUBLE_EQ(live.segment("s1")->flow_vph, 600);
  const MonoTime t0{};
  ObjectState o{.camera_id = "a", .track_id = 5, .t_capture = UtcTime::from_ms(10)};
  live.on_object(o, -1, 51, UtcTime::from_ms(10), t0);
  live.fuse(UtcTime::from_ms(10), kLonLat);
  LiveChanges c = live.take_changes(t0);
  EXPECT_EQ(c.segments.size(), 1u);
  ASSERT_EQ(c.objects.size(), 1u) << "the camera's track is on the map as a fused object";
  EXPECT_EQ(c.objects[0].object.cameras, std::vector<std::string>{"a"});
  EXPECT_NE(c.objects[0].object.id, 5u) << "under an id of its own";
  EXPECT_TRUE(live.take_changes(t0).segments.empty()) << "drained";
  const uint64_t v = live.version();
  live.fuse(UtcTime::from_ms(3010), kLonLat);  // no camera has seen it for 3 s
  LiveChanges later = live.take_changes(t0 + std::chrono::seconds(3));
  ASSERT_EQ(later.objects_gone.size(), 1u);
  EXPECT_EQ(later.objects_gone[0], c.objects[0].object.id);
  EXPECT_GT(live.version(), v);
  EXPECT_TRUE(live.objects(t0 + std::chrono::seconds(3)).empty());
  EXPECT_TRUE(live.fused_objects().empty());
}

TEST(LiveMap, EachCameraHoldsAtMostItsBoundOfLiveObjects) {
  FakeClock clock;
  LiveMap live(std::chrono::seconds(2), 100);
  auto obj = [&](const std::string& cam, uint64_t track) {
    return ObjectState{.camera_id = cam, .track_id = track, .t_capture = clock.utc_now(), .confidence = 0.5};
  };
  // A flood of invented tracks from one camera.
  std::size_t refused = 0;
  for (uint64_t t = 1; t <= 5000; ++t) refused += live.on_object(obj("flood", t), 0, 0, clock.utc_now(), clock.mono_now()) == LiveMap::Admission::kCameraFull ? 1 : 0;
  EXPECT_EQ(refused, 4900u);
  EXPECT_EQ(live.objects_refused(), 4900u);
  EXPECT_EQ(live.on_object(obj("quiet", 1), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kAccepted) << "other cameras are untouched";
  EXPECT_EQ(live.on_object(obj("flood", 7), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kAccepted) << "a known track still updates";
  EXPECT_EQ(live.objects(clock.mono_now()).size(), 101u);
  // Once the old ones expire, new tracks are taken again.
  clock.advance(std::chrono::seconds(3));
  (void)live.take_changes(clock.mono_now());
  EXPECT_EQ(live.on_object(obj("flood", 6000), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kAccepted);
}


TEST(LiveMap, ATrackIdOlderThanTheLimitLeavesTheMapForGood) {
  FakeClock clock;
  LiveMap live(std::chrono::seconds(3), 100, std::chrono::seconds(61), shown_at_once());
  auto obj = [&](uint64_t track) {
    return ObjectState{.camera_id = "old-edge", .track_id = track, .t_capture = clock.utc_now(), .confidence = 0.5};
  };
  for (int i = 0; i <= 61 * 5; ++i) {
    ASSERT_EQ(live.on_object(obj(1), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kAccepted) << "within the limit, at " << i / 5.0 << " s";
    EXPECT_EQ(live.on_object(obj(2), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kAccepted);
    clock.advance(std::chrono::milliseconds(200));
  }
  EXPECT_EQ(live.on_object(obj(1), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kTrackIdRetired) << "61.2 s: retired";
  EXPECT_EQ(live.objects_over_age(), 1u);
  const auto now = live.objects(clock.mono_now());
  ASSERT_EQ(now.size(), 1u) << "it is gone from the map at once";
  live.fuse(clock.utc_now(), kLonLat);
  ASSERT_EQ(live.fused_objects().size(), 1u) << "nor does the map fuse it any longer";
  clock.advance(std::chrono::seconds(10));
  (void)live.take_changes(clock.mono_now());
  EXPECT_EQ(live.on_object(obj(1), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kTrackIdRetired) << "the id is not taken again after it expired";
  EXPECT_EQ(live.on_object(obj(3), 0, 0, clock.utc_now(), clock.mono_now()), LiveMap::Admission::kAccepted) << "a new id is";
}

}  // namespace
}  // namespace livemap::hub
