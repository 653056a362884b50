// What a unit on a pole shows and senses through its board's GPIO: the status LED's
// patterns, the tamper (door) switch, the IR illuminator, and the board's temperature.
//
// The logic (patterns, debouncing, hysteresis) is pure and takes `now`; Appliance ties it to
// the lines a board profile names and runs it on one thread. Any line that cannot be had is
// reported naming the profile field, and the unit runs on without that function.
#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <thread>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/records/records.hpp"
#include "edge/appliance/gpio.hpp"

namespace livemap::edge {

// In order of precedence: the LED shows the first that applies.
enum class LedPattern : uint8_t { kOff, kFault, kTamper, kNoHubLink, kBooting, kRunning };
const char* to_string(LedPattern p);

// Whether the LED is lit `since` after the pattern began. Patterns repeat:
//   booting     2 Hz even blink
//   running     on, with a 100 ms blink off every 3 s (the process is alive)
//   no hub link two 150 ms flashes every 2 s
//   tamper      three 150 ms flashes every 2 s
//   fault       5 Hz fast blink (no camera, or capture failing)
//   off         dark (stopping)
bool led_level(LedPattern p, Duration since);

// How long after `since` the pattern's level next changes (led_level's edges, to the
// millisecond); one full cycle (3 s at most) for a pattern that stays as it is. The
// appliance's thread sleeps until then, so each edge is written when it is due, not at the
// next fixed tick.
Duration led_next_change(LedPattern p, Duration since);

// The pattern for a state: fault (no source / fault) before tamper before no hub link.
LedPattern led_pattern_for(EdgeState state, bool hub_link, bool tamper);

// A switch's level accepted once it held for `debounce`; bounces shorter than that are ignored.
class Debouncer {
 public:
  explicit Debouncer(Duration debounce, bool initial = false) : debounce_(debounce), stable_(initial), pending_(initial) {}
  // Starts over at a known level (the switch as read when its line was requested).
  void reset(bool level) { stable_ = pending_ = level; }
  void feed(const GpioEdge& e);
  // A newly accepted level and when its run began, or none.
  std::optional<GpioEdge> poll(MonoTime now);
  bool level() const { return stable_; }

 private:
  Duration debounce_;
  bool stable_;
  bool pending_;
  MonoTime pending_since_{};
};

// Illuminator on below `on_below` and off above `off_above` (mean luma 0–255), each only
// after the scene held there for `dwell`: the lamp's own light must not switch it back.
class IlluminatorControl {
 public:
  IlluminatorControl(double on_below, double off_above, Duration dwell) : on_below_(on_below), off_above_(off_above), dwell_(dwell) {}
  // The lamp's state after this brightness sample.
  bool update(MonoTime now, double mean_luma);
  bool on() const { return on_; }

 private:
  double on_below_, off_above_;
  Duration dwell_;
  bool on_ = false;
  std::optional<MonoTime> crossing_since_;
};

// Degrees Celsius from a sysfs thermal zone (millidegrees); none when unreadable.
std::optional<double> read_temperature_c(const std::string& thermal_zone_file);

// The kernel's view of the system clock (adjtimex(2) with no modes set, which any user may
// call): synchronised unless the kernel reports TIME_ERROR (STA_UNSYNC, set until NTP or
// systemd-timesyncd disciplines the clock), and its maximum error estimate.
struct KernelClock {
  ClockSync sync = ClockSync::kUnknown;
  uint32_t max_error_ms = 0;
};
KernelClock read_kernel_clock();

class Appliance {
 public:
  struct Snapshot {
    LedPattern pattern = LedPattern::kBooting;
    bool tamper = false;
    std::optional<UtcTime> tamper_changed;  // last accepted change of the switch
    uint32_t tamper_events = 0;             // openings since start
    bool illuminator_on = false;
    bool has_led = false, has_tamper = false, has_illuminator = false;
  };

  // Requests the profile's lines from `gpio` (null: no GPIO at all). Each line that cannot be
  // had is logged as an error naming `profile_file` and the field (status_led.chip, …) and
  // added to `problems`; the rest work.
  Appliance(const config::BoardProfile& profile, const std::string& profile_file, const config::ApplianceConfig& options,
            GpioProvider* gpio, const Clock& clock, std::vector<std::string>* problems = nullptr);
  ~Appliance();

  void set_status(EdgeState state, bool hub_link);
  void on_brightness(MonoTime now, double mean_luma);
  // One step: tamper edges (waiting up to `wait` for them), debouncing, LED, illuminator.
  void tick(MonoTime now, Duration wait);
  void start();  // a thread calling tick every 20 ms
  void stop();
  Snapshot snapshot() const;

 private:
  void loop();
  void set_led(bool on);

  const Clock& clock_;
  log::Logger log_;
  std::unique_ptr<GpioOutput> led_, lamp_;
  std::unique_ptr<GpioInput> tamper_in_;
  Debouncer debouncer_;
  IlluminatorControl illuminator_;

  mutable std::mutex mu_;
  std::condition_variable wake_;
  Snapshot snap_;
  MonoTime pattern_since_{};
  std::optional<bool> led_written_;
  std::optional<bool> lamp_wanted_;
  bool lamp_written_ = false;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace livemap::edge
