#include "common/core/time.hpp"

#include <ctime>

#include <fmt/format.h>

namespace livemap {

std::string UtcTime::iso8601() const {
  const int64_t ms_total = ms();
  int64_t secs = ms_total / 1000;
  int64_t msec = ms_total % 1000;
  if (msec < 0) {
    msec += 1000;
    secs -= 1;
  }
  const std::time_t t = static_cast<std::time_t>(secs);
  std::tm tm{};
  gmtime_r(&t, &tm);
  return fmt::format("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z", tm.tm_year + 1900, tm.tm_mon + 1,
                     tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, msec);
}

UtcTime SystemClock::utc_now() const {
  const auto since_epoch = std::chrono::system_clock::now().time_since_epoch();
  return UtcTime::from_ns(std::chrono::duration_cast<std::chrono::nanoseconds>(since_epoch).count());
}

}  // namespace livemap
