#include <mutex>

#include <gtest/gtest.h>

#include "edge/app/edge_runner.hpp"
#include "edge/appliance/fake_gpio.hpp"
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
  Status publish(const CameraInfo& r) override { std::lock_guard l(mu); info.push_back(r); return ok(); }
  bool hub_connected() const override { return connected.load(); }
  std::atomic<bool> connected{true};
  std::vector<EdgeHealth> snapshot() { std::lock_guard l(mu); return health; }
  std::mutex mu;
  std::vector<EdgeHealth> health;
  std::vector<CameraInfo> info;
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

TEST(EdgeRunner, CameraInfoIsSentAtStartAndAgainWhenTheFrameRateIsKnown) {
  SystemClock clock;
  RecordingPublisher pub;
  auto src = std::make_unique<FakeFrameSource>(FakeFrameSource::Script{.fps = 25}, clock);
  config::CameraConfig c = camera();
  c.image = {.width = 320, .height = 240};
  EdgeRunner runner(c, std::move(src), pub, clock);
  ASSERT_TRUE(runner.start());
  ASSERT_TRUE(test::eventually([&] {
    std::lock_guard l(pub.mu);
    return !pub.info.empty() && pub.info.back().fps == 25;
  }, std::chrono::seconds(5)));
  // Heartbeats go on; CameraInfo does not repeat while nothing changes.
  ASSERT_TRUE(test::eventually([&] { return pub.snapshot().size() >= 4; }, std::chrono::seconds(5)));
  runner.stop();
  std::lock_guard l(pub.mu);
  ASSERT_LE(pub.info.size(), 2u) << "at start (perhaps before the source opened), then with the source's rate";
  const CameraInfo& info = pub.info.back();
  EXPECT_EQ(info.camera_id, "cam-test");
  EXPECT_EQ(info.width_px, 320);
  EXPECT_EQ(info.height_px, 240);
  EXPECT_FALSE(info.pose) << "no georeferencing configured";
  EXPECT_TRUE(info.coverage_in_site_m.empty());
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

// What the runner told the service manager, with when.
class RecordingNotifier final : public ServiceNotifier {
 public:
  struct Event {
    std::string what;
    MonoTime t;
  };
  void ready(std::string_view) override { add("READY"); }
  void watchdog() override { add("WATCHDOG"); }
  void stopping() override { add("STOPPING"); }
  void status(std::string_view) override {}
  std::optional<Duration> watchdog_interval() const override { return std::chrono::milliseconds(400); }
  std::vector<Event> events() { std::lock_guard l(mu); return log; }
  int count(const std::string& what) {
    std::lock_guard l(mu);
    return static_cast<int>(std::count_if(log.begin(), log.end(), [&](const Event& e) { return e.what == what; }));
  }

 private:
  void add(std::string what) { std::lock_guard l(mu); log.push_back({std::move(what), std::chrono::steady_clock::now()}); }
  std::mutex mu;
  std::vector<Event> log;
};

TEST(EdgeRunner, ReadyOnceFramesFlowAndTheWatchdogOnlyWhileTheyDo) {
  SystemClock clock;
  RecordingPublisher pub;
  RecordingNotifier notifier;
  // The camera refuses to open for ~0.3 s, delivers 0.5 s of frames, then hangs for 2 s.
  auto src = std::make_unique<FakeFrameSource>(
      FakeFrameSource::Script{.fps = 50, .frames_before_failure = 25, .failed_opens = 2, .stall_s = 2.0}, clock);
  FakeFrameSource* raw = src.get();
  auto cfg = camera(0.2);
  cfg.appliance.watchdog_frame_gap_s = 0.5;
  EdgeRunner runner(cfg, std::move(src), pub, clock, Backoff{std::chrono::milliseconds(100), std::chrono::milliseconds(200)});
  runner.attach(nullptr, &notifier, "");
  const MonoTime t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(runner.start());
  ASSERT_TRUE(test::eventually([&] { return raw->stalls() >= 1; }, std::chrono::seconds(6)));
  const MonoTime stall_end = std::chrono::steady_clock::now();
  ASSERT_TRUE(test::eventually([&] { return notifier.count("WATCHDOG") > 0 && notifier.events().back().t > stall_end + std::chrono::milliseconds(300); },
                               std::chrono::seconds(5)))
      << "pings resume with the frames";
  runner.stop();
  const auto events = notifier.events();
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.front().what, "READY");
  EXPECT_GT(events.front().t - t0, std::chrono::milliseconds(250)) << "not before the camera opened";
  EXPECT_EQ(notifier.count("READY"), 1);
  // The stall began ~0.5 s after the frames did and lasted 2 s: with a 0.5 s gap allowed, no
  // ping may fall in [stall start + 0.5 s + one tick, stall end].
  const MonoTime frames_began = events.front().t;
  int pings_before = 0, pings_in_stall = 0, pings_after = 0;
  for (const auto& e : events) {
    if (e.what != "WATCHDOG") continue;
    if (e.t < frames_began + std::chrono::milliseconds(500)) ++pings_before;
    else if (e.t > frames_began + std::chrono::milliseconds(1300) && e.t < stall_end - std::chrono::milliseconds(100)) ++pings_in_stall;
    else if (e.t > stall_end) ++pings_after;
  }
  EXPECT_GE(pings_before, 1);
  EXPECT_EQ(pings_in_stall, 0) << "no WATCHDOG while the camera hangs";
  EXPECT_GE(pings_after, 1);
}

TEST(EdgeRunner, AHubOutageShowsOnTheLedAndIsCountedWhenTheLinkReturns) {
  SystemClock clock;
  RecordingPublisher pub;
  pub.connected = false;
  FakeGpio gpio;
  gpio.add_line("gpiochip0", "LED");
  config::BoardProfile board;
  board.name = "x86-generic";
  board.status_led = {"gpiochip0", "LED"};
  auto cfg = camera(0.1);
  cfg.appliance.hub_link_grace_s = 0.3;
  Appliance appliance(board, "profile.yaml", cfg.appliance, &gpio, clock);
  auto src = std::make_unique<FakeFrameSource>(FakeFrameSource::Script{.fps = 50}, clock);
  EdgeRunner runner(cfg, std::move(src), pub, clock);
  runner.attach(&appliance, nullptr, "");
  ASSERT_TRUE(runner.start());
  ASSERT_TRUE(test::eventually([&] { return appliance.snapshot().pattern == LedPattern::kNoHubLink; }, std::chrono::seconds(3)));
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  EXPECT_EQ(runner.health().hub_outages, 0u) << "counted when the link returns";
  EXPECT_GT(runner.health().frames_total, 40u) << "capture goes on without a hub";
  pub.connected = true;
  ASSERT_TRUE(test::eventually([&] { return runner.health().hub_outages == 1; }, std::chrono::seconds(3)));
  EXPECT_GE(runner.health().last_outage_s, 1u);
  EXPECT_EQ(appliance.snapshot().pattern, LedPattern::kRunning);
  ASSERT_TRUE(test::eventually([&] { return !pub.snapshot().empty() && pub.snapshot().back().hub_outages == 1; }, std::chrono::seconds(3)))
      << "the next heartbeat reports it";
  runner.stop();
}

}  // namespace
}  // namespace livemap::edge
