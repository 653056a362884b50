#include <gtest/gtest.h>

#include "edge/appliance/appliance.hpp"
#include "edge/appliance/board.hpp"
#include "edge/appliance/fake_gpio.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;

// The LED over one pattern cycle, sampled every 10 ms: the lit runs' lengths in ms.
std::vector<int> lit_runs(LedPattern p, int cycle_ms) {
  std::vector<int> runs;
  int run = 0;
  for (int t = 0; t < cycle_ms; t += 10) {
    if (led_level(p, milliseconds(t))) {
      run += 10;
    } else if (run > 0) {
      runs.push_back(run);
      run = 0;
    }
  }
  if (run > 0) runs.push_back(run);
  return runs;
}

TEST(LedPattern, EachStateHasItsOwnSignature) {
  EXPECT_EQ(lit_runs(LedPattern::kBooting, 1000), (std::vector<int>{250, 250}));
  EXPECT_EQ(lit_runs(LedPattern::kRunning, 3000), (std::vector<int>{2900}));
  EXPECT_EQ(lit_runs(LedPattern::kNoHubLink, 2000), (std::vector<int>{150, 150}));
  EXPECT_EQ(lit_runs(LedPattern::kTamper, 2000), (std::vector<int>{150, 150, 150}));
  EXPECT_EQ(lit_runs(LedPattern::kFault, 1000).size(), 5u);
  EXPECT_TRUE(lit_runs(LedPattern::kOff, 3000).empty());
  // Patterns repeat.
  EXPECT_EQ(led_level(LedPattern::kNoHubLink, milliseconds(2100)), led_level(LedPattern::kNoHubLink, milliseconds(100)));
}

