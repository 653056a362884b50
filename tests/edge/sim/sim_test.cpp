// The city simulator (edge/sim): the traffic network on the Athens road graph, and the
// simulated camera over the Athens DSM.
#include <cmath>
#include <map>
#include <set>

#include <gtest/gtest.h>

#include "common/core/time.hpp"
#include "edge/app/georeferencing.hpp"
#include "edge/app/street_pipeline.hpp"
#include "edge/sim/scenario.hpp"
#include "edge/sim/simulated_source.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

std::filesystem::path scenario_file() { return test::source_dir() / "config/sites/athens-scenario.yaml"; }

std::unique_ptr<sim::Scenario> load_scenario(const std::vector<std::string>& overrides = {}) {
  auto s = sim::Scenario::load(scenario_file(), overrides);
  EXPECT_TRUE(s) << s.error().message;
  return s ? std::move(*s) : nullptr;
}

TEST(Network, TheSameSeedGivesTheSameTrafficAndAnotherSeedOther) {
  auto a = load_scenario(), b = load_scenario(), c = load_scenario({"seed=8"});
  ASSERT_TRUE(a && b && c);
  a->network->advance_to(300);
  b->network->advance_to(150);
  b->network->advance_to(300);  // advanced in two goes
  c->network->advance_to(300);
  const auto pa = a->network->agents(), pb = b->network->agents(), pc = c->network->agents();
  ASSERT_EQ(pa.size(), pb.size());
  ASSERT_GT(a->network->vehicles(), 50u);
  for (std::size_t i = 0; i < pa.size(); ++i) {
    EXPECT_EQ(pa[i].id, pb[i].id);
    EXPECT_EQ(pa[i].xy, pb[i].xy);
  }
  bool differ = pa.size() != pc.size();
  for (std::size_t i = 0; !differ && i < pa.size(); ++i) differ = pa[i].xy != pc[i].xy;
  EXPECT_TRUE(differ);
}

TEST(Network, VehiclesKeepTheirGapsStayOnTheStreetsAndAreAllAccountedFor) {
  auto s = load_scenario();
  ASSERT_TRUE(s);
  auto& net = *s->network;
  const auto& segs = net.segments();
  double min_gap = 1e9;
  std::size_t stopped = 0, moving = 0;
  for (int step = 0; step < 300; ++step) {
    net.advance_to(net.time() + 1.0);
    // Vehicles of one segment and lane (the same side offset) never overlap: their bodies,
    // along the segment, keep apart.
    std::map<std::pair<int, long>, std::vector<sim::Agent>> by_lane;
    for (const auto& a : net.agents()) {
      if (a.object_class == ObjectClass::kPerson) continue;
      ASSERT_GE(a.segment, 0);
      // On its segment's lanes: within its lanes' width of the centre line, and half a body
      // more where it turns a corner (drawn straight across the junction).
      const auto& seg = segs[static_cast<std::size_t>(a.segment)];
      double best = 1e9;
      for (std::size_t k = 0; k + 1 < seg.line.size(); ++k) {
        const Eigen::Vector2d d = seg.line[k + 1] - seg.line[k];
        const double f = std::clamp((a.xy - seg.line[k]).dot(d) / d.squaredNorm(), 0.0, 1.0);
        best = std::min(best, (seg.line[k] + f * d - a.xy).norm());
      }
      EXPECT_LT(best, 3.0 * seg.lanes + 3.0) << "vehicle " << a.id << " on " << seg.id;
      (a.speed_mps < 0.1 ? stopped : moving)++;
      by_lane[{a.segment, a.lane}].push_back(a);
    }
    for (auto& [key, v] : by_lane) {
      const auto& seg = segs[static_cast<std::size_t>(key.first)];
      for (std::size_t i = 0; i < v.size(); ++i) {
        for (std::size_t j = i + 1; j < v.size(); ++j) {
          const auto& [front, back] = v[i].s_m > v[j].s_m ? std::pair(v[i], v[j]) : std::pair(v[j], v[i]);
          const double gap = front.s_m - front.length_m - back.s_m;
          if (gap < 0.5) ADD_FAILURE() << seg.id << "t " << net.time() << " " << seg.id << " vehicles " << v[i].id << " and " << v[j].id << " gap " << gap
                                       << " s " << front.s_m << "/" << back.s_m << " len " << front.length_m << " speeds " << v[i].speed_mps << " " << v[j].speed_mps << " at " << v[i].xy.transpose() << " / " << v[j].xy.transpose();
          min_gap = std::min(min_gap, gap);
        }
      }
    }
  }
  EXPECT_GT(min_gap, 0.5) << "two vehicles of one lane overlap";
  EXPECT_GT(moving, stopped);  // traffic flows: junctions are given, not deadlocked
  EXPECT_GT(stopped, 0u);      // and vehicles do queue at them
  EXPECT_EQ(net.entered() - net.left(), net.vehicles());
}

