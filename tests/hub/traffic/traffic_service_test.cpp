// The hub's traffic service on a small road graph: an observed segment's state is the camera's
// numbers (one truth), the others are inferred, and updates wait for a window's end.
#include <gtest/gtest.h>

#include "hub/traffic/traffic_service.hpp"
#include "tests/support/records.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub {
namespace {

// s1 → s2 → s3, a straight street of three blocks.
const char* kGraph = R"({"type": "FeatureCollection", "features": [
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9425, 51.4388], [-0.9413, 51.4388]]}, "properties": {"id": "s1", "from": "a", "to": "b"}},
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9413, 51.4388], [-0.9401, 51.4388]]}, "properties": {"id": "s2", "from": "b", "to": "c"}},
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9401, 51.4388], [-0.9389, 51.4388]]}, "properties": {"id": "s3", "from": "c", "to": "d"}}]})";

// A database on disk, the three-block street and an empty live map.
class TrafficServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
    ASSERT_TRUE(s) << s.error().message;
    store = std::move(*s);
    ASSERT_TRUE(store->start());
    auto g = RoadGraph::parse_geojson(kGraph, "test");
    ASSERT_TRUE(g) << g.error().message;
    graph = std::move(*g);
  }
  void TearDown() override {
    if (store) store->stop();
  }
  test::TempDir dir;
  FakeClock clock{UtcTime::from_ms(1'800'000'000'000)};
  std::unique_ptr<Store> store;
  RoadGraph graph;
  LiveMap live;
};

TEST_F(TrafficServiceTest, AnObservedSegmentCarriesTheCamerasNumbersAndTheOthersAreInferred) {
  TrafficService traffic({}, graph, *store, live, clock);
  // Nine vehicles in a minute: 540 veh/h, with a Poisson standard error of 180 veh/h. With no
  // history the model's prior is far from it, so its posterior for s1 would be another number.
  const UtcTime start = clock.utc_now() - std::chrono::seconds(60);
  auto o = test::segment_observation("cam-a", 1, "s1", start, {.flow_vph = 540, .speed_mps = 11.0, .speed_sd_mps = 2.0, .count = 9});
  o.window = std::chrono::seconds(60);
  ASSERT_TRUE(live.on_segment(o, clock.utc_now()));
  const SegmentState seen = *live.segment("s1");
  ASSERT_TRUE(traffic.update(clock.utc_now()));
  const auto snap = traffic.latest();
  ASSERT_TRUE(snap);
  const infer::SegmentEstimate* s1 = snap->find("s1");
  ASSERT_NE(s1, nullptr);
  EXPECT_TRUE(s1->observed);
  EXPECT_DOUBLE_EQ(s1->flow_vph, seen.flow_vph);
  EXPECT_DOUBLE_EQ(s1->flow_sd_vph, seen.flow_sd_vph);
  EXPECT_DOUBLE_EQ(s1->speed_mps, seen.speed_mps);
  EXPECT_EQ(snap->observed, 1);
  EXPECT_EQ(snap->period, std::chrono::seconds(60));
  // The street carries s1's flow on: the blocks after it are inferred near it.
  for (const char* id : {"s2", "s3"}) {
    const infer::SegmentEstimate* e = snap->find(id);
    ASSERT_NE(e, nullptr);
    EXPECT_FALSE(e->observed) << id;
    EXPECT_NEAR(e->flow_vph, seen.flow_vph, 3 * std::max(e->flow_sd_vph, seen.flow_sd_vph)) << id;
  }
}

TEST_F(TrafficServiceTest, AStorePeriodEqualToTheUpdatePeriodStoresEveryUpdateDespiteJitter) {
  config::TrafficConfig cfg;
  cfg.update_period_s = 1;
  cfg.store_period_s = 1;
  TrafficService traffic(cfg, graph, *store, live, clock);
  // Updates a period apart, each a little early or late, as a thread's wake-ups are.
  std::vector<UtcTime> at;
  UtcTime t = clock.utc_now();
  for (const int jitter_ms : {0, -3, 2, -1, -4, 3}) {
    t = t + std::chrono::milliseconds(1000 + jitter_ms);
    at.push_back(t);
    ASSERT_TRUE(traffic.update(t));
  }
  ASSERT_TRUE(store->flush());
  for (const UtcTime u : at) {
    auto stored = store->traffic_state_at(u);
    ASSERT_TRUE(stored) << stored.error().message;
    ASSERT_TRUE(stored->has_value());
    EXPECT_EQ((*stored)->t, u) << "every update stored, not every other one";
  }
  // A longer store period still stores at most once within it.
  config::TrafficConfig sparse = cfg;
  sparse.store_period_s = 3;
  TrafficService every_third(sparse, graph, *store, live, clock);
  int stored_count = 0;
  for (int i = 1; i <= 9; ++i) {
    const UtcTime u = t + std::chrono::seconds(10 + i);
    ASSERT_TRUE(every_third.update(u));
    ASSERT_TRUE(store->flush());
    auto s = store->traffic_state_at(u);
    ASSERT_TRUE(s);
    if (s->has_value() && (*s)->t == u) ++stored_count;
  }
  EXPECT_EQ(stored_count, 3);
}

