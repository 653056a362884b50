// The assignment solver against brute force, the metric tracker on walkers rendered through
// the real PETS View_001 calibration (ground plane), and the MOTChallenge scorer.
#include <algorithm>
#include <numeric>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "common/config/livemap_config.hpp"
#include "common/geometry/raycast.hpp"
#include "common/tracking/assignment.hpp"
#include "edge/tracking/mot_metrics.hpp"
#include "edge/tracking/tracker.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

double brute_force(const Eigen::MatrixXd& c, double forbidden, int* pairs) {
  // Best total over assignments that maximise the number of allowed pairs first.
  const int n = static_cast<int>(c.rows()), m = static_cast<int>(c.cols());
  std::vector<int> cols(static_cast<std::size_t>(std::max(n, m)));
  std::iota(cols.begin(), cols.end(), 0);
  double best = 1e300;
  int best_pairs = -1;
  do {
    double total = 0;
    int k = 0;
    for (int i = 0; i < n; ++i) {
      const int j = cols[static_cast<std::size_t>(i)];
      if (j >= m || c(i, j) >= forbidden) continue;
      total += c(i, j);
      ++k;
    }
    if (k > best_pairs || (k == best_pairs && total < best)) best = total, best_pairs = k;
  } while (std::next_permutation(cols.begin(), cols.end()));
  *pairs = best_pairs;
  return best;
}

TEST(Assignment, MatchesBruteForceWithForbiddenPairs) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 10);
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 1 + trial % 5, m = 1 + (trial / 5) % 6;
    Eigen::MatrixXd c(n, m);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < m; ++j) c(i, j) = u(rng) < 2.5 ? std::numeric_limits<double>::infinity() : u(rng);
    }
    int expected_pairs = 0;
    const double expected = brute_force(c, std::numeric_limits<double>::infinity(), &expected_pairs);
    const auto got = track::solve_assignment(c);
    double total = 0;
    std::set<int> rows, cols;
    for (const auto& [i, j] : got) {
      ASSERT_TRUE(std::isfinite(c(i, j)));
      total += c(i, j);
      EXPECT_TRUE(rows.insert(i).second);
      EXPECT_TRUE(cols.insert(j).second);
    }
    ASSERT_EQ(static_cast<int>(got.size()), expected_pairs) << "trial " << trial;
    EXPECT_NEAR(total, expected, 1e-9) << "trial " << trial;
  }
}

struct Walker {
  Eigen::Vector2d start, velocity;  // m, m/s
};

class TrackerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto c = config::load_camera(test::source_dir() / "config/cameras/pets-view001.yaml", {});
    ASSERT_TRUE(c) << c.error().message;
    cfg = *c;
    auto cam = geo::CameraModel::from_config(cfg);
    ASSERT_TRUE(cam);
    camera = *cam;
    lut = geo::GeoLut::build(camera, geo::each_ray([](const geo::Ray& r) { return geo::cast_plane(r, 0.0, 500); }), 2);
  }
  // The box of a 1.75 m, 0.5 m wide walker standing at p, with pixel jitter.
  std::optional<Detection> render(const Eigen::Vector2d& p, std::mt19937& rng, double jitter_px) const {
    auto foot = camera.project({p.x(), p.y(), 0});
    auto head = camera.project({p.x(), p.y(), 1.75});
    if (!foot || !head) return std::nullopt;
    const double h = (*foot - *head).norm(), w = h * 0.5 / 1.75;
    std::normal_distribution<double> n(0, jitter_px);
    Detection d;
    d.box = {(*foot).x() - w / 2 + n(rng), (*head).y() + n(rng), w, (*foot).y() - (*head).y() + n(rng)};
    if (d.box.left < 0 || d.box.top < 0 || d.box.left + d.box.width > 768 || d.box.top + d.box.height > 576) return std::nullopt;
    d.object_class = ObjectClass::kPerson;
    d.confidence = 0.9;
    return d;
  }
  config::CameraConfig cfg;
  geo::CameraModel camera;
  geo::GeoLut lut;
};

