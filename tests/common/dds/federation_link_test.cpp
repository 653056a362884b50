// DistrictLink and CityLink over real Cyclone DDS on loopback, in one process: what a district
// forwards reaches the city and the other districts, never the district itself; a district
// that claims another's id, or another district's camera, is refused.
#include <algorithm>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>

#include "common/dds/federation.hpp"
#include "tests/support/support.hpp"

namespace livemap::dds {
namespace {

using namespace std::chrono_literals;

LinkOptions options() { return {test::unique_domain_id(), test::source_dir() / "config/dds/loopback.xml"}; }

struct Seen {
  std::mutex mu;
  std::vector<SegmentObservation> windows;
  std::vector<ObjectState> objects;
  std::vector<federation::WindowPrior> priors;
  std::vector<federation::WindowSums> sums;
  std::vector<std::string> refused;  // topic, claim, partition
  template <class F>
  auto with(F f) {
    std::lock_guard l(mu);
    return f(*this);
  }
};

SegmentObservation window(const std::string& camera, uint64_t seq) {
  return {.camera_id = camera, .segment_id = "s-border", .window_start = UtcTime::from_ms(1'700'000'000'000), .seq = seq,
          .window = 60s, .count = 12, .flow_vph = 720, .speed_mean_mps = 8, .speed_sd_mps = 1, .samples = 12};
}

class FederationLink : public ::testing::Test {
 protected:
  void SetUp() override {
    const LinkOptions opts = options();
    auto c = CityLink::open(
        opts, "city",
        {.on_sums = [this](const federation::WindowSums& w) { city.with([&](Seen& s) { s.sums.push_back(w); }); },
         .on_window = [this](const SegmentObservation& o) { city.with([&](Seen& s) { s.windows.push_back(o); }); },
         .on_object = [this](const ObjectState& o) { city.with([&](Seen& s) { s.objects.push_back(o); }); },
         .on_impersonation =
             [this](std::string_view topic, const std::string& claimed, const std::string& partition) {
               city.with([&](Seen& s) { s.refused.push_back(std::string(topic) + " " + claimed + " " + partition); });
             }});
    ASSERT_TRUE(c) << c.error().message;
    city_link = std::move(*c);
    ASSERT_TRUE(city_link->start());
    for (auto [name, seen] : {std::pair{"d0", &d0}, std::pair{"d1", &d1}}) {
      auto d = DistrictLink::open(opts, name, {.on_prior = [seen](const federation::WindowPrior& p) { seen->with([&](Seen& s) { s.priors.push_back(p); }); },
                                               .on_window = [seen](const SegmentObservation& o) { seen->with([&](Seen& s) { s.windows.push_back(o); }); }});
      ASSERT_TRUE(d) << d.error().message;
      ASSERT_TRUE((*d)->start());
      districts.push_back(std::move(*d));
    }
    ASSERT_TRUE(test::eventually([&] { return districts[0]->city_connected() && districts[1]->city_connected(); }, 10s));
  }
  Seen city, d0, d1;
  std::unique_ptr<CityLink> city_link;
  std::vector<std::unique_ptr<DistrictLink>> districts;
};

TEST_F(FederationLink, AForwardedWindowReachesTheCityAndTheOtherDistrictsButNotItsOwn) {
  ASSERT_TRUE(districts[0]->publish(window("cam-d0-border", 1)));
  ASSERT_TRUE(test::eventually([&] { return city.with([](Seen& s) { return !s.windows.empty(); }) && d1.with([](Seen& s) { return !s.windows.empty(); }); }, 10s));
  // d1 sends one too, so d0 has had time to read anything it was going to.
  ASSERT_TRUE(districts[1]->publish(window("cam-d1-0", 1)));
  ASSERT_TRUE(test::eventually([&] { return d0.with([](Seen& s) { return !s.windows.empty(); }); }, 10s));
  std::this_thread::sleep_for(300ms);
  d0.with([](Seen& s) {
    ASSERT_EQ(s.windows.size(), 1u);
    EXPECT_EQ(s.windows[0].camera_id, "cam-d1-0");
  });
  d1.with([](Seen& s) {
    ASSERT_EQ(s.windows.size(), 1u);
    EXPECT_EQ(s.windows[0].camera_id, "cam-d0-border");
    EXPECT_DOUBLE_EQ(s.windows[0].flow_vph, 720);
  });
  city.with([](Seen& s) { EXPECT_EQ(s.windows.size(), 2u); });
}

TEST_F(FederationLink, ADistrictsFusedObjectReachesTheCityAsATrackOfTheDistrict) {
  ObjectState o{.camera_id = "d0", .track_id = 0x9e3779b97f4a7c15ull, .t_capture = UtcTime::from_ms(1'700'000'000'000),
                .object_class = ObjectClass::kCar, .position_in_site_m = {120.5, -40.25, 3}, .velocity_in_site_mps = {4, 1},
                .heading_deg = 76, .length_m = 4.4, .width_m = 1.8, .height_m = 1.5, .confidence = 0.8, .segment_id = "s-border",
                .position_sd = ErrorEllipse{0.9, 0.3, 30}};
  ASSERT_TRUE(districts[0]->publish(o));
  ASSERT_TRUE(test::eventually([&] { return city.with([](Seen& s) { return !s.objects.empty(); }); }, 10s));
  city.with([&](Seen& s) {
    const ObjectState& r = s.objects.front();
    EXPECT_EQ(r.camera_id, "d0");
    EXPECT_EQ(r.track_id, o.track_id);
    EXPECT_EQ(r.object_class, ObjectClass::kCar);
    EXPECT_NEAR(r.position_in_site_m.x, 120.5, 1e-3);
    EXPECT_NEAR(r.position_in_site_m.y, -40.25, 1e-3);
    ASSERT_TRUE(r.position_sd);
    EXPECT_NEAR(r.position_sd->sd_major_m, 0.9, 1e-3);
    EXPECT_NEAR(r.position_sd->bearing_deg, 30, 0.1);
    EXPECT_EQ(r.segment_id, "s-border");
  });
  // The districts read no objects: live objects go to the city only.
  districts[0]->retire_object(o.track_id);
}

TEST_F(FederationLink, ADistrictSpeaksOnlyForItselfAndItsOwnCameras) {
  const UtcTime t = UtcTime::from_ms(1'700'000'060'000);
  // d1 claims to be d0, then sends its own sums; d0 forwards a camera, then d1 forwards the
  // same camera; d1 sends an object as d0's.
  ASSERT_TRUE(districts[1]->publish(federation::WindowSums{.district_id = "d0", .t = t, .flows = 3, .flow_sum = 900}));
  ASSERT_TRUE(districts[1]->publish(federation::WindowSums{.district_id = "d1", .t = t, .flows = 2, .flow_sum = 400}));
  ASSERT_TRUE(districts[0]->publish(window("cam-d0-0", 1)));
  ASSERT_TRUE(test::eventually([&] { return city.with([](Seen& s) { return s.windows.size() == 1; }); }, 10s));
  ASSERT_TRUE(districts[1]->publish(window("cam-d0-0", 2)));
  ASSERT_TRUE(districts[1]->publish(ObjectState{.camera_id = "d0", .track_id = 7, .t_capture = t, .object_class = ObjectClass::kPerson,
                                                       .position_in_site_m = {10, 5, 0}, .length_m = 0.5, .width_m = 0.5, .height_m = 1.7,
                                                       .confidence = 0.9}));
  ASSERT_TRUE(test::eventually([&] { return city.with([](Seen& s) { return s.refused.size() >= 3 && !s.sums.empty(); }); }, 10s));
  std::this_thread::sleep_for(300ms);
  city.with([](Seen& s) {
    ASSERT_EQ(s.sums.size(), 1u);
    EXPECT_EQ(s.sums[0].district_id, "d1");
    EXPECT_DOUBLE_EQ(s.sums[0].flow_sum, 400);
    ASSERT_EQ(s.windows.size(), 1u);
    EXPECT_EQ(s.windows[0].seq, 1u);
    EXPECT_TRUE(s.objects.empty());
    std::sort(s.refused.begin(), s.refused.end());
    EXPECT_EQ(s.refused, (std::vector<std::string>{"livemap_ObjectState d0 city/d/d1", "livemap_SegmentObservation cam-d0-0 city/d/d1",
                                                    "livemap_WindowSums d0 city/d/d1"}));
  });
}

TEST_F(FederationLink, TheCitysPriorReachesEveryDistrict) {
  ASSERT_TRUE(city_link->publish(federation::WindowPrior{"city", UtcTime::from_ms(1'700'000'060'000), 640, 300, 9, 3}));
  ASSERT_TRUE(test::eventually([&] { return d0.with([](Seen& s) { return !s.priors.empty(); }) && d1.with([](Seen& s) { return !s.priors.empty(); }); }, 10s));
  d1.with([](Seen& s) {
    EXPECT_EQ(s.priors[0].t.ms(), 1'700'000'060'000);
    EXPECT_DOUBLE_EQ(s.priors[0].flow_vph, 640);
    EXPECT_DOUBLE_EQ(s.priors[0].speed_sd_mps, 3);
  });
}

}  // namespace
}  // namespace livemap::dds
