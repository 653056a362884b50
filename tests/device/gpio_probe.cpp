// Runs inside the test VM (tests/device/run_gpiosim_test.sh): the appliance on real GPIO
// lines of the kernel's gpio-sim driver through livemap's libgpiod backend. gpio-sim chips
// were made through configfs with the lines a board profile names; each simulated line has
// a sysfs directory (sim_gpioN) whose `pull` drives an input as a switch would.
//
// What the lines did is read from the kernel: every value a consumer sets on a line is a
// gpio_value trace event (tracefs, on CLOCK_MONOTONIC), and the tamper input's edges carry
// the kernel's event times. Prints one line "GPIO-PROBE {json}":
//   led          per pattern, each on/off run against led_level's definition (ms errors)
//   tamper       N debounced changes from N switch movements that each bounce for 2 ms
//   illuminator  the lamp line's switches for a scripted scene brightness
//   absent_line  a profile naming a line the chip does not have
//   refused_bias a tamper switch on a chip that refuses the pull-up bias
//   gpio_probe PROFILE SIM_DIR NO_PULL_PROFILE NO_PULL_SIM_DIR SECONDS_PER_PATTERN TAMPER_CHANGES
#include <gpiod.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "edge/appliance/appliance.hpp"
#include "edge/appliance/gpio.hpp"

