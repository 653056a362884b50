#include "edge/appliance/appliance.hpp"

#include <sys/timex.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>

namespace livemap::edge {

const char* to_string(LedPattern p) {
  switch (p) {
    case LedPattern::kOff: return "off";
    case LedPattern::kFault: return "fault";
    case LedPattern::kTamper: return "tamper";
    case LedPattern::kNoHubLink: return "no-hub-link";
    case LedPattern::kBooting: return "booting";
    case LedPattern::kRunning: return "running";
  }
  return "?";
}

namespace {

struct Flash {
  int on_ms, off_ms;
};

// Lit while `t` (ms into the cycle) falls inside one of `count` flashes from the cycle's start.
bool flashes(int64_t t, int period_ms, int count, Flash f) {
  t %= period_ms;
  for (int i = 0; i < count; ++i) {
    const int64_t start = i * (f.on_ms + f.off_ms);
    if (t >= start && t < start + f.on_ms) return true;
  }
  return false;
}

}  // namespace

bool led_level(LedPattern p, Duration since) {
  const int64_t t = std::max<int64_t>(0, std::chrono::duration_cast<std::chrono::milliseconds>(since).count());
  switch (p) {
    case LedPattern::kOff: return false;
    case LedPattern::kBooting: return flashes(t, 500, 1, {250, 250});
    case LedPattern::kRunning: return t % 3000 < 2900;
    case LedPattern::kNoHubLink: return flashes(t, 2000, 2, {150, 150});
    case LedPattern::kTamper: return flashes(t, 2000, 3, {150, 150});
    case LedPattern::kFault: return flashes(t, 200, 1, {100, 100});
  }
  return false;
}

Duration led_next_change(LedPattern p, Duration since) {
  using std::chrono::milliseconds;
  const auto ms = std::max<int64_t>(0, std::chrono::duration_cast<milliseconds>(since).count());
  const bool now = led_level(p, milliseconds(ms));
  constexpr int64_t kLongestCycleMs = 3000;
  for (int64_t t = ms + 1; t <= ms + kLongestCycleMs; ++t) {
    if (led_level(p, milliseconds(t)) != now) return milliseconds(t) - since;
  }
  return milliseconds(kLongestCycleMs);
}

LedPattern led_pattern_for(EdgeState state, bool hub_link, bool tamper) {
  if (state == EdgeState::kStopping) return LedPattern::kOff;
  if (state == EdgeState::kNoSource || state == EdgeState::kFault) return LedPattern::kFault;
  if (tamper) return LedPattern::kTamper;
  if (state == EdgeState::kBooting) return LedPattern::kBooting;
  if (!hub_link) return LedPattern::kNoHubLink;
  return LedPattern::kRunning;
}

void Debouncer::feed(const GpioEdge& e) {
  if (e.level == pending_) return;
  pending_ = e.level;
  pending_since_ = e.t;
}

std::optional<GpioEdge> Debouncer::poll(MonoTime now) {
  if (pending_ == stable_ || now - pending_since_ < debounce_) return std::nullopt;
  stable_ = pending_;
  return GpioEdge{pending_since_, stable_};
}

bool IlluminatorControl::update(MonoTime now, double mean_luma) {
  const bool crossing = on_ ? mean_luma > off_above_ : mean_luma < on_below_;
  if (!crossing) {
    crossing_since_.reset();
    return on_;
  }
  if (!crossing_since_) crossing_since_ = now;
  if (now - *crossing_since_ >= dwell_) {
    on_ = !on_;
    crossing_since_.reset();
  }
  return on_;
}

std::optional<double> read_temperature_c(const std::string& file) {
  if (file.empty()) return std::nullopt;
  std::ifstream in(file);
  long milli = 0;
  if (!(in >> milli)) return std::nullopt;
  return static_cast<double>(milli) / 1000.0;
}

KernelClock read_kernel_clock() {
  struct timex tx {};
  const int state = adjtimex(&tx);
  if (state < 0) {
    // ProtectClock= in the unit filters adjtimex even read-only: ask systemd-timesyncd,
    // which touches this file once it has synchronised the clock.
    std::error_code ec;
    if (std::filesystem::exists("/run/systemd/timesync/synchronized", ec)) return {ClockSync::kSynchronised, 0};
    return {};
  }
  KernelClock k;
  k.sync = state == TIME_ERROR || (tx.status & STA_UNSYNC) ? ClockSync::kUnsynchronised : ClockSync::kSynchronised;
  k.max_error_ms = static_cast<uint32_t>(std::clamp<long>(tx.maxerror / 1000, 0, UINT32_MAX));
  return k;
}

Appliance::Appliance(const config::BoardProfile& profile, const std::string& profile_file, const config::ApplianceConfig& options,
                     GpioProvider* gpio, const Clock& clock, std::vector<std::string>* problems)
    : clock_(clock),
      log_(log::component("edge.appliance")),
      debouncer_(from_seconds(options.tamper_debounce_ms / 1000.0)),
      illuminator_(options.illuminator_on_below, options.illuminator_off_above,
                   from_seconds(options.illuminator_dwell_s)) {
  pattern_since_ = clock_.mono_now();
  auto fail = [&](const char* field, const Error& e) {
    const std::string msg = fmt::format("{}: {}: {}; running without it", profile_file, field, e.message);
    log_->error("{}", msg);
    if (problems) problems->push_back(msg);
  };
  if (!gpio) {
    const bool wants = !profile.status_led.chip.empty() || !profile.tamper_switch.chip.empty() || !profile.illuminator.chip.empty();
    if (wants) {
      const std::string msg = fmt::format("{}: this build has no GPIO support (libgpiod); LED, tamper switch and illuminator are off", profile_file);
      log_->error("{}", msg);
      if (problems) problems->push_back(msg);
    }
    return;
  }
  auto request_output = [&](const config::GpioLineConfig& line, const char* field, bool initial) -> std::unique_ptr<GpioOutput> {
    if (line.chip.empty()) return nullptr;
    auto out = gpio->output(line, initial);
    if (out) return std::move(*out);
    fail(field, out.error());
    return nullptr;
  };
  led_ = request_output(profile.status_led, "status_led", true);
  lamp_ = request_output(profile.illuminator, "illuminator", false);
  snap_.has_led = led_ != nullptr;
  snap_.has_illuminator = lamp_ != nullptr;
  if (led_) led_written_ = true;
  if (!profile.tamper_switch.chip.empty()) {
    if (auto in = gpio->input(profile.tamper_switch, true)) {
      tamper_in_ = std::move(*in);
      snap_.has_tamper = true;
      if (auto v = tamper_in_->value()) {
        debouncer_.reset(*v);
        snap_.tamper = *v;
        if (*v) log_->warn("tamper switch open at start");
      }
    } else {
      fail("tamper_switch", in.error());
    }
  }
  log_->info("{}: status LED {}, tamper switch {}, illuminator {} ({})", profile_file, snap_.has_led ? "on" : "none",
             snap_.has_tamper ? "on" : "none", snap_.has_illuminator ? "on" : "none", gpio->describe());
}

Appliance::~Appliance() { stop(); }

void Appliance::set_status(EdgeState state, bool hub_link) {
  std::lock_guard lock(mu_);
  const LedPattern p = led_pattern_for(state, hub_link, snap_.tamper);
  if (p == snap_.pattern) return;
  log_->info("status LED: {} -> {}", to_string(snap_.pattern), to_string(p));
  snap_.pattern = p;
  pattern_since_ = clock_.mono_now();
}

void Appliance::on_brightness(MonoTime now, double mean_luma) {
  std::lock_guard lock(mu_);
  if (!lamp_) return;
  const bool was = illuminator_.on();
  const bool on = illuminator_.update(now, mean_luma);
  if (on != was) log_->info("illuminator {} (scene brightness {:.0f})", on ? "on" : "off", mean_luma);
  lamp_wanted_ = on;
}

void Appliance::tick(MonoTime now, Duration wait) {
  std::vector<GpioEdge> edges;
  if (tamper_in_) {
    // Read outside the lock: this is where the thread waits.
    if (auto e = tamper_in_->read_edges(wait)) {
      edges = std::move(*e);
    } else {
      log_->warn("tamper switch: {}", e.error().message);
    }
    now = std::max(now, clock_.mono_now());
  }
  std::lock_guard lock(mu_);
  for (const auto& e : edges) debouncer_.feed(e);
  if (auto change = debouncer_.poll(now)) {
    const UtcTime at = clock_.utc_now() - (clock_.mono_now() - change->t);
    snap_.tamper = change->level;
    snap_.tamper_changed = at;
    if (change->level) {
      ++snap_.tamper_events;
      log_->warn("tamper: enclosure opened at {}", at.iso8601());
    } else {
      log_->info("tamper: enclosure closed at {}", at.iso8601());
    }
    // The pattern follows at the next set_status; tamper takes precedence at once.
    if (change->level && snap_.pattern != LedPattern::kFault && snap_.pattern != LedPattern::kOff) {
      snap_.pattern = LedPattern::kTamper;
      pattern_since_ = now;
    }
  }
  if (led_) {
    const bool level = led_level(snap_.pattern, now - pattern_since_);
    if (led_written_ != level) {
      if (auto st = led_->set(level); !st) log_->warn("status LED: {}", st.error().message);
      led_written_ = level;
    }
  }
  if (lamp_ && lamp_wanted_ && *lamp_wanted_ != lamp_written_) {
    if (auto st = lamp_->set(*lamp_wanted_); !st) log_->warn("illuminator: {}", st.error().message);
    lamp_written_ = *lamp_wanted_;
    snap_.illuminator_on = lamp_written_;
  }
}

void Appliance::start() {
  std::lock_guard lock(mu_);
  if (thread_.joinable() || (!led_ && !lamp_ && !tamper_in_)) return;
  stopping_ = false;
  thread_ = std::thread([this] { loop(); });
}

void Appliance::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (led_) (void)led_->set(false);
  if (lamp_) (void)lamp_->set(false);
}

void Appliance::loop() {
  constexpr Duration kTick = std::chrono::milliseconds(20);
  for (;;) {
    Duration wait = kTick;
    {
      std::unique_lock lock(mu_);
      if (stopping_) return;
      // Woken for the LED's next edge when it comes before the next tick; at once when an
      // edge fell due since the last tick wrote the line (the next edge from here would be
      // the one after it).
      if (led_) {
        const Duration since = clock_.mono_now() - pattern_since_;
        wait = led_written_ != led_level(snap_.pattern, since) ? Duration{0}
                                                               : std::clamp(led_next_change(snap_.pattern, since), Duration{0}, kTick);
      }
      // With a tamper input the wait happens inside read_edges (woken by an edge at once).
      if (!tamper_in_ && wake_.wait_for(lock, wait, [this] { return stopping_; })) return;
    }
    tick(clock_.mono_now(), wait);
  }
}

Appliance::Snapshot Appliance::snapshot() const {
  std::lock_guard lock(mu_);
  return snap_;
}

}  // namespace livemap::edge