TEST_F(TrackerTest, CrossingWalkersKeepTheirIdsAndTrueSpeeds) {
  // Two walkers cross each other's path; a third walks alone. 7 fps, 2 px jitter.
  const std::vector<Walker> walkers = {{{-9, 4}, {0.0, -1.4}}, {{-5, -8}, {-0.5, 1.2}}, {{-12, -12}, {0.9, 0.3}}};
  Tracker tracker(cfg.tracking, lut, &camera, 7);
  std::mt19937 rng(11);
  std::vector<std::set<uint64_t>> ids(walkers.size());
  std::vector<std::vector<double>> speeds(walkers.size());
  for (int f = 0; f < 70; ++f) {
    const double t = f / 7.0;
    std::vector<Detection> dets;
    std::vector<int> who;
    for (std::size_t w = 0; w < walkers.size(); ++w) {
      const Eigen::Vector2d p = walkers[w].start + walkers[w].velocity * t;
      if (auto d = render(p, rng, 2.0)) dets.push_back(*d), who.push_back(static_cast<int>(w));
    }
    tracker.update(dets, t, UtcTime::from_ms(static_cast<int64_t>(t * 1000)));
    if (f < 10) continue;
    for (const auto& tr : tracker.tracks()) {
      if (tr.status != TrackStatus::kConfirmed || !tr.matched_this_frame) continue;
      // Which walker is it? The nearest true position.
      std::size_t best = 0;
      double best_d = 1e9;
      for (std::size_t w = 0; w < walkers.size(); ++w) {
        const double d = (walkers[w].start + walkers[w].velocity * t - tr.position()).norm();
        if (d < best_d) best_d = d, best = w;
      }
      EXPECT_LT(best_d, 0.6) << "frame " << f;
      ids[best].insert(tr.id);
      speeds[best].push_back(tr.speed_mps());
      EXPECT_NEAR(tr.height_m.value().value_or(0), 1.75, 0.2);
    }
  }
  for (std::size_t w = 0; w < walkers.size(); ++w) {
    EXPECT_EQ(ids[w].size(), 1u) << "walker " << w << " changed identity";
    ASSERT_FALSE(speeds[w].empty());
    const double truth = walkers[w].velocity.norm();
    std::sort(speeds[w].begin(), speeds[w].end());
    EXPECT_NEAR(speeds[w][speeds[w].size() / 2], truth, 0.12 * truth) << "walker " << w;
    EXPECT_LT(speeds[w].back(), truth * 1.6) << "no spikes from 2 px box jitter";
  }
}

TEST_F(TrackerTest, LifecycleTentativeConfirmedLostDropped) {
  config::TrackingConfig c = cfg.tracking;
  c.confirm_hits = 3;
  c.max_coast_s = 1.0;
  Tracker tracker(c, lut, &camera, 10);
  std::mt19937 rng(5);
  const Walker w{{-9, 0}, {1.0, 0}};
  auto step = [&](int f, bool seen) {
    const double t = f / 10.0;
    std::vector<Detection> dets;
    if (seen) {
      if (auto d = render(w.start + w.velocity * t, rng, 0.5)) dets.push_back(*d);
    }
    tracker.update(dets, t, UtcTime::from_ms(f * 100));
  };
  step(0, true);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_EQ(tracker.tracks()[0].status, TrackStatus::kTentative);
  const uint64_t id = tracker.tracks()[0].id;
  EXPECT_NE(id, 0u);
  step(1, true);
  step(2, true);
  EXPECT_EQ(tracker.tracks()[0].status, TrackStatus::kConfirmed);
  for (int f = 3; f < 8; ++f) step(f, false);  // occluded for half a second
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_EQ(tracker.tracks()[0].status, TrackStatus::kLost);
  step(8, true);  // re-identified by its predicted motion
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_EQ(tracker.tracks()[0].id, id);
  EXPECT_EQ(tracker.tracks()[0].status, TrackStatus::kConfirmed);
  for (int f = 9; f < 22; ++f) step(f, false);
  EXPECT_TRUE(tracker.tracks().empty()) << "dropped after max_coast_s";
  // A detection there now starts a new identity, never the old one.
  step(22, true);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_NE(tracker.tracks()[0].id, id);
}