TEST(Network, TruthIsEdiesFlowAndTheVehiclesThatPassedAgree) {
  auto s = load_scenario();
  ASSERT_TRUE(s);
  s->network->advance_to(1200);
  double flow = 0, passed = 0;
  int speeds = 0;
  for (const auto& t : s->network->truth(600)) {
    EXPECT_DOUBLE_EQ(t.window_s, 600);
    flow += t.flow_vph();
    passed += t.passed / 600.0 * 3600.0;
    if (std::isfinite(t.speed_mps())) {
      EXPECT_GE(t.speed_mps(), 0);
      EXPECT_LE(t.speed_mps(), 13.9 * 1.2 + 0.01);
      ++speeds;
    }
  }
  // Over ten minutes and every segment, Edie's flow D / (L·T) and the count across the middle
  // measure the same traffic.
  EXPECT_NEAR(flow / passed, 1.0, 0.05);
  EXPECT_GT(speeds, 200);
  // The window is bounded by the simulation's age.
  auto young = load_scenario();
  young->network->advance_to(30);
  EXPECT_DOUBLE_EQ(young->network->truth(300).front().window_s, 30);
}

TEST(Scenario, BadFilesAreRefusedWithTheFieldAtFault) {
  test::TempDir dir;
  test::write_file(dir / "s.yaml", "name: x\nsite: {name: a, crs_epsg: 2100, origin: [0, 0, 0]}\nroad_graph: missing.geojson\n");
  auto s = sim::Scenario::load(dir / "s.yaml");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("road_graph"), std::string::npos) << s.error().message;
  auto t = sim::Scenario::load(scenario_file(), {"traffic.trip_end_share=2"});
  ASSERT_FALSE(t);
  EXPECT_NE(t.error().message.find("traffic.trip_end_share"), std::string::npos) << t.error().message;
}

// A camera of the city demo, its table cached in `dir`, on the epoch the tests use.
Result<config::CameraConfig> athens_camera(const std::string& name, const test::TempDir& dir) {
  return config::load_camera(test::source_dir() / ("config/cameras/athens-" + name + ".yaml"),
                             {"georef.cache_dir=" + dir.path().string(), "source.epoch_unix_s=1797900000"});
}

// A clock stopped at one instant: read() then gives the frame due at it without waiting.
class StoppedClock final : public Clock {
 public:
  explicit StoppedClock(UtcTime t) : t_(t), start_(t) {}
  UtcTime utc_now() const override { return t_; }
  MonoTime mono_now() const override { return MonoTime{} + std::chrono::nanoseconds(t_.ns() - start_.ns()) + std::chrono::hours(1); }
  void set(UtcTime t) { t_ = t; }

 private:
  UtcTime t_, start_;
};

