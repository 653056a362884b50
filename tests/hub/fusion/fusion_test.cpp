// The fusion stage on synthetic scenes: walkers on straight lines seen by cameras that add
// their own noise, clock offset and bias.
#include <random>
#include <tuple>

#include <gtest/gtest.h>

#include "hub/fusion/fusion.hpp"

namespace livemap::hub::fusion {
namespace {

using namespace std::chrono_literals;

const UtcTime kT0 = UtcTime::from_ms(1'800'000'000'000);

struct Walker {
  Eigen::Vector2d start, velocity;
  double t_from = 0, t_to = 1e9;  // seconds it walks
  Eigen::Vector2d at(double t) const { return start + velocity * t; }
};

struct Camera {
  std::string id;
  double sd_m = 0.2;
  double offset_s = 0;                       // its clock runs ahead by this
  Eigen::Vector2d bias = Eigen::Vector2d::Zero();
  double swap_ids_at = 1e9;                  // from then on its tracks of walkers 0 and 1 swap ids
  // Which walkers it sees when: (walker index) → [from, to) seconds.
  std::map<std::size_t, std::pair<double, double>> sees;
};

// Runs the scene at 5 Hz for `seconds`, calling `each` after every update.
template <class F>
void run(Fusion& f, const std::vector<Walker>& walkers, const std::vector<Camera>& cameras, double seconds, F each, uint32_t seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  for (int k = 0; k <= static_cast<int>(seconds * 5); ++k) {
    const double t = k * 0.2;
    const UtcTime now = kT0 + from_seconds(t);
    for (const Camera& c : cameras) {
      for (const auto& [w, span] : c.sees) {
        if (t < span.first || t >= span.second || t < walkers[w].t_from || t >= walkers[w].t_to) continue;
        const Eigen::Vector2d p = walkers[w].at(t) + c.bias + Eigen::Vector2d(n01(rng), n01(rng)) * c.sd_m;
        const std::size_t id = t >= c.swap_ids_at && w < 2 ? 1 - w : w;
        ObjectState s{.camera_id = c.id, .track_id = 1000 + id, .t_capture = now + from_seconds(c.offset_s),
                      .object_class = ObjectClass::kPerson, .position_in_site_m = {p.x(), p.y(), 0},
                      .velocity_in_site_mps = {walkers[w].velocity.x(), walkers[w].velocity.y()}, .confidence = 0.8,
                      .position_sd = ErrorEllipse{c.sd_m, c.sd_m, 0}};
        f.observe(s, now);
      }
    }
    f.update(now);
    each(t);
  }
}

TEST(Fusion, TwoCamerasOnOneWalkerGiveOneObjectCloserThanEither) {
  Fusion f({}, 7);
  const std::vector<Walker> walkers = {{{0, 0}, {1.2, 0.3}}};
  const std::vector<Camera> cameras = {{.id = "a", .sd_m = 0.3, .sees = {{0, {0, 100}}}}, {.id = "b", .sd_m = 0.3, .sees = {{0, {0, 100}}}}};
  double se = 0;
  int n = 0;
  std::set<uint64_t> ids;
  run(f, walkers, cameras, 30, [&](double t) {
    ASSERT_EQ(f.objects().size(), 1u) << "t = " << t;
    const FusedObject& o = f.objects()[0];
    ids.insert(o.id);
    EXPECT_EQ(o.cameras, (std::vector<std::string>{"a", "b"}));
    EXPECT_EQ(o.object_class, ObjectClass::kPerson);
    se += (o.position - walkers[0].at(t)).squaredNorm() / 2;
    ++n;
  });
  EXPECT_EQ(ids.size(), 1u);
  EXPECT_NE(*ids.begin(), 1000u) << "fused ids are not the cameras' track ids";
  // Each camera alone: 0.3 m per axis. Two independent views averaged: about 0.21 m.
  EXPECT_LT(std::sqrt(se / n), 0.8 * 0.3);
}

TEST(Fusion, AnObjectSurvivesAHandOverAndDiesWhenNoCameraSeesIt) {
  Fusion f({}, 7);
  const std::vector<Walker> walkers = {{{0, 0}, {1.0, 0}, 0, 25}};
  // a sees it for 10 s; b from 11 s on (a gap of a second between the views).
  const std::vector<Camera> cameras = {{.id = "a", .sees = {{0, {0, 10}}}}, {.id = "b", .sees = {{0, {11, 100}}}}};
  std::set<uint64_t> ids;
  std::optional<double> gone_at;
  run(f, walkers, cameras, 32, [&](double t) {
    for (const auto& o : f.objects()) ids.insert(o.id);
    if (t > 25 && f.objects().empty() && !gone_at) gone_at = t;
  });
  EXPECT_EQ(ids.size(), 1u) << "one object from a's view into b's";
  EXPECT_EQ(f.stats().handovers, 1u);
  EXPECT_EQ(f.stats().born, 1u);
  ASSERT_TRUE(gone_at);
  EXPECT_LE(*gone_at, 25.0 + 1.0) << "not shown once its last track is quiet";
  EXPECT_EQ(f.stats().died, 1u) << "and gone after object_ttl";
}

TEST(Fusion, AnObjectOnlyOneCameraSeesIsShownOnceItHasLasted) {
  Fusion f({}, 7);
  const UtcTime t = kT0;
  for (int k = 0; k <= 5; ++k) {
    const UtcTime now = t + std::chrono::milliseconds(100 * k);
    f.observe(ObjectState{.camera_id = "a", .track_id = 1, .t_capture = now, .object_class = ObjectClass::kPerson,
                          .position_in_site_m = {0.1 * k, 0, 0}, .velocity_in_site_mps = {1, 0}},
              now);
    f.update(now);
    EXPECT_EQ(f.objects().size(), k >= 5 ? 1u : 0u) << "after " << 100 * k << " ms";
  }
}

TEST(Fusion, AnObjectOnlyOneCameraSeesWhereAnotherShouldSeeItWaitsLonger) {
  // Camera a covers x in [0, 20], camera b x in [10, 30]. Walker 1 stays at x = 5, where only
  // a can see her; walker 2 at x = 15, inside b's coverage too, but b does not report her. A
  // third walker at x = 25 is seen by both a (from its edge's margin) and b.
  Fusion f({}, 7);
  f.set_coverage("a", {{0, 0}, {20, 0}, {20, 10}, {0, 10}});
  f.set_coverage("b", {{10, 0}, {30, 0}, {30, 10}, {10, 10}});
  auto shown = [&](double x) {
    for (const auto& o : f.objects()) {
      if (std::abs(o.position.x() - x) < 1) return true;
    }
    return false;
  };
  for (int k = 0; k <= 8; ++k) {
    const UtcTime now = kT0 + std::chrono::milliseconds(100 * k);
    auto sample = [&](const char* camera, uint64_t track, double x) {
      f.observe(ObjectState{.camera_id = camera, .track_id = track, .t_capture = now, .object_class = ObjectClass::kPerson,
                            .position_in_site_m = {x, 5, 0}, .confidence = 0.8, .position_sd = ErrorEllipse{0.2, 0.2, 0}},
                now);
    };
    sample("a", 1, 5);
    sample("a", 2, 15);
    sample("a", 3, 19.5);
    sample("b", 3, 19.5);
    f.update(now);
    EXPECT_EQ(shown(5), k >= 5) << "only a can see x = 5: shown after 0.5 s; " << 100 * k << " ms";
    EXPECT_EQ(shown(15), k >= 7) << "b should see x = 15 too: shown after 0.7 s; " << 100 * k << " ms";
    EXPECT_TRUE(shown(19.5)) << "two cameras: shown at once; " << 100 * k << " ms";
  }
  for (const auto& o : f.objects()) {
    if (std::abs(o.position.x() - 15) < 1) {
      EXPECT_EQ(o.cameras_expected, (std::vector<std::string>{"a", "b"}));
    }
  }
}

TEST(Fusion, ANewObjectOfTwoCamerasBesideAnOlderOneWaitsBeforeItIsShown) {
  // Cameras a and b follow walker 1 at (0, 0) from the start. From 1 s, cameras c and d follow
  // walker 2 at (1.5, 0), 1.5 m beside her (too far, at 0.1 m per camera, to be taken for
  // her), and cameras e and f walker 3 at (20, 0), far from anyone.
  Fusion f({}, 7);
  auto shown = [&](double x) {
    for (const auto& o : f.objects()) {
      if (std::abs(o.position.x() - x) < 0.5) return true;
    }
    return false;
  };
  for (int k = 0; k <= 20; ++k) {
    const UtcTime now = kT0 + std::chrono::milliseconds(100 * k);
    auto sample = [&](const char* camera, double x) {
      f.observe(ObjectState{.camera_id = camera, .track_id = 1, .t_capture = now, .object_class = ObjectClass::kPerson,
                            .position_in_site_m = {x, 0, 0}, .confidence = 0.8, .position_sd = ErrorEllipse{0.1, 0.1, 0}},
                now);
    };
    sample("a", 0);
    sample("b", 0);
    if (k >= 10) {
      sample("c", 1.5);
      sample("d", 1.5);
      sample("e", 20);
      sample("f", 20);
    }
    f.update(now);
    EXPECT_TRUE(shown(0)) << 100 * k << " ms";
    EXPECT_EQ(shown(1.5), k >= 14) << "beside an older object: shown after 0.4 s; " << 100 * k << " ms";
    EXPECT_EQ(shown(20), k >= 10) << "two cameras far from anyone: shown at once; " << 100 * k << " ms";
  }
  EXPECT_EQ(f.objects().size(), 3u);
}

// One camera's track, walking east at 1 m/s, sampled every `interval` s for 2 s: the objects
// shown at its last sample, `after` s past it, and once it is heard again `resume` s past it.
struct Pause {
  std::vector<uint64_t> before, during, resumed;
};
Pause pause_after_last_sample(double current_intervals, double interval, double after, double resume = 0) {
  FusionConfig config;
  config.current_intervals = current_intervals;
  Fusion f(config, 3);
  auto sample = [&](double t) {
    const UtcTime at = kT0 + from_seconds(t);
    f.observe({.camera_id = "a", .track_id = 5, .t_capture = at, .object_class = ObjectClass::kPerson, .position_in_site_m = {t, 0, 0},
               .velocity_in_site_mps = {1, 0}, .confidence = 0.8, .position_sd = ErrorEllipse{0.2, 0.2, 0}},
              at);
  };
  auto ids = [&] {
    std::vector<uint64_t> out;
    for (const auto& o : f.objects()) out.push_back(o.id);
    return out;
  };
  double last = 0;
  for (int k = 0; k * interval <= 2.0 + 1e-9; ++k) {
    last = k * interval;
    sample(last);
    f.update(kT0 + from_seconds(last));
  }
  Pause p;
  p.before = ids();
  f.update(kT0 + from_seconds(last + after));
  p.during = ids();
  if (resume > 0) {
    sample(last + resume);
    f.update(kT0 + from_seconds(last + resume));
    p.resumed = ids();
  }
  return p;
}

TEST(Fusion, AnObjectWhoseTrackMissedItsNextSampleIsNoLongerShown) {
  // Sampled at 5 Hz: one sample late it is shown; later than one sample and a missed frame
  // (1.5 intervals, 0.3 s) its edge has most likely lost it.
  const Pause late = pause_after_last_sample(1.5, 0.2, 0.25);
  ASSERT_EQ(late.before.size(), 1u);
  EXPECT_EQ(late.during, late.before);
  const Pause lost = pause_after_last_sample(1.5, 0.2, 0.35, 0.4);
  ASSERT_EQ(lost.before.size(), 1u);
  EXPECT_TRUE(lost.during.empty());
  // It still held its camera's place: heard again within stale_after (0.45 s), it is the same object.
  EXPECT_EQ(lost.resumed, lost.before);
  // Without the rule it was shown until stale_after.
  EXPECT_EQ(pause_after_last_sample(0, 0.2, 0.35).during.size(), 1u);
  EXPECT_TRUE(pause_after_last_sample(0, 0.2, 0.5).during.empty());
  // The intervals are the camera's own: 5 Hz at 7 fps is every second frame (0.29 s), so such a
  // track is current for 0.43 s after its last sample.
  EXPECT_EQ(pause_after_last_sample(1.5, 2.0 / 7.0, 0.4).during.size(), 1u);
  EXPECT_TRUE(pause_after_last_sample(1.5, 2.0 / 7.0, 0.44).during.empty());
}

TEST(Fusion, FusedIdsAreReplacedAfterTheirMaximumAge) {
  FusionConfig cfg;
  cfg.max_id_age = std::chrono::seconds(10);
  Fusion f(cfg, 7);
  const std::vector<Walker> walkers = {{{0, 0}, {1.0, 0}}};
  const std::vector<Camera> cameras = {{.id = "a", .sees = {{0, {0, 100}}}}, {.id = "b", .sees = {{0, {0, 100}}}}};
  std::vector<uint64_t> ids;
  run(f, walkers, cameras, 25, [&](double) {
    ASSERT_EQ(f.objects().size(), 1u);
    if (ids.empty() || ids.back() != f.objects()[0].id) ids.push_back(f.objects()[0].id);
  });
  EXPECT_EQ(ids.size(), 3u) << "a new id at 10 s and at 20 s";
  EXPECT_EQ(f.stats().ids_rotated, 2u);
}

TEST(Fusion, CrossingWalkersKeepTheirIdentities) {
  Fusion f({}, 7);
  // Two walkers crossing at (10, 0) at t = 10 s, at right angles.
  const std::vector<Walker> walkers = {{{0, 0}, {1.0, 0}}, {{10, -10}, {0, 1.0}}};
  const std::vector<Camera> cameras = {{.id = "a", .sd_m = 0.15, .sees = {{0, {0, 100}}, {1, {0, 100}}}},
                                       {.id = "b", .sd_m = 0.15, .sees = {{0, {0, 100}}, {1, {0, 100}}}}};
  std::map<uint64_t, std::set<int>> walker_of;  // fused id → walkers it was nearest
  run(f, walkers, cameras, 20, [&](double t) {
    ASSERT_EQ(f.objects().size(), 2u) << "t = " << t;
    for (const auto& o : f.objects()) {
      const int w = (o.position - walkers[0].at(t)).norm() < (o.position - walkers[1].at(t)).norm() ? 0 : 1;
      if (std::fabs(t - 10) > 1) walker_of[o.id].insert(w);
    }
  });
  ASSERT_EQ(walker_of.size(), 2u);
  for (const auto& [id, ws] : walker_of) EXPECT_EQ(ws.size(), 1u) << "an identity changed walker";
}

TEST(Fusion, ACameraWhoseTrackerSwapsTwoPeopleNeitherMovesNorSwapsTheFusedObjects) {
  Fusion f({}, 7);
  // Two walkers side by side, 2 m apart; camera "c"'s tracker swaps their ids at t = 10 s.
  const std::vector<Walker> walkers = {{{0, 0}, {1.2, 0}}, {{0, 2}, {1.2, 0}}};
  std::vector<Camera> cameras;
  for (const char* id : {"a", "b", "c"}) cameras.push_back({.id = id, .sd_m = 0.15, .sees = {{0, {0, 100}}, {1, {0, 100}}}});
  cameras[2].swap_ids_at = 10;
  std::map<uint64_t, std::set<int>> walker_of;
  double worst_after_swap = 0;
  int all_three_after = 0, checked = 0;
  run(f, walkers, cameras, 20, [&](double t) {
    if (t < 2) return;
    ASSERT_EQ(f.objects().size(), 2u) << "t = " << t;
    for (const auto& o : f.objects()) {
      const int w = (o.position - walkers[0].at(t)).norm() < (o.position - walkers[1].at(t)).norm() ? 0 : 1;
      walker_of[o.id].insert(w);
      if (t >= 10) worst_after_swap = std::max(worst_after_swap, (o.position - walkers[static_cast<std::size_t>(w)].at(t)).norm());
      if (t >= 12) {
        ++checked;
        all_three_after += o.cameras.size() == 3;
      }
    }
  });
  ASSERT_EQ(walker_of.size(), 2u);
  for (const auto& [id, ws] : walker_of) EXPECT_EQ(ws.size(), 1u) << "an identity changed walker";
  // The swapped tracks are left out of the estimates at once (not dragged 1 m to the middle) ...
  EXPECT_LT(worst_after_swap, 0.6);
  // ... and moved to their right objects within a second.
  EXPECT_EQ(all_three_after, checked);
}

// One walker leaves at t = 10 s where another arrives 5 m away 0.8 s later, walking back.
// Cameras a and b give the newcomer a new track; camera c's tracker bridges the gap and keeps
// its id on the newcomer. Returns the fused ids shown on the first walker and on the second,
// and how many of c's samples fusion associated afresh.
std::tuple<std::set<uint64_t>, std::set<uint64_t>, uint64_t> run_bridged_gap(bool edge_marks_gap) {
  Fusion f({}, 7);
  std::mt19937 rng(3);
  std::normal_distribution<double> n01(0, 0.15);
  std::set<uint64_t> first, second;
  for (int k = 0; k <= 100; ++k) {
    const double t = k * 0.2;
    const UtcTime now = kT0 + from_seconds(t);
    const bool one = t < 10, two = t >= 10.8;
    const Eigen::Vector2d p = one ? Eigen::Vector2d(t, 0) : Eigen::Vector2d(10 - (t - 10.8), 5);
    const Eigen::Vector2d v = one ? Eigen::Vector2d(1, 0) : Eigen::Vector2d(-1, 0);
    if (one || two) {
      for (const char* cam : {"a", "b", "c"}) {
        const bool bridged = std::string(cam) == "c";
        ObjectState s{.camera_id = cam, .track_id = one || bridged ? 1u : 2u, .t_capture = now, .object_class = ObjectClass::kPerson,
                      .position_in_site_m = {p.x() + n01(rng), p.y() + n01(rng), 0}, .velocity_in_site_mps = {v.x(), v.y()},
                      .confidence = 0.8, .position_sd = ErrorEllipse{0.15, 0.15, 0}};
        if (bridged && edge_marks_gap && std::fabs(t - 10.8) < 1e-9) s.fix_gap_s = 1.0;  // last detected at 9.8 s
        f.observe(s, now);
      }
    }
    f.update(now);
    for (const auto& o : f.objects()) {
      if (t < 10) first.insert(o.id);
      if (t >= 11.5) second.insert(o.id);
    }
  }
  return {first, second, f.input_stats().at("c").reassociated};
}

TEST(Fusion, ATrackItsEdgeFoundAgainAfterAGapIsAssociatedAfresh) {
  const auto [first, second, reassociated] = run_bridged_gap(true);
  EXPECT_EQ(reassociated, 1u);
  ASSERT_EQ(first.size(), 1u);
  ASSERT_EQ(second.size(), 1u) << "the newcomer is one object";
  EXPECT_NE(*first.begin(), *second.begin()) << "the newcomer does not inherit the first walker's identity";
  // An edge from before ObjectState.fix_gap_ms: its bridged track keeps its object, and the
  // other cameras' tracks of the newcomer join it there.
  const auto [old_first, old_second, none] = run_bridged_gap(false);
  EXPECT_EQ(none, 0u);
  ASSERT_EQ(old_first.size(), 1u);
  EXPECT_TRUE(old_second.count(*old_first.begin()));
}

TEST(Fusion, OfTwoObjectsMergedTheOneWithMoreEvidenceKeepsItsId) {
  // One walker. Camera a sees it from t = 0 s but 3 m off at first, settling onto the walker
  // by t = 6 s; b and c see it from t = 1 s. a's object is the older, b and c's has more
  // camera-seconds behind it when the two meet: its id stays.
  Fusion f({}, 7);
  std::mt19937 rng(5);
  std::normal_distribution<double> n01(0, 0.1);
  std::optional<uint64_t> a_id, bc_id;
  std::set<uint64_t> after;
  for (int k = 0; k <= 75; ++k) {
    const double t = k * 0.2;
    const UtcTime now = kT0 + from_seconds(t);
    for (const char* cam : {"a", "b", "c"}) {
      const bool a = std::string(cam) == "a";
      if (!a && t < 1) continue;
      const double off = a ? 3.0 * std::clamp(1 - t / 6, 0.0, 1.0) : 0.0;
      f.observe(ObjectState{.camera_id = cam, .track_id = 1, .t_capture = now, .object_class = ObjectClass::kPerson,
                            .position_in_site_m = {t + n01(rng), off + n01(rng), 0}, .velocity_in_site_mps = {1, 0},
                            .confidence = 0.8, .position_sd = ErrorEllipse{0.1, 0.1, 0}},
                now);
    }
    f.update(now);
    for (const auto& o : f.objects()) {
      if (t > 0.8 && t < 1.5 && o.cameras == std::vector<std::string>{"a"}) a_id = o.id;
      if (t > 1.5 && t < 2.5 && o.cameras == std::vector<std::string>{"b", "c"}) bc_id = o.id;
      if (t > 10) after.insert(o.id);
    }
  }
  ASSERT_TRUE(a_id && bc_id);
  ASSERT_NE(*a_id, *bc_id) << "two objects while a is 2 m off";
  EXPECT_EQ(after, std::set<uint64_t>{*bc_id});
  EXPECT_GE(f.stats().merged, 1u);
}

TEST(Fusion, EstimatesAClockOffsetAndABias) {
  FusionConfig cfg;
  Fusion f(cfg, 7);
  // Twelve walkers in every direction through the common view of four cameras.
  std::vector<Walker> walkers;
  for (int i = 0; i < 12; ++i) {
    const double a = i * M_PI / 6;
    walkers.push_back({{-8 * std::cos(a) + (i % 3), -8 * std::sin(a) - (i % 2)}, {1.3 * std::cos(a), 1.3 * std::sin(a)}});
  }
  std::vector<Camera> cameras = {{.id = "a"}, {.id = "b", .offset_s = 0.2}, {.id = "c", .bias = {0.4, -0.3}}, {.id = "d"}};
  for (auto& c : cameras) {
    for (std::size_t w = 0; w < walkers.size(); ++w) c.sees[w] = {0, 1e9};
  }
  // Walkers turn back every 12 s so they stay in view.
  for (int leg = 0; leg < 10; ++leg) {
    run(f, walkers, cameras, 12, [](double) {}, static_cast<uint32_t>(leg + 1));
    for (auto& w : walkers) {
      w.start = w.at(12);
      w.velocity = -w.velocity;
    }
  }
  std::map<std::string, CameraCheck> by;
  for (const auto& c : f.camera_checks()) by[c.camera_id] = c;
  ASSERT_EQ(by.size(), 4u);
  EXPECT_TRUE(by["b"].estimated);
  EXPECT_NEAR(by["b"].clock_offset_ms, 200, 30);
  EXPECT_TRUE(by["b"].offset_flagged);
  EXPECT_NEAR(by["c"].bias_m.x(), 0.4, 0.1);
  EXPECT_NEAR(by["c"].bias_m.y(), -0.3, 0.1);
  EXPECT_TRUE(by["c"].bias_flagged);
  for (const char* ok : {"a", "d"}) {
    EXPECT_FALSE(by[ok].offset_flagged) << ok << " " << by[ok].clock_offset_ms;
    EXPECT_FALSE(by[ok].bias_flagged) << ok;
  }
  EXPECT_NEAR(f.clock_offset_ms("b"), by["b"].clock_offset_ms, 1e-9) << "fusion corrects b's stamps by its estimate";
}

TEST(Fusion, BadInputIsCountedPerCameraAndLeavesOthersAlone) {
  FusionConfig cfg;
  cfg.confirm_single = Duration::zero();  // shown at once
  Fusion f(cfg, 7);
  const UtcTime t = kT0;
  ObjectState good{.camera_id = "good", .track_id = 1, .t_capture = t, .object_class = ObjectClass::kCar, .position_in_site_m = {50, 0, 0}};
  ObjectState bad{.camera_id = "bad", .track_id = 9, .t_capture = t + 1s, .object_class = ObjectClass::kPerson, .position_in_site_m = {0, 0, 0}};
  EXPECT_TRUE(f.observe(good, t));
  EXPECT_TRUE(f.observe(bad, t));
  bad.t_capture = t;  // backwards
  EXPECT_FALSE(f.observe(bad, t));
  bad.t_capture = t + 1s;
  bad.position_in_site_m.x = 20;  // the same id and time, elsewhere
  EXPECT_FALSE(f.observe(bad, t));
  f.update(t);
  const auto in = f.input_stats();
  EXPECT_EQ(in.at("bad").backwards, 1u);
  EXPECT_EQ(in.at("bad").duplicate_track_ids, 1u);
  EXPECT_EQ(in.at("good").backwards + in.at("good").duplicate_track_ids, 0u);
  ASSERT_EQ(f.objects().size(), 2u);
  for (const auto& o : f.objects()) {
    const double expected = o.cameras == std::vector<std::string>{"good"} ? 50 : 0;  // bad's first fix stands
    EXPECT_NEAR(o.position.x(), expected, 1e-6);
  }
}

TEST(Fusion, CoverageKeepsOutWhatACameraCannotSeeAndNamesWhoShouldSeeAnObject) {
  FusionConfig cfg;
  cfg.confirm_single = Duration::zero();
  Fusion f(cfg, 7);
  // Camera a covers x 0..20, b covers x 10..30 (y 0..10); c has sent no coverage.
  f.set_coverage("a", {{0, 0}, {20, 0}, {20, 10}, {0, 10}});
  f.set_coverage("b", {{10, 0}, {30, 0}, {30, 10}, {10, 10}});
  const UtcTime t = kT0;
  auto at = [&](const std::string& cam, uint64_t track, double x, UtcTime when) {
    return ObjectState{.camera_id = cam, .track_id = track, .t_capture = when, .object_class = ObjectClass::kPerson,
                       .position_in_site_m = {x, 5, 0}, .confidence = 0.9, .position_sd = ErrorEllipse{0.2, 0.2, 0}};
  };
  EXPECT_TRUE(f.observe(at("a", 1, 24, t), t)) << "4 m outside: within the 5 m margin";
  EXPECT_FALSE(f.observe(at("a", 2, 40, t), t)) << "20 m outside its own coverage";
  EXPECT_TRUE(f.observe(at("a", 3, 5, t), t)) << "inside";
  EXPECT_TRUE(f.observe(at("c", 1, 400, t), t)) << "no coverage known: nothing checked";
  EXPECT_EQ(f.input_stats().at("a").outside_coverage, 1u);
  EXPECT_EQ(f.input_stats().count("b"), 0u);
  // One walker at x = 15, in both coverages, seen by a alone for 10 s: b should see it.
  for (int k = 0; k < 50; ++k) {
    const UtcTime now = t + std::chrono::milliseconds(200 * (k + 1));
    f.observe(at("a", 7, 15, now), now);
    f.observe(at("b", 7, 15.1, now), now);
    f.update(now);
  }
  bool found = false;
  for (const auto& o : f.objects()) {
    if (std::abs(o.position.x() - 15) > 1) continue;
    found = true;
    EXPECT_EQ(o.cameras_expected, (std::vector<std::string>{"a", "b"}));
  }
  EXPECT_TRUE(found);
  const auto both = f.coverage_checks();
  ASSERT_TRUE(both.count("b"));
  EXPECT_GT(both.at("b").seen / both.at("b").expected, 0.95) << "b saw what a saw in b's view";
  // Now b goes blind: a keeps seeing the walker inside b's coverage, b sees nothing.
  for (int k = 50; k < 350; ++k) {
    const UtcTime now = t + std::chrono::milliseconds(200 * (k + 1));
    f.observe(at("a", 7, 15, now), now);
    f.update(now);
  }
  const auto blind = f.coverage_checks().at("b");
  EXPECT_GT(blind.expected, 30) << "forgotten over the 60 s horizon, so about 60 s of expectation";
  EXPECT_LT(blind.seen / blind.expected, 0.4) << "b's recall falls once it misses what a sees";
  // An object only a sees says nothing about a: its expectation only decays meanwhile.
  ASSERT_TRUE(both.count("a"));
  EXPECT_LT(f.coverage_checks().at("a").expected, both.at("a").expected);
  EXPECT_NEAR(f.coverage_checks().at("a").seen / f.coverage_checks().at("a").expected, 1.0, 1e-9);
  // A camera whose coverage is withdrawn (an empty ring) is no longer checked.
  f.set_coverage("a", {});
  EXPECT_TRUE(f.observe(at("a", 9, 400, t + 100s), t + 100s));
}

}  // namespace
}  // namespace livemap::hub::fusion