TEST_F(TrackerTest, WeakDetectionsContinueTracksButStartNone) {
  // ByteTrack's two rounds: a walker half hidden (its detector score drops to 0.3, between
  // low_score and high_score) keeps its track; the same weak box alone starts nothing.
  config::TrackingConfig c = cfg.tracking;
  c.high_score = 0.5;
  c.low_score = 0.1;
  const Walker w{{-9, 0}, {1.0, 0}};
  std::mt19937 rng(8);
  // The walker's box at frame f (10 fps) with the given score, into `tracker`.
  auto step = [&](Tracker& tracker, int f, double score) {
    std::vector<Detection> dets;
    if (auto d = render(w.start + w.velocity * (f / 10.0), rng, 0.5)) {
      d->confidence = score;
      dets.push_back(*d);
    }
    tracker.update(dets, f / 10.0, UtcTime::from_ms(f * 100));
  };
  Tracker tracker(c, lut, &camera, 10);
  for (int f = 0; f < 4; ++f) step(tracker, f, 0.9);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  const uint64_t id = tracker.tracks()[0].id;
  for (int f = 4; f < 10; ++f) {
    step(tracker, f, 0.3);
    ASSERT_EQ(tracker.tracks().size(), 1u) << "frame " << f;
    EXPECT_TRUE(tracker.tracks()[0].matched_this_frame) << "frame " << f;
    EXPECT_EQ(tracker.tracks()[0].status, TrackStatus::kConfirmed);
  }
  EXPECT_EQ(tracker.tracks()[0].id, id);

  Tracker fresh(c, lut, &camera, 10);
  for (int f = 0; f < 6; ++f) step(fresh, f, 0.3);
  EXPECT_TRUE(fresh.tracks().empty()) << "weak boxes start no track";
  EXPECT_EQ(fresh.tracks_started(), 0u);

  // Below low_score a box takes no part at all, not even for a confirmed track.
  c.low_score = 0.4;
  Tracker strict(c, lut, &camera, 10);
  for (int f = 0; f < 4; ++f) step(strict, f, 0.9);
  step(strict, 4, 0.3);
  ASSERT_EQ(strict.tracks().size(), 1u);
  EXPECT_FALSE(strict.tracks()[0].matched_this_frame);
}

TEST_F(TrackerTest, AWalkerWhoStopsBehindAnOccluderIsFoundWhereSheVanished) {
  // She walks east at 1.2 m/s for 2 s, stops behind a post at once and stands there; she is
  // hidden for 1.5 s, long enough for the coasting prediction to walk on 1.8 m. Found again
  // where she vanished (observation-centric recovery), her track is re-anchored on that
  // observation (observation-centric re-update): the same identity, and standing still.
  config::TrackingConfig c = cfg.tracking;
  c.max_coast_s = 3;
  c.recovery_radius_m = 1.5;
  const Eigen::Vector2d start(-10, -2), velocity(1.2, 0);
  const Eigen::Vector2d stop = start + velocity * 2.0;
  std::mt19937 rng(4);
  auto frame = [&](Tracker& tracker, int f, bool visible) {
    const double t = f / 10.0;
    const Eigen::Vector2d p = t < 2.0 ? Eigen::Vector2d(start + velocity * t) : stop;
    std::vector<Detection> dets;
    if (visible) {
      if (auto d = render(p, rng, 0.5)) dets.push_back(*d);
    }
    tracker.update(dets, t, UtcTime::from_ms(f * 100));
  };
  Tracker tracker(c, lut, &camera, 10);
  for (int f = 0; f <= 20; ++f) frame(tracker, f, true);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  const uint64_t id = tracker.tracks()[0].id;
  EXPECT_TRUE(std::isinf(tracker.tracks()[0].t_resumed)) << "detected in every frame so far";
  for (int f = 21; f < 36; ++f) frame(tracker, f, false);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_GT((tracker.tracks()[0].position() - stop).norm(), 1.2) << "the prediction walked on";
  frame(tracker, 36, true);
  ASSERT_EQ(tracker.tracks().size(), 1u) << "found again, not a new track";
  const Track& t = tracker.tracks()[0];
  EXPECT_EQ(t.id, id);
  EXPECT_TRUE(t.matched_this_frame);
  EXPECT_EQ(t.gap_frames, 15);
  EXPECT_DOUBLE_EQ(t.t_resumed, 3.6) << "when it was found again ...";
  EXPECT_NEAR(t.resumed_gap_s, 1.6, 1e-9) << "... after going unmatched since 2.0 s (ObjectState.fix_gap_s)";
  EXPECT_NEAR(t.gap_bridged_since(3.0), 1.6, 1e-9) << "a sample sent before it was found again";
  EXPECT_EQ(t.gap_bridged_since(3.6), 0.0) << "a sample sent since";
  EXPECT_LT((t.position() - stop).norm(), 0.3);
  EXPECT_LT(t.filter_speed_mps(), 0.5) << "re-anchored on her observations, not on the coasted velocity";
  // Without recovery by her last position nor a wide gate, the same scene starts a new track.
  c.recovery_radius_m = 0;
  c.gate_chi2 = 4;
  Tracker plain(c, lut, &camera, 10);
  rng.seed(4);
  for (int f = 0; f <= 36; ++f) frame(plain, f, f <= 20 || f == 36);
  EXPECT_EQ(plain.tracks_started(), 2u) << "the recovery round is what keeps her identity";
}

