// libgpiod 1.6 (the v1 API Debian 12 ships): chips opened by name, label, number or path
// (gpiod_chip_open_lookup), lines found by name, outputs and both-edge inputs requested with
// the active-low and bias flags.
#include "edge/appliance/gpio.hpp"

#include "common/core/features.hpp"
#include "common/core/log.hpp"

#if LIVEMAP_HAVE_LIBGPIOD
#include <gpiod.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <utility>

#include <fmt/format.h>
#endif

namespace livemap::edge {

#if LIVEMAP_HAVE_LIBGPIOD
namespace {

std::string errno_text() { return std::strerror(errno); }

struct ChipCloser {
  void operator()(gpiod_chip* c) const { gpiod_chip_close(c); }
};
using ChipPtr = std::unique_ptr<gpiod_chip, ChipCloser>;

// A requested line keeps its chip open: the line is released, then the chip closed.
struct Requested {
  ChipPtr chip;
  gpiod_line* line = nullptr;
  Requested(ChipPtr c, gpiod_line* l) : chip(std::move(c)), line(l) {}
  Requested(Requested&& o) noexcept : chip(std::move(o.chip)), line(std::exchange(o.line, nullptr)) {}
  Requested& operator=(Requested&&) = delete;
  ~Requested() {
    if (line) gpiod_line_release(line);
  }
};

struct Found {
  ChipPtr chip;
  gpiod_line* line = nullptr;
};

Result<Found> find_line(const config::GpioLineConfig& cfg) {
  Found f;
  f.chip.reset(gpiod_chip_open_lookup(cfg.chip.c_str()));
  if (!f.chip) return make_error(ErrorCode::kNotFound, fmt::format("chip '{}': no such GPIO chip ({})", cfg.chip, errno_text()));
  f.line = gpiod_chip_find_line(f.chip.get(), cfg.line.c_str());
  if (!f.line) {
    return make_error(ErrorCode::kNotFound, fmt::format("line '{}': not on chip '{}' ({})", cfg.line, gpiod_chip_name(f.chip.get()),
                                                        errno == ENOENT ? "no line of that name" : errno_text()));
  }
  return f;
}

class GpiodOutput final : public GpioOutput {
 public:
  explicit GpiodOutput(Requested r) : r_(std::move(r)) {}
  Status set(bool on) override {
    if (gpiod_line_set_value(r_.line, on ? 1 : 0) < 0) return make_error(ErrorCode::kIo, "setting GPIO line: " + errno_text());
    return ok();
  }

 private:
  Requested r_;
};

class GpiodInput final : public GpioInput {
 public:
  explicit GpiodInput(Requested r) : r_(std::move(r)) {}
  Result<bool> value() override {
    const int v = gpiod_line_get_value(r_.line);
    if (v < 0) return make_error(ErrorCode::kIo, "reading GPIO line: " + errno_text());
    return v == 1;
  }
  Result<std::vector<GpioEdge>> read_edges(Duration timeout) override {
    std::vector<GpioEdge> edges;
    const auto ns = std::max<int64_t>(0, timeout.count());
    timespec ts{static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
    for (;;) {
      const int rc = gpiod_line_event_wait(r_.line, &ts);
      if (rc < 0) return make_error(ErrorCode::kIo, "waiting for GPIO events: " + errno_text());
      if (rc == 0) return edges;
      gpiod_line_event ev{};
      if (gpiod_line_event_read(r_.line, &ev) < 0) return make_error(ErrorCode::kIo, "reading a GPIO event: " + errno_text());
      // The kernel stamps line events on CLOCK_MONOTONIC (since Linux 5.7), the clock
      // steady_clock reads on Linux.
      const auto t = MonoTime(std::chrono::seconds(ev.ts.tv_sec) + std::chrono::nanoseconds(ev.ts.tv_nsec));
      edges.push_back({t, ev.event_type == GPIOD_LINE_EVENT_RISING_EDGE});
      ts = {0, 0};  // drain what is queued, without waiting again
    }
  }

 private:
  Requested r_;
};

class GpiodProvider final : public GpioProvider {
 public:
  explicit GpiodProvider(std::string consumer) : consumer_(std::move(consumer)) {}
  Result<std::unique_ptr<GpioOutput>> output(const config::GpioLineConfig& cfg, bool initial) override {
    auto f = find_line(cfg);
    if (!f) return std::move(f).error();
    gpiod_line* line = f->line;
    gpiod_line_request_config req{consumer_.c_str(), GPIOD_LINE_REQUEST_DIRECTION_OUTPUT,
                                  cfg.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0};
    if (gpiod_line_request(line, &req, initial ? 1 : 0) < 0) {
      return make_error(ErrorCode::kUnavailable, fmt::format("line '{}': cannot be requested as an output ({})", cfg.line, errno_text()));
    }
    return std::unique_ptr<GpioOutput>(std::make_unique<GpiodOutput>(Requested(std::move(f->chip), line)));
  }
  Result<std::unique_ptr<GpioInput>> input(const config::GpioLineConfig& cfg, bool pull_up) override {
    auto f = find_line(cfg);
    if (!f) return std::move(f).error();
    gpiod_line* line = f->line;
    int flags = cfg.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
    if (pull_up) flags |= GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP;
    if (gpiod_line_request_both_edges_events_flags(line, consumer_.c_str(), flags) < 0) {
      // Some chips refuse bias settings; the switch then needs its external pull-up.
      const std::string refused = errno_text();
      if (!pull_up || gpiod_line_request_both_edges_events_flags(line, consumer_.c_str(), flags & ~GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP) < 0) {
        return make_error(ErrorCode::kUnavailable, fmt::format("line '{}': cannot be requested for edge events ({})", cfg.line, errno_text()));
      }
      log::component("edge.gpio")
          ->warn("line '{}' on chip '{}': the chip refuses the pull-up bias ({}); requested without it, the switch needs an external pull-up",
                 cfg.line, gpiod_chip_name(f->chip.get()), refused);
    }
    return std::unique_ptr<GpioInput>(std::make_unique<GpiodInput>(Requested(std::move(f->chip), line)));
  }
  std::string describe() const override { return "libgpiod " + std::string(gpiod_version_string()); }

 private:
  std::string consumer_;
};

}  // namespace

std::unique_ptr<GpioProvider> make_gpiod_provider(std::string consumer) { return std::make_unique<GpiodProvider>(std::move(consumer)); }
#else
std::unique_ptr<GpioProvider> make_gpiod_provider(std::string) { return nullptr; }
#endif

}  // namespace livemap::edge