TEST(TrafficService, UpdatesRunAGraceAfterEachWindowEnd) {
  const Duration minute = std::chrono::seconds(60), grace = std::chrono::seconds(5);
  const UtcTime m = UtcTime::from_ms(1'800'000'040'000 - 1'800'000'040'000 % 60'000);  // on a minute
  EXPECT_EQ(next_traffic_update(m - std::chrono::seconds(2), minute, grace), m + grace);  // :58 → :05
  EXPECT_EQ(next_traffic_update(m + std::chrono::seconds(4), minute, grace), m + grace);
  EXPECT_EQ(next_traffic_update(m + grace, minute, grace), m + minute + grace);
  EXPECT_EQ(next_traffic_update(m + std::chrono::seconds(30), minute, grace), m + minute + grace);
  EXPECT_EQ(next_traffic_update(m, std::chrono::seconds(1), Duration::zero()), m + std::chrono::seconds(1));
}


// The filter over many windows, with a learned time-of-day profile of 227 ± 20 veh/h (the
// spread of 15-minute means) on every segment: a camera that reports 540 ± 180 veh/h every
// minute for two hours keeps its segment's inferred flow on its number, and the street after
// it follows. (When the profile entered again every window as a fresh observation, with its
// 15-minute spread standing for a one-minute flow, the inference stayed on the profile,
// about 230 veh/h, however long the camera said otherwise: two flows for one street.)
TEST(TrafficService, TwoHoursOfWindowsKeepTheInferenceOnTheCamerasFlow) {
  auto graph = RoadGraph::parse_geojson(kGraph, "test");
  ASSERT_TRUE(graph);
  const auto topo = infer::RoadTopology::from_graph(*graph);
  infer::RoadModelParams params;
  infer::Profile profile;
  profile.mean.fill(227);
  profile.sd.fill(20);
  profile.n.fill(30);
  for (int s = 0; s < topo.size(); ++s) params.flow_profile[s] = profile;
  infer::RoadEstimator est(topo, params);
  const int s1 = topo.find("s1"), s2 = topo.find("s2"), s3 = topo.find("s3");
  UtcTime t = UtcTime::from_ms(1'800'000'000'000);
  infer::RoadUpdate last;
  for (int w = 0; w < 120; ++w, t = t + std::chrono::seconds(60)) {
    auto u = est.update(t, {{s1, 540, 180, 11.0, 2.0}}, infer::SolveMethod::kExact);
    ASSERT_TRUE(u) << u.error().message;
    last = *u;
  }
  // The seen segment's inferred flow is its observation within the observation's uncertainty.
  const auto& e1 = last.segments[static_cast<std::size_t>(s1)];
  EXPECT_NEAR(e1.flow_vph, 540, 180) << "the filtered flow of the seen segment";
  EXPECT_LT(e1.flow_sd_vph, 180) << "two hours of windows know more than one";
  // The blocks after it, which only their profiles speak for, are drawn well off the profile
  // towards the camera's flow.
  for (int s : {s2, s3}) {
    const auto& e = last.segments[static_cast<std::size_t>(s)];
    EXPECT_GT(e.flow_vph, 300) << s;
    EXPECT_LT(e.flow_vph, 540) << s;
  }
}

// The three-block street and a side street (x) that neither it nor any camera touches: only
// the window's prior speaks for x.
const char* kGraphWithSideStreet = R"({"type": "FeatureCollection", "features": [
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9425, 51.4388], [-0.9413, 51.4388]]}, "properties": {"id": "s1", "from": "a", "to": "b"}},
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9413, 51.4388], [-0.9401, 51.4388]]}, "properties": {"id": "s2", "from": "b", "to": "c"}},
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9401, 51.4388], [-0.9389, 51.4388]]}, "properties": {"id": "s3", "from": "c", "to": "d"}},
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9425, 51.4400], [-0.9413, 51.4400]]}, "properties": {"id": "x", "from": "e", "to": "f"}}]})";

// Updates every 20 s over camera windows of a minute: two updates in three bring no new
// window. The window's prior (the level of the cameras' flows) comes from every live window,
// so on those updates too a segment no camera sees is drawn towards the cameras' level, and
// after ten minutes it lies nearer it (60 veh/h) than the generic prior (300 veh/h) the hub
// started from. (When the prior came from the new windows alone, those updates fell back to
// the generic prior, and x stayed nearer 300.)
TEST_F(TrafficServiceTest, UpdatesBetweenWindowsKeepTheCamerasLevelAsThePrior) {
  auto g = RoadGraph::parse_geojson(kGraphWithSideStreet, "test");
  ASSERT_TRUE(g) << g.error().message;
  TrafficService traffic({}, *g, *store, live, clock);
  UtcTime t = clock.utc_now();
  ASSERT_TRUE(traffic.update(t));  // before any window: the generic prior
  uint64_t seq = 0;
  for (int k = 1; k <= 30; ++k) {
    t = t + std::chrono::seconds(20);
    if (k % 3 == 1) {
      for (const char* id : {"s1", "s2", "s3"}) {
        auto o = test::segment_observation(std::string("cam-") + id, ++seq, id, t - std::chrono::seconds(60),
                                           {.flow_vph = 60, .speed_mps = 10.0, .speed_sd_mps = 2.0, .count = 1});
        o.window = std::chrono::seconds(60);
        ASSERT_TRUE(live.on_segment(o, t));
      }
    }
    ASSERT_TRUE(traffic.update(t));
  }
  const auto snap = traffic.latest();
  ASSERT_TRUE(snap);
  const infer::SegmentEstimate* x = snap->find("x");
  ASSERT_NE(x, nullptr);
  EXPECT_FALSE(x->observed);
  EXPECT_LT(std::abs(x->flow_vph - 60), std::abs(x->flow_vph - 300)) << "x: " << x->flow_vph << " veh/h";
}

}  // namespace
}  // namespace livemap::hub