TEST_F(TrackerTest, IdsAreDistinctRandomAndNotShared) {
  Tracker a(cfg.tracking, lut, &camera, 10), b(cfg.tracking, lut, &camera, 10);
  std::set<uint64_t> seen;
  std::mt19937 rng(1);
  for (int f = 0; f < 200; ++f) {
    // A new walker every frame at a random spot; each dies after one frame.
    std::uniform_real_distribution<double> x(-14, -4), y(-14, 6);
    std::vector<Detection> dets;
    if (auto d = render({x(rng), y(rng)}, rng, 0)) dets.push_back(*d);
    a.update(dets, f * 10.0, UtcTime::from_ms(f * 10'000));
    b.update(dets, f * 10.0, UtcTime::from_ms(f * 10'000));
    for (const auto& t : a.tracks()) seen.insert(t.id);
    for (const auto& t : b.tracks()) seen.insert(t.id);
  }
  EXPECT_EQ(seen.size(), a.tracks_started() + b.tracks_started()) << "no id twice, not even across trackers";
  int high_bit = 0;
  for (const uint64_t id : seen) high_bit += static_cast<int>(id >> 63);
  EXPECT_GT(high_bit, static_cast<int>(seen.size()) / 4) << "ids use all 64 bits";
}

TEST_F(TrackerTest, AFastCarIsPickedUpByTwoPointInitialisation) {
  Tracker tracker(cfg.tracking, lut, nullptr, 10);
  std::mt19937 rng(2);
  const Walker car{{-12, -10}, {0, 14}};  // 50 km/h: 1.4 m per frame, in view for 9 frames
  for (int f = 0; f < 9; ++f) {
    const double t = f / 10.0;
    std::vector<Detection> dets;
    if (auto d = render(car.start + car.velocity * t, rng, 0.5)) {
      d->object_class = ObjectClass::kCar;
      dets.push_back(*d);
    }
    ASSERT_EQ(dets.size(), 1u) << "frame " << f;
    tracker.update(dets, t, UtcTime::from_ms(f * 100));
  }
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_EQ(tracker.tracks_started(), 1u);
  EXPECT_EQ(tracker.tracks()[0].status, TrackStatus::kConfirmed);
  EXPECT_NEAR(tracker.tracks()[0].speed_mps(), 14, 1.5);
  EXPECT_NEAR(tracker.tracks()[0].heading_deg(), 0, 5) << "north";
}

TEST(MotMetrics, PerfectTracksScoreOneAndErrorsAreCounted) {
  std::vector<MotBox> ref, trk;
  for (int f = 1; f <= 10; ++f) {
    ref.push_back({f, 1, {10.0 + f, 10, 20, 40}});
    ref.push_back({f, 2, {100.0 + f, 10, 20, 40}});
  }
  auto s = score_mot(ref, ref);
  EXPECT_DOUBLE_EQ(s.mota, 1.0);
  EXPECT_DOUBLE_EQ(s.idf1, 1.0);
  EXPECT_DOUBLE_EQ(s.motp, 1.0);
  // Tracks: object 1 switches id at frame 6; object 2 missed on frames 9-10; one false box.
  for (int f = 1; f <= 10; ++f) {
    trk.push_back({f, f <= 5 ? 7 : 8, {10.0 + f, 10, 20, 40}});
    if (f <= 8) trk.push_back({f, 9, {101.0 + f, 11, 20, 40}});
  }
  trk.push_back({3, 99, {300, 300, 20, 20}});
  s = score_mot(ref, trk);
  EXPECT_EQ(s.id_switches, 1);
  EXPECT_EQ(s.misses, 2);
  EXPECT_EQ(s.false_positives, 1);
  EXPECT_NEAR(s.mota, 1.0 - 4.0 / 20.0, 1e-12);
  // IDF1: id 2↔9 for 8 frames, id 1↔7 or 8 for 5 frames: IDTP = 13 of 20 + 19 boxes.
  EXPECT_NEAR(s.idf1, 2.0 * 13 / 39, 1e-12);
}

TEST(MotMetrics, IdentitiesAreMappedForTheMostMatchedFramesNotTheMostPairs) {
  // Person 1 is followed by track 7 for 100 frames and by a fragment, track 8, for 3 more;
  // person 2 shares 5 frames with track 7 (she walked past 1 as 7 began) and none with any
  // other track. Mapping 1↔7 and leaving 2 unmapped gives IDTP 100; mapping as many identities
  // as possible (1↔8, 2↔7) would give 8.
  std::vector<MotBox> ref, trk;
  for (int f = 1; f <= 5; ++f) {
    ref.push_back({f, 2, {10.0, 10, 20, 40}});
    trk.push_back({f, 7, {10.0, 10, 20, 40}});
  }
  for (int f = 6; f <= 105; ++f) {
    ref.push_back({f, 1, {10.0 + f, 10, 20, 40}});
    trk.push_back({f, 7, {10.0 + f, 10, 20, 40}});
  }
  for (int f = 106; f <= 108; ++f) {
    ref.push_back({f, 1, {10.0 + f, 10, 20, 40}});
    trk.push_back({f, 8, {10.0 + f, 10, 20, 40}});
  }
  const auto s = score_mot(ref, trk);
  EXPECT_EQ(s.id_switches, 1);
  EXPECT_NEAR(s.idr, 100.0 / 108, 1e-12);
  EXPECT_NEAR(s.idf1, 2.0 * 100 / 216, 1e-12);
}

TEST(MotMetrics, ReadsMotFilesAndRefusesBrokenOnes) {
  test::TempDir dir;
  test::write_file(dir.path() / "a.txt", "1,1,10,20,30,40,1,-1,-1,-1\n2,1,11,20,30,40,0.5,-1,-1,-1\n");
  auto r = read_mot(dir.path() / "a.txt");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->size(), 2u);
  EXPECT_EQ((*r)[1].frame, 2);
  EXPECT_DOUBLE_EQ((*r)[1].box.left, 11);
  test::write_file(dir.path() / "b.txt", "1,1,10,20,30,40\n1,2,oops\n");
  auto bad = read_mot(dir.path() / "b.txt");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("b.txt:2"), std::string::npos);
  // Found by fuzz_mot (tests/fuzz/regressions/fuzz_mot): a frame number past int64 was
  // converted with undefined behaviour; infinite boxes passed the area check.
  for (const char* line : {"1,166666666666666666666,100.5,200,30,80,1,-1\n", "1e300,1,10,20,30,40\n", "nan,1,10,20,30,40\n",
                           "1.5,1,10,20,30,40\n", "1,1,10,20,inf,40\n"}) {
    test::write_file(dir.path() / "c.txt", line);
    auto r2 = read_mot(dir.path() / "c.txt");
    EXPECT_FALSE(r2) << line;
  }
  test::write_file(dir.path() / "d.txt", "1.0,2.0,10,20,30,40\n");
  EXPECT_TRUE(read_mot(dir.path() / "d.txt")) << "integers written as 1.0 are fine";
}

}  // namespace
}  // namespace livemap::edge
