// Two kinds of time that never mix (STYLE.md rule 8).
//
//   UtcTime   an absolute instant: int64 nanoseconds since the Unix epoch, UTC. What records
//             carry (as ms on the wire) and what the database stores.
//   MonoTime  a point on the monotonic clock: only for durations, timeouts and pacing.
//
// Core logic takes `now` as a parameter; only runners read a Clock.
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace livemap {

using Duration = std::chrono::nanoseconds;

// A duration given in (fractional) seconds, as config files give them.
constexpr Duration from_seconds(double s) { return std::chrono::duration_cast<Duration>(std::chrono::duration<double>(s)); }

class UtcTime {
 public:
  constexpr UtcTime() = default;
  static constexpr UtcTime from_ns(int64_t ns) { return UtcTime(ns); }
  static constexpr UtcTime from_ms(int64_t ms) { return UtcTime(ms * 1'000'000); }
  constexpr int64_t ns() const { return ns_; }
  constexpr int64_t ms() const { return ns_ >= 0 ? ns_ / 1'000'000 : -((-ns_ + 999'999) / 1'000'000); }
  constexpr UtcTime operator+(Duration d) const { return UtcTime(ns_ + d.count()); }
  constexpr UtcTime operator-(Duration d) const { return UtcTime(ns_ - d.count()); }
  constexpr Duration operator-(UtcTime o) const { return Duration(ns_ - o.ns_); }
  constexpr auto operator<=>(const UtcTime&) const = default;

  // RFC 3339 with milliseconds, e.g. 2026-12-13T20:11:51.123Z.
  std::string iso8601() const;

 private:
  constexpr explicit UtcTime(int64_t ns) : ns_(ns) {}
  int64_t ns_ = 0;
};

using MonoTime = std::chrono::steady_clock::time_point;

class Clock {
 public:
  virtual ~Clock() = default;
  virtual UtcTime utc_now() const = 0;
  virtual MonoTime mono_now() const = 0;
};

class SystemClock final : public Clock {
 public:
  UtcTime utc_now() const override;
  MonoTime mono_now() const override { return std::chrono::steady_clock::now(); }
};

// A clock moved by hand, for tests. Both faces advance together.
class FakeClock final : public Clock {
 public:
  explicit FakeClock(UtcTime start = UtcTime::from_ms(1'700'000'000'000)) : utc_(start) {}
  UtcTime utc_now() const override { std::lock_guard lock(mu_); return utc_; }
  MonoTime mono_now() const override { std::lock_guard lock(mu_); return mono_; }
  void advance(Duration d) {
    std::lock_guard lock(mu_);
    utc_ = utc_ + d;
    mono_ += d;
  }

 private:
  mutable std::mutex mu_;
  UtcTime utc_;
  MonoTime mono_{};
};

}  // namespace livemap