TEST(SimulatedSource, DetectsTheAgentsItsGeoreferencingSeesAndNoneBehindBuildings) {
  test::TempDir dir;
  auto cfg = athens_camera("a", dir);
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto georef = edge::prepare_georeferencing(*cfg, log::component("test"));
  ASSERT_TRUE(georef) << georef.error().message;
  StoppedClock clock(UtcTime::from_ms(1797900000LL * 1000 + 120'000));
  auto source = edge::sim::SimulatedSource::create(*cfg, clock);
  ASSERT_TRUE(source) << source.error().message;
  ASSERT_TRUE((*source)->open());
  auto& truth = (*source)->scenario();
  int frames = 0, detections = 0, matched = 0, hidden = 0, hidden_near = 0;
  for (int k = 0; k < 600; ++k) {
    clock.set(UtcTime::from_ms(1797900000LL * 1000 + 120'000 + k * 100));
    auto f = (*source)->read();
    ASSERT_TRUE(f) << f.error().message;
    ++frames;
    const auto found = (*source)->detections_of(f->index);
    EXPECT_TRUE((*source)->detections_of(f->index + 1).empty());
    const auto agents = truth.network->agents();
    for (const auto& d : found) {
      ++detections;
      // The box's foot, georeferenced as the edge does, lands near an agent it can see.
      const auto ground = (*georef)->lut.lookup(d.box.left + d.box.width / 2, d.box.top + d.box.height - 1);
      if (!ground) continue;
      for (const auto& a : agents) {
        // A vehicle's box foot is the bottom of its image, a body's half length from its centre.
        if ((a.xy - Eigen::Vector2d((*ground)[0], (*ground)[1])).norm() < 1.5 + a.length_m / 2) {
          ++matched;
          break;
        }
      }
    }
    // People in the image whose foot the georeferencing does not see and whose head a building
    // hides from the camera are not detected: no detection's foot falls near them.
    const Eigen::Vector3d c = (*georef)->camera.centre_in_site();
    for (const auto& a : agents) {
      if (a.object_class != ObjectClass::kPerson) continue;
      if ((*georef)->pixel_of(a.xy)) continue;
      const Eigen::Vector3d head(a.xy.x(), a.xy.y(), a.z + 0.85 * a.height_m);
      const double range = (head - c).norm();
      const auto hit = (*georef)->caster->cast({c, (head - c) / range}, range);
      if (!hit.hit() || hit.range > range - 3) continue;
      ++hidden;
      const auto px = (*georef)->camera.project({a.xy.x(), a.xy.y(), a.z});
      if (!px || px->x() < 0 || px->y() < 0 || px->x() >= 1280 || px->y() >= 720) continue;
      for (const auto& d : found) {
        if (std::fabs(d.box.left + d.box.width / 2 - px->x()) < 3 && std::fabs(d.box.top + d.box.height - px->y()) < 3) ++hidden_near;
      }
    }
  }
  EXPECT_EQ(frames, 600);
  EXPECT_GT(detections, 30);
  EXPECT_GT(matched, 0.85 * detections) << matched << " of " << detections;
  EXPECT_GT(hidden, 10) << "the view should have people behind buildings";
  EXPECT_LE(hidden_near, 2);
}

}  // namespace
}  // namespace livemap

namespace livemap {
namespace {

// The real street pipeline on a simulated camera's detections: what the camera measures on the
// segments it sees against the simulation's truth on the same segments.
TEST(SimulatedSource, TheStreetPipelineMeasuresTheSimulatedTraffic) {
  test::TempDir dir;
  auto cfg = athens_camera("e", dir);
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto georef = edge::prepare_georeferencing(*cfg, log::component("test"));
  ASSERT_TRUE(georef) << georef.error().message;
  const int64_t t0 = 1797900000LL * 1000;
  StoppedClock clock(UtcTime::from_ms(t0));
  auto source = edge::sim::SimulatedSource::create(*cfg, clock);
  ASSERT_TRUE(source) << source.error().message;
  ASSERT_TRUE((*source)->open());
  auto pipeline = edge::StreetPipeline::create(*cfg, **georef, 10);
  ASSERT_TRUE(pipeline) << pipeline.error().message;
  std::map<std::string, std::pair<double, double>> measured;  // segment → (Σ flow·window, Σ speed·time spent)
  std::map<std::string, double> measured_s, speed_time;
  const int seconds = 300;
  for (int k = 0; k < seconds * 10; ++k) {
    clock.set(UtcTime::from_ms(t0 + k * 100));
    auto f = (*source)->read();
    ASSERT_TRUE(f) << f.error().message;
    const auto dets = (*source)->detections_of(f->index);
    auto out = (*pipeline)->process(*f, &dets);
    for (const auto& r : out.reliable) {
      const auto* o = std::get_if<SegmentObservation>(&r);
      if (!o || o->window_start < UtcTime::from_ms(t0 + 60'000)) continue;
      const double w = std::chrono::duration<double>(o->window).count();
      measured[o->segment_id].first += o->flow_vph * w;
      if (std::getenv("SIM_DEBUG")) {
        std::printf("  %s count %u persons %u cars %u flow %.0f speed %.2f tt %.1f samples %u\n", o->segment_id.c_str(), o->count,
                    o->counts_by_class[static_cast<int>(ObjectClass::kPerson)], o->counts_by_class[static_cast<int>(ObjectClass::kCar)], o->flow_vph,
                    o->speed_mean_mps, o->time_spent_s, o->samples);
      }
      measured_s[o->segment_id] += w;
      if (o->time_spent_s > 0) {
        measured[o->segment_id].second += o->speed_mean_mps * o->time_spent_s;
        speed_time[o->segment_id] += o->time_spent_s;
      }
    }
  }
  // Truth over the windows scored (from a minute in to the last whole window).
  auto truth = (*source)->scenario().network->truth(seconds - 70);
  double truth_flow = 0, camera_flow = 0, speed_err = 0;
  int segments = 0, speeds = 0;
  for (const auto& t : truth) {
    auto it = measured.find(t.id);
    if (it == measured.end()) continue;
    const double flow = it->second.first / measured_s[t.id];
    const double speed = speed_time[t.id] > 0 ? it->second.second / speed_time[t.id] : std::nan("");
    std::printf("%s: simulation %.1f veh/h %.2f m/s, camera %.1f veh/h %.2f m/s\n", t.id.c_str(), t.flow_vph(), t.speed_mps(), flow, speed);
    ++segments;
    truth_flow += t.flow_vph();
    camera_flow += flow;
    if (std::isfinite(speed) && std::isfinite(t.speed_mps())) speed_err += std::fabs(speed - t.speed_mps()), ++speeds;
  }
  ASSERT_GE(segments, 3);
  // The camera sees a stretch of each segment, the truth is the whole segment: the same
  // traffic, within the detector's misses, the tracker's errors and the queues it does not see.
  EXPECT_GT(camera_flow / truth_flow, 0.5) << camera_flow << " vs " << truth_flow;
  EXPECT_LT(camera_flow / truth_flow, 1.5) << camera_flow << " vs " << truth_flow;
  ASSERT_GT(speeds, 2);
  EXPECT_LT(speed_err / speeds, 3.0) << "mean speed error, m/s";
}

}  // namespace
}  // namespace livemap