namespace {

using namespace livemap;
using namespace std::chrono;
using nlohmann::json;
namespace fs = std::filesystem;

const fs::path kTracing = "/sys/kernel/tracing";

bool write_file(const fs::path& file, const std::string& value) {
  std::ofstream f(file);
  f << value;
  f.flush();
  return static_cast<bool>(f);
}

std::string read_file(const fs::path& file) {
  std::ifstream f(file);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// The global number of a chip's first line (gpiolib's sysfs class), by label.
int chip_base(const std::string& label) {
  for (const auto& e : fs::directory_iterator("/sys/class/gpio")) {
    if (e.path().filename().string().rfind("gpiochip", 0) != 0) continue;
    std::string l = read_file(e.path() / "label");
    while (!l.empty() && (l.back() == '\n' || l.back() == ' ')) l.pop_back();
    if (l == label) return std::stoi(read_file(e.path() / "base"));
  }
  return -1;
}

// A line's offset on its chip, by name.
int line_offset(const std::string& chip, const std::string& line) {
  gpiod_chip* c = gpiod_chip_open_lookup(chip.c_str());
  if (!c) return -1;
  gpiod_line* l = gpiod_chip_find_line(c, line.c_str());
  const int offset = l ? static_cast<int>(gpiod_line_offset(l)) : -1;
  gpiod_chip_close(c);
  return offset;
}

struct Change {
  double t_s;  // CLOCK_MONOTONIC
  int gpio;
  int value;
};

void trace_start() {
  write_file(kTracing / "tracing_on", "0");
  write_file(kTracing / "trace_clock", "mono");
  write_file(kTracing / "events/gpio/gpio_value/enable", "1");
  write_file(kTracing / "trace", "");
  write_file(kTracing / "tracing_on", "1");
}

std::vector<Change> trace_stop() {
  write_file(kTracing / "tracing_on", "0");
  std::vector<Change> out;
  std::ifstream f(kTracing / "trace");
  static const std::regex event(R"(\s(\d+\.\d+): gpio_value: (\d+) set (\d+))");
  std::string line;
  std::smatch m;
  while (std::getline(f, line)) {
    if (std::regex_search(line, m, event)) out.push_back({std::stod(m[1]), std::stoi(m[2]), std::stoi(m[3])});
  }
  return out;
}

using seconds_d = duration<double>;

double mono_s() { return duration<double>(steady_clock::now().time_since_epoch()).count(); }

struct Run {
  bool level;
  double ms;
};

// The pattern's runs over one cycle, from its definition.
std::vector<Run> defined_runs(edge::LedPattern p, int cycle_ms) {
  std::vector<Run> runs;
  for (int t = 0; t < cycle_ms; ++t) {
    const bool v = edge::led_level(p, milliseconds(t));
    if (runs.empty() || runs.back().level != v) {
      runs.push_back({v, 1});
    } else {
      runs.back().ms += 1;
    }
  }
  if (runs.size() > 1 && runs.front().level == runs.back().level) {
    runs.front().ms += runs.back().ms;
    runs.pop_back();
  }
  return runs;
}

double median(std::vector<double> v) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : (v[v.size() / 2 - 1] + v[v.size() / 2]) / 2;
}

// Measured runs (between consecutive level changes of the LED line) against the definition,
// aligned on the cyclic phase that fits best.
// Changes before `since` (the pattern in force until then) are left out.
json score_led(const std::vector<Change>& changes, int gpio, edge::LedPattern p, int cycle_ms, double since) {
  std::vector<Change> led;
  for (const auto& c : changes) {
    if (c.gpio == gpio && c.t_s >= since && (led.empty() || led.back().value != c.value)) led.push_back(c);
  }
  std::vector<Run> measured;
  for (std::size_t i = 0; i + 1 < led.size(); ++i) measured.push_back({led[i].value != 0, (led[i + 1].t_s - led[i].t_s) * 1e3});
  const auto defined = defined_runs(p, cycle_ms);
  json r = {{"pattern", edge::to_string(p)}, {"runs", measured.size()}};
  if (measured.empty()) return r;
  double best = INFINITY;
  std::vector<double> best_errors;
  for (std::size_t phase = 0; phase < defined.size(); ++phase) {
    std::vector<double> errors;
    double sum = 0;
    for (std::size_t i = 0; i < measured.size(); ++i) {
      const Run& d = defined[(phase + i) % defined.size()];
      const double e = d.level == measured[i].level ? measured[i].ms - d.ms : INFINITY;
      errors.push_back(e);
      sum += std::fabs(e);
    }
    if (sum < best) {
      best = sum;
      best_errors = errors;
    }
  }
  std::vector<double> abs_errors;
  for (double e : best_errors) abs_errors.push_back(std::fabs(e));
  r["median_abs_error_ms"] = median(abs_errors);
  const auto worst = std::max_element(abs_errors.begin(), abs_errors.end());
  r["worst_abs_error_ms"] = *worst;
  r["worst_run"] = {{"index", worst - abs_errors.begin()}, {"level", measured[worst - abs_errors.begin()].level},
                    {"ms", measured[worst - abs_errors.begin()].ms}};
  return r;
}

config::ApplianceConfig options() {
  config::ApplianceConfig o;
  o.tamper_debounce_ms = 50;
  o.illuminator_on_below = 40;
  o.illuminator_off_above = 90;
  o.illuminator_dwell_s = 1.0;
  return o;
}

// A switch moving to `level` through the simulator: it bounces for 2 ms, then rests there.
// Returns the monotonic time of the last movement.
double move_switch(const fs::path& pull, bool level) {
  const char* to = level ? "pull-up" : "pull-down";
  const char* back = level ? "pull-down" : "pull-up";
  double last = 0;
  for (int i = 0; i < 3; ++i) {
    write_file(pull, to);
    std::this_thread::sleep_for(microseconds(400));
    write_file(pull, back);
    std::this_thread::sleep_for(microseconds(400));
  }
  last = mono_s();
  write_file(pull, to);
  return last;
}

json led_patterns(edge::Appliance& app, const fs::path& tamper_pull, int led_gpio, double seconds) {
  json out = json::array();
  struct Step {
    edge::LedPattern pattern;
    EdgeState state;
    bool hub;
    int cycle_ms;
  };
  const Step steps[] = {{edge::LedPattern::kBooting, EdgeState::kBooting, true, 500},
                        {edge::LedPattern::kRunning, EdgeState::kRunning, true, 3000},
                        {edge::LedPattern::kNoHubLink, EdgeState::kRunning, false, 2000},
                        {edge::LedPattern::kFault, EdgeState::kNoSource, true, 200},
                        {edge::LedPattern::kTamper, EdgeState::kRunning, true, 2000}};
  for (const auto& s : steps) {
    if (s.pattern == edge::LedPattern::kTamper) {
      // Fault outranks tamper: the camera runs again before the enclosure opens.
      app.set_status(s.state, s.hub);
      std::this_thread::sleep_for(milliseconds(300));
    }
    trace_start();
    if (s.pattern == edge::LedPattern::kTamper) {
      move_switch(tamper_pull, true);  // the enclosure opens: tamper takes over once debounced
      const auto until = steady_clock::now() + seconds_d(2);
      while (app.snapshot().pattern != s.pattern && steady_clock::now() < until) std::this_thread::sleep_for(milliseconds(1));
    } else {
      app.set_status(s.state, s.hub);
    }
    const double since = mono_s();
    std::this_thread::sleep_for(seconds_d(seconds));
    json r = score_led(trace_stop(), led_gpio, s.pattern, s.cycle_ms, since);
    r["shown"] = edge::to_string(app.snapshot().pattern);
    out.push_back(r);
  }
  move_switch(tamper_pull, false);
  std::this_thread::sleep_for(milliseconds(200));
  return out;
}

json tamper_changes(edge::Appliance& app, const fs::path& pull, int changes) {
  SystemClock clock;
  json r;
  const auto start = app.snapshot();
  bool level = start.tamper;
  int accepted = 0, wrong = 0;
  std::vector<double> stamp_errors;
  auto previous = start.tamper_changed;
  for (int i = 0; i < changes; ++i) {
    level = !level;
    const double t_last = move_switch(pull, level);
    const UtcTime utc_last = clock.utc_now() - duration_cast<Duration>(duration<double>(mono_s() - t_last));
    std::this_thread::sleep_for(milliseconds(150));  // three debounce periods
    const auto s = app.snapshot();
    if (s.tamper != level) ++wrong;
    if (s.tamper_changed && s.tamper_changed != previous) {
      ++accepted;
      stamp_errors.push_back(std::fabs(duration<double, std::milli>(*s.tamper_changed - utc_last).count()));
    }
    previous = s.tamper_changed;
  }
  const auto end = app.snapshot();
  r["movements"] = changes;
  r["changes_seen"] = accepted;
  r["wrong_level_after_rest"] = wrong;
  r["openings"] = end.tamper_events - start.tamper_events;
  r["stamp_median_error_ms"] = median(stamp_errors);
  r["stamp_worst_error_ms"] = stamp_errors.empty() ? -1 : *std::max_element(stamp_errors.begin(), stamp_errors.end());
  return r;
}

json illuminator(edge::Appliance& app, int lamp_gpio, double dwell_s) {
  SystemClock clock;
  // Scene brightness: (seconds, luma). Two short dips past a threshold, one level between
  // them, and two sustained crossings: the lamp must switch exactly twice.
  const std::vector<std::pair<double, double>> script = {{2.0, 150}, {0.5, 20}, {1.5, 150}, {2.5, 20},
                                                         {0.5, 150}, {1.5, 60}, {2.5, 120}};
  trace_start();
  const double t0 = mono_s();
  std::vector<double> crossings;  // when each sustained crossing began
  double t = 0;
  for (std::size_t i = 0; i < script.size(); ++i) {
    const auto [span, luma] = script[i];
    if (span >= dwell_s + 1) crossings.push_back(t0 + t);
    const auto until = steady_clock::now() + duration<double>(span);
    while (steady_clock::now() < until) {
      app.on_brightness(clock.mono_now(), luma);
      std::this_thread::sleep_for(milliseconds(100));
    }
    t += span;
  }
  std::vector<Change> lamp;
  for (const auto& c : trace_stop()) {
    if (c.gpio == lamp_gpio && (lamp.empty() || lamp.back().value != c.value)) lamp.push_back(c);
  }
  json r = {{"switches", lamp.size()}, {"dwell_s", dwell_s}};
  json after = json::array();
  // The first sustained span is the bright start (no switch); the next two are crossings.
  for (std::size_t i = 0; i < lamp.size(); ++i) {
    if (i + 1 < crossings.size()) after.push_back({{"on", lamp[i].value != 0}, {"after_crossing_s", lamp[i].t_s - crossings[i + 1]}});
  }
  r["switch_times"] = after;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 7) {
    std::fprintf(stderr, "usage: gpio_probe PROFILE SIM_DIR NO_PULL_PROFILE NO_PULL_SIM_DIR SECONDS_PER_PATTERN TAMPER_CHANGES\n");
    return 2;
  }
  const fs::path profile_file = argv[1], sim = argv[2], no_pull_file = argv[3], no_pull_sim = argv[4];
  const double seconds = std::stod(argv[5]);
  const int changes = std::stoi(argv[6]);
  SystemClock clock;
  json out;
  auto profile = config::load_board(profile_file);
  if (!profile) {
    std::printf("GPIO-PROBE %s\n", json{{"error", profile.error().message}}.dump().c_str());
    return 1;
  }
  auto gpio = edge::make_gpiod_provider("livemap-edge");
  const auto& p = *profile;
  const int base = chip_base(p.status_led.chip);
  const int led_gpio = base + line_offset(p.status_led.chip, p.status_led.line);
  const int lamp_gpio = base + line_offset(p.illuminator.chip, p.illuminator.line);
  const fs::path tamper_pull = sim / ("sim_gpio" + std::to_string(line_offset(p.tamper_switch.chip, p.tamper_switch.line))) / "pull";
  out["chip"] = {{"label", p.status_led.chip}, {"base", base}, {"led_gpio", led_gpio}, {"lamp_gpio", lamp_gpio}};
  {
    std::vector<std::string> problems;
    edge::Appliance app(p, profile_file.string(), options(), gpio.get(), clock, &problems);
    const auto s = app.snapshot();
    out["lines"] = {{"led", s.has_led}, {"tamper", s.has_tamper}, {"illuminator", s.has_illuminator}, {"problems", problems}};
    app.start();
    // The pull-up the appliance asked for reads as an open door until the switch, closed,
    // pulls the line down (gpio-sim keeps one pull per line: the last one set).
    write_file(tamper_pull, "pull-down");
    std::this_thread::sleep_for(milliseconds(300));
    out["closed_at_start"] = !app.snapshot().tamper;
    out["led"] = led_patterns(app, tamper_pull, led_gpio, seconds);
    app.set_status(EdgeState::kRunning, true);
    out["tamper"] = tamper_changes(app, tamper_pull, changes);
    out["illuminator"] = illuminator(app, lamp_gpio, options().illuminator_dwell_s);
    app.stop();
  }
  {
    // The same profile with an illuminator line the chip does not have.
    auto absent = p;
    absent.illuminator.line = "GPIO99";
    std::vector<std::string> problems;
    edge::Appliance app(absent, profile_file.string(), options(), gpio.get(), clock, &problems);
    const auto s = app.snapshot();
    out["absent_line"] = {{"led", s.has_led}, {"tamper", s.has_tamper}, {"illuminator", s.has_illuminator}, {"problems", problems}};
  }
  {
    auto no_pull = config::load_board(no_pull_file);
    if (!no_pull) {
      out["refused_bias"] = {{"error", no_pull.error().message}};
    } else {
      json r;
      // The chip's own answer to the pull-up, asked directly.
      gpiod_chip* c = gpiod_chip_open_lookup(no_pull->tamper_switch.chip.c_str());
      gpiod_line* l = c ? gpiod_chip_find_line(c, no_pull->tamper_switch.line.c_str()) : nullptr;
      if (l) {
        const int rc = gpiod_line_request_both_edges_events_flags(l, "gpio-probe", GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP);
        r["direct_pull_up_refused"] = rc < 0;
        r["direct_errno"] = rc < 0 ? std::strerror(errno) : "";
        if (rc == 0) gpiod_line_release(l);
      }
      if (c) gpiod_chip_close(c);
      std::vector<std::string> problems;
      edge::Appliance app(*no_pull, no_pull_file.string(), options(), gpio.get(), clock, &problems);
      r["tamper"] = app.snapshot().has_tamper;
      r["problems"] = problems;
      app.start();
      app.set_status(EdgeState::kRunning, true);
      const fs::path pull = no_pull_sim / ("sim_gpio" + std::to_string(line_offset(no_pull->tamper_switch.chip, no_pull->tamper_switch.line))) / "pull";
      r["switch"] = tamper_changes(app, pull, 4);
      app.stop();
      out["refused_bias"] = r;
    }
  }
  std::printf("GPIO-PROBE %s\n", out.dump().c_str());
  std::fflush(stdout);
  return 0;
}