TEST(LedPattern, NextChangeIsTheNextEdgeOfTheLevel) {
  using std::chrono::microseconds;
  // Booting: edges every 250 ms; from inside a millisecond, the rest of it counts.
  EXPECT_EQ(led_next_change(LedPattern::kBooting, milliseconds(0)), milliseconds(250));
  EXPECT_EQ(led_next_change(LedPattern::kBooting, microseconds(249'700)), microseconds(300));
  EXPECT_EQ(led_next_change(LedPattern::kBooting, milliseconds(250)), milliseconds(250));
  // Running: dark from 2900 ms to 3000 ms of each cycle.
  EXPECT_EQ(led_next_change(LedPattern::kRunning, milliseconds(100)), milliseconds(2800));
  EXPECT_EQ(led_next_change(LedPattern::kRunning, milliseconds(2950)), milliseconds(50));
  // Tamper: the third flash ends at 750 ms, the cycle starts again at 2000 ms.
  EXPECT_EQ(led_next_change(LedPattern::kTamper, milliseconds(700)), milliseconds(50));
  EXPECT_EQ(led_next_change(LedPattern::kTamper, milliseconds(750)), milliseconds(1250));
  // Off never changes: a whole cycle.
  EXPECT_EQ(led_next_change(LedPattern::kOff, milliseconds(10)), milliseconds(3000));
  // Every edge found is an edge, and nothing changes before it.
  for (const auto p : {LedPattern::kBooting, LedPattern::kRunning, LedPattern::kNoHubLink, LedPattern::kTamper, LedPattern::kFault}) {
    for (int t = 0; t < 4000; t += 37) {
      const auto d = led_next_change(p, milliseconds(t));
      ASSERT_GT(d, Duration{0});
      EXPECT_NE(led_level(p, milliseconds(t) + d), led_level(p, milliseconds(t))) << to_string(p) << " at " << t;
      EXPECT_EQ(led_level(p, milliseconds(t) + d - milliseconds(1)), led_level(p, milliseconds(t))) << to_string(p) << " at " << t;
    }
  }
}

TEST(LedPattern, FaultBeforeTamperBeforeNoHubLink) {
  EXPECT_EQ(led_pattern_for(EdgeState::kRunning, true, false), LedPattern::kRunning);
  EXPECT_EQ(led_pattern_for(EdgeState::kRunning, false, false), LedPattern::kNoHubLink);
  EXPECT_EQ(led_pattern_for(EdgeState::kRunning, false, true), LedPattern::kTamper);
  EXPECT_EQ(led_pattern_for(EdgeState::kNoSource, false, true), LedPattern::kFault);
  EXPECT_EQ(led_pattern_for(EdgeState::kBooting, false, false), LedPattern::kBooting);
  EXPECT_EQ(led_pattern_for(EdgeState::kStopping, true, true), LedPattern::kOff);
}

TEST(Debouncer, BouncesShorterThanTheDebounceAreIgnored) {
  const MonoTime t0{};
  Debouncer d(milliseconds(50));
  // Contact bounce: 5 ms pulses, then the switch settles open at 30 ms.
  for (int i = 0; i < 6; ++i) d.feed({t0 + milliseconds(5 * i), i % 2 == 0});
  d.feed({t0 + milliseconds(30), true});
  EXPECT_FALSE(d.poll(t0 + milliseconds(60)));  // open for 30 ms only
  const auto change = d.poll(t0 + milliseconds(80));
  ASSERT_TRUE(change);
  EXPECT_TRUE(change->level);
  EXPECT_EQ(change->t, t0 + milliseconds(30)) << "the change is dated when the stable run began";
  EXPECT_FALSE(d.poll(t0 + milliseconds(200))) << "reported once";
  // A 20 ms glitch back to closed is not a closing.
  d.feed({t0 + milliseconds(300), false});
  d.feed({t0 + milliseconds(320), true});
  EXPECT_FALSE(d.poll(t0 + milliseconds(400)));
  EXPECT_TRUE(d.level());
}

TEST(IlluminatorControl, HysteresisAndDwellKeepTheLampFromFlickering) {
  const MonoTime t0{};
  IlluminatorControl c(40, 90, seconds(30));
  EXPECT_FALSE(c.update(t0, 30));
  EXPECT_FALSE(c.update(t0 + seconds(20), 30)) << "dark for 20 s only";
  EXPECT_FALSE(c.update(t0 + seconds(25), 60)) << "a bright moment resets the dwell";
  EXPECT_FALSE(c.update(t0 + seconds(30), 30));
  EXPECT_TRUE(c.update(t0 + seconds(61), 30));
  // The lamp lights the scene to 70: between the thresholds, it stays on.
  for (int s = 62; s < 200; s += 5) EXPECT_TRUE(c.update(t0 + seconds(s), 70));
  EXPECT_TRUE(c.update(t0 + seconds(200), 120));
  EXPECT_FALSE(c.update(t0 + seconds(231), 120)) << "day for 31 s: off";
}

TEST(Temperature, ReadsMillidegreesFromTheThermalZone) {
  test::TempDir dir;
  test::write_file(dir / "temp", "48312\n");
  ASSERT_TRUE(read_temperature_c((dir / "temp").string()));
  EXPECT_NEAR(*read_temperature_c((dir / "temp").string()), 48.312, 1e-9);
  EXPECT_FALSE(read_temperature_c((dir / "missing").string()));
  EXPECT_FALSE(read_temperature_c(""));
}

config::BoardProfile pi_like() {
  config::BoardProfile p;
  p.name = "test-board";
  p.status_led = {"gpiochip0", "LED"};
  p.tamper_switch = {"gpiochip0", "DOOR"};
  p.illuminator = {"gpiochip0", "IR"};
  return p;
}

TEST(Appliance, DrivesTheLedPatternAndReportsTamperWithItsTime) {
  FakeClock clock;
  FakeGpio gpio;
  for (const char* l : {"LED", "DOOR", "IR"}) gpio.add_line("gpiochip0", l);
  config::ApplianceConfig opts;
  opts.illuminator_dwell_s = 1;
  std::vector<std::string> problems;
  Appliance a(pi_like(), "boards/test/profile.yaml", opts, &gpio, clock, &problems);
  EXPECT_TRUE(problems.empty());
  const auto s0 = a.snapshot();
  EXPECT_TRUE(s0.has_led && s0.has_tamper && s0.has_illuminator);
  EXPECT_TRUE(gpio.line("gpiochip0", "DOOR").pull_up);

  // Running with a hub: the LED stays lit but blinks off once per 3 s.
  a.set_status(EdgeState::kRunning, true);
  std::vector<bool> seen;
  for (int i = 0; i < 300; ++i) {
    a.tick(clock.mono_now(), Duration{0});
    seen.push_back(gpio.line("gpiochip0", "LED").values.back());
    clock.advance(milliseconds(10));
  }
  EXPECT_EQ(std::count(seen.begin(), seen.end(), false), 10) << "100 ms dark in 3 s";

  // Hub lost: two flashes per 2 s on the line itself.
  a.set_status(EdgeState::kRunning, false);
  EXPECT_EQ(a.snapshot().pattern, LedPattern::kNoHubLink);
  const std::size_t before = gpio.line("gpiochip0", "LED").values.size();
  for (int i = 0; i < 200; ++i) {
    a.tick(clock.mono_now(), Duration{0});
    clock.advance(milliseconds(10));
  }
  const auto values = gpio.line("gpiochip0", "LED").values;
  const auto rising = [&] {
    int n = 0;
    for (std::size_t i = before; i < values.size(); ++i) n += values[i] && !values[i - 1];
    return n;
  }();
  EXPECT_EQ(rising, 2);

  // The door opens (with bounce) 5 s after the clock's start.
  const MonoTime t_open = clock.mono_now();
  gpio.inject_edge("gpiochip0", "DOOR", {t_open, true});
  gpio.inject_edge("gpiochip0", "DOOR", {t_open + milliseconds(2), false});
  gpio.inject_edge("gpiochip0", "DOOR", {t_open + milliseconds(4), true});
  clock.advance(milliseconds(100));
  a.tick(clock.mono_now(), Duration{0});
  const auto s1 = a.snapshot();
  EXPECT_TRUE(s1.tamper);
  EXPECT_EQ(s1.tamper_events, 1u);
  ASSERT_TRUE(s1.tamper_changed);
  EXPECT_EQ(*s1.tamper_changed, clock.utc_now() - milliseconds(96)) << "dated at the edge that began the stable run";
  EXPECT_EQ(s1.pattern, LedPattern::kTamper);
  a.set_status(EdgeState::kRunning, true);
  EXPECT_EQ(a.snapshot().pattern, LedPattern::kTamper) << "tamper holds while the enclosure is open";
  a.set_status(EdgeState::kNoSource, true);
  EXPECT_EQ(a.snapshot().pattern, LedPattern::kFault);

  // Closed again.
  gpio.inject_edge("gpiochip0", "DOOR", {clock.mono_now(), false});
  clock.advance(milliseconds(100));
  a.tick(clock.mono_now(), Duration{0});
  a.set_status(EdgeState::kRunning, true);
  EXPECT_FALSE(a.snapshot().tamper);
  EXPECT_EQ(a.snapshot().tamper_events, 1u);
  EXPECT_EQ(a.snapshot().pattern, LedPattern::kRunning);

  // Night falls: after the dwell the illuminator line goes high.
  EXPECT_EQ(gpio.line("gpiochip0", "IR").values, (std::vector<bool>{false}));
  for (int i = 0; i < 3; ++i) {
    a.on_brightness(clock.mono_now(), 10);
    a.tick(clock.mono_now(), Duration{0});
    clock.advance(milliseconds(600));
  }
  EXPECT_TRUE(a.snapshot().illuminator_on);
  EXPECT_EQ(gpio.line("gpiochip0", "IR").values.back(), true);
  a.stop();
  EXPECT_EQ(gpio.line("gpiochip0", "LED").values.back(), false) << "dark when stopped";
  EXPECT_EQ(gpio.line("gpiochip0", "IR").values.back(), false);
}

TEST(Appliance, AMissingLineIsNamedAndTheRestWorks) {
  FakeClock clock;
  FakeGpio gpio;
  gpio.add_line("gpiochip0", "LED");
  gpio.add_line("gpiochip0", "IR");  // no DOOR line on this board
  std::vector<std::string> problems;
  Appliance a(pi_like(), "/etc/livemap/board.yaml", {}, &gpio, clock, &problems);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("/etc/livemap/board.yaml: tamper_switch: line 'DOOR'"), std::string::npos) << problems[0];
  EXPECT_NE(problems[0].find("running without it"), std::string::npos);
  const auto s = a.snapshot();
  EXPECT_TRUE(s.has_led);
  EXPECT_FALSE(s.has_tamper);
  EXPECT_TRUE(s.has_illuminator);
  a.set_status(EdgeState::kBooting, true);
  a.tick(clock.mono_now(), Duration{0});
  clock.advance(milliseconds(300));
  a.tick(clock.mono_now(), Duration{0});
  EXPECT_GE(gpio.line("gpiochip0", "LED").values.size(), 2u) << "the LED blinks without the switch";
}

TEST(Appliance, WithoutGpioSupportTheProfileLinesAreReported) {
  FakeClock clock;
  std::vector<std::string> problems;
  Appliance a(pi_like(), "p.yaml", {}, nullptr, clock, &problems);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("no GPIO support"), std::string::npos);
  config::BoardProfile x86;
  x86.name = "x86-generic";
  problems.clear();
  Appliance b(x86, "x86.yaml", {}, nullptr, clock, &problems);
  EXPECT_TRUE(problems.empty()) << "a board without lines needs no GPIO";
  a.tick(clock.mono_now(), Duration{0});
  a.start();
  a.stop();
}

TEST(GpiodProvider, AMissingChipIsNamedAndTheApplianceRunsWithoutIt) {
  auto gpio = make_gpiod_provider("livemap-test");
  if (!gpio) GTEST_SKIP() << "this build has no libgpiod";
  // This machine has no GPIO chips (no /dev/gpiochip*), like a PC without a GPIO header.
  if (std::filesystem::exists("/dev/gpiochip0")) GTEST_SKIP() << "this machine has a GPIO chip";
  auto out = gpio->output({"gpiochip0", "GPIO17"}, false);
  ASSERT_FALSE(out);
  EXPECT_NE(out.error().message.find("chip 'gpiochip0': no such GPIO chip"), std::string::npos) << out.error().message;
  config::CameraConfig cam;
  cam.board = "rpi4";
  auto board = load_board_of(cam);
  ASSERT_TRUE(board) << board.error().message;
  FakeClock clock;
  std::vector<std::string> problems;
  Appliance a(board->profile, board->file.string(), {}, gpio.get(), clock, &problems);
  ASSERT_EQ(problems.size(), 3u);
  EXPECT_NE(problems[0].find("profile.yaml: status_led: chip 'gpiochip0': no such GPIO chip"), std::string::npos) << problems[0];
  EXPECT_NE(problems[1].find("illuminator:"), std::string::npos) << problems[1];
  EXPECT_NE(problems[2].find("tamper_switch:"), std::string::npos) << problems[2];
  a.set_status(EdgeState::kRunning, false);
  EXPECT_EQ(a.snapshot().pattern, LedPattern::kNoHubLink) << "the state is still tracked";
}

TEST(Board, TheCamerasBoardIsFoundAndMustMatchItsName) {
  config::CameraConfig cam;
  cam.board = "rpi4";
  auto b = load_board_of(cam);
  ASSERT_TRUE(b) << b.error().message;
  EXPECT_EQ(b->profile.name, "rpi4");
  EXPECT_EQ(b->profile.status_led.line, "GPIO17");
  cam.board = "no-such-board";
  auto missing = load_board_of(cam);
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("board 'no-such-board': no profile.yaml"), std::string::npos);
  cam.board = "rpi5";
  cam.appliance.board_profile = test::source_dir() / "boards/rpi4/profile.yaml";
  auto wrong = load_board_of(cam);
  ASSERT_FALSE(wrong);
  EXPECT_NE(wrong.error().message.find("name: is 'rpi4', but the camera's board is 'rpi5'"), std::string::npos) << wrong.error().message;
}

}  // namespace
}  // namespace livemap::edge
