#include <mutex>

#include <gtest/gtest.h>

#include "edge/app/edge_runner.hpp"
#include "edge/capture/fake_frame_source.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

class RecordingPublisher final : public RecordPublisher {
 public:
  Status publish(const EdgeHealth& r) override { std::lock_guard l(mu); health.push_back(r); return ok(); }
  Status publish(const ObjectState&) override { return ok(); }
  Status publish(const SegmentObservation&) override { return ok(); }
  Status publish(const SkyObservation&) override { return ok(); }
  Status publish(const MovableObjectEvent&) override { return ok(); }
  bool hub_connected() const override { return true; }
  std::vector<EdgeHealth> snapshot() { std::lock_guard l(mu); return health; }
  std::mutex mu;
  std::vector<EdgeHealth> health;
};

config::CameraConfig camera(double period_s = 0.2) {
  config::CameraConfig c;
  c.id = "cam-test";
  c.board = "x86-generic";
  c.health.period_s = period_s;
  return c;
}

TEST(FrameStats, FpsOverAWindowAndDropsAddUp) {
  FrameStats s;
  const MonoTime t0{};
  EXPECT_DOUBLE_EQ(s.take_fps(t0), 0.0);
  for (int i = 0; i <= 10; ++i) s.on_frame(t0 + std::chrono::milliseconds(100 * i), i == 5 ? 2 : 0);
  EXPECT_EQ(s.frames_total(), 11u);
  EXPECT_EQ(s.drops_total(), 2u);
  EXPECT_NEAR(s.take_fps(t0 + std::chrono::seconds(1)), 11.0, 1e-9);
  for (int i = 1; i <= 5; ++i) s.on_frame(t0 + std::chrono::seconds(1) + std::chrono::milliseconds(200 * i), 0);
  EXPECT_NEAR(s.take_fps(t0 + std::chrono::seconds(2)), 5.0, 1e-9);
  // One still every 5 s, heartbeats every second: the window grows until it holds 3 frames.
  for (int i = 1; i <= 3; ++i) {
    for (int k = 1; k <= 4; ++k) {
      EXPECT_NEAR(s.take_fps(t0 + std::chrono::seconds(2 + 5 * (i - 1) + k)), 5.0, 1e-9) << "the previous figure while the window fills";
    }
    s.on_frame(t0 + std::chrono::seconds(2 + 5 * i), 0);
  }
  EXPECT_NEAR(s.take_fps(t0 + std::chrono::seconds(17)), 3.0 / 15.0, 1e-9);
}

TEST(Backoff, DoublesUpToTheCap) {
  Backoff b{std::chrono::milliseconds(100), std::chrono::milliseconds(700)};
  Duration d{0};
  std::vector<int64_t> seen;
  for (int i = 0; i < 5; ++i) seen.push_back(std::chrono::duration_cast<std::chrono::milliseconds>(d = b.next(d)).count());
  EXPECT_EQ(seen, (std::vector<int64_t>{100, 200, 400, 700, 700}));
}

TEST(EdgeRunner, HeartbeatsReportFramesAndFps) {
  SystemClock clock;
  RecordingPublisher pub;
  auto src = std::make_unique<FakeFrameSource>(FakeFrameSource::Script{.fps = 100}, clock);
  EdgeRunner runner(camera(), std::move(src), pub, clock);
  ASSERT_TRUE(runner.start());
  ASSERT_TRUE(test::eventually([&] { return pub.snapshot().size() >= 3; }, std::chrono::seconds(5)));
  runner.stop();
  const auto hs = pub.snapshot();
  const EdgeHealth& h = hs[hs.size() - 2];  // the last periodic one; the final one says stopping
  EXPECT_EQ(h.camera_id, "cam-test");
  EXPECT_EQ(h.state, EdgeState::kRunning);
  EXPECT_GT(h.fps, 50.0);
  EXPECT_LT(h.fps, 110.0);
  EXPECT_GT(h.frames_total, 20u);
  EXPECT_EQ(h.board, "x86-generic");
  EXPECT_FALSE(h.software_version.empty());
  EXPECT_EQ(hs.back().state, EdgeState::kStopping);
  EXPECT_GE(hs.back().frames_total, h.frames_total);
}

TEST(EdgeRunner, AFailingSourceIsReportedAndReopenedWithBackoff) {
  SystemClock clock;
  RecordingPublisher pub;
  auto src = std::make_unique<FakeFrameSource>(
      FakeFrameSource::Script{.fps = 200, .frames_before_failure = 5, .failed_opens = 2}, clock);
  FakeFrameSource* raw = src.get();
  EdgeRunner runner(camera(0.1), std::move(src), pub, clock,
                    Backoff{std::chrono::milliseconds(20), std::chrono::milliseconds(80)});
  ASSERT_TRUE(runner.start());
  ASSERT_TRUE(test::eventually([&] { return raw->opens() >= 6; }, std::chrono::seconds(5)))
      << "the runner keeps reopening a source that fails";
  ASSERT_TRUE(test::eventually([&] {
    for (const auto& h : pub.snapshot()) {
      if (h.state == EdgeState::kNoSource && h.source_reconnects >= 2) return true;
    }
    return false;
  }, std::chrono::seconds(5)));
  runner.stop();
  EXPECT_GE(runner.health().source_reconnects, 3u);
  EXPECT_GE(runner.health().frames_total, 10u) << "frames from several successful opens";
}

TEST(EdgeRunner, StopsPromptlyEvenWhileBackingOff) {
  SystemClock clock;
  RecordingPublisher pub;
  auto src = std::make_unique<FakeFrameSource>(FakeFrameSource::Script{.failed_opens = 1000}, clock);
  EdgeRunner runner(camera(), std::move(src), pub, clock, Backoff{std::chrono::seconds(20), std::chrono::seconds(60)});
  ASSERT_TRUE(runner.start());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const auto t0 = std::chrono::steady_clock::now();
  runner.stop();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(2));
  EXPECT_EQ(pub.snapshot().back().state, EdgeState::kStopping);
}

}  // namespace
}  // namespace livemap::edge
