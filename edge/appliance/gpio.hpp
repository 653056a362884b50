// GPIO lines behind an interface: libgpiod (v1 API) on a unit, FakeGpio in tests.
//
// Lines are named as a board profile names them (common/config: GpioLineConfig): a chip
// (gpiochip0, its label or a /dev path) and a line name as `gpioinfo` lists it. Values are
// logical: `active_low` is applied by the line, so true is always "on" / "switch open".
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"
#include "common/core/time.hpp"

namespace livemap::edge {

class GpioOutput {
 public:
  virtual ~GpioOutput() = default;
  virtual Status set(bool on) = 0;
};

// One edge of an input line: its logical level after the edge and when it happened on the
// monotonic clock (the kernel's event time with libgpiod).
struct GpioEdge {
  MonoTime t;
  bool level = false;
};

class GpioInput {
 public:
  virtual ~GpioInput() = default;
  virtual Result<bool> value() = 0;
  // The edges that arrived, waiting at most `timeout` for the first one.
  virtual Result<std::vector<GpioEdge>> read_edges(Duration timeout) = 0;
};

class GpioProvider {
 public:
  virtual ~GpioProvider() = default;
  // An output line, driven to `initial` at once.
  virtual Result<std::unique_ptr<GpioOutput>> output(const config::GpioLineConfig& line, bool initial) = 0;
  // An input line reporting both edges; `pull_up` asks for the pull-up bias (a switch to ground).
  virtual Result<std::unique_ptr<GpioInput>> input(const config::GpioLineConfig& line, bool pull_up) = 0;
  virtual std::string describe() const = 0;
};

// libgpiod's provider; null when this build has no libgpiod (features.hpp).
std::unique_ptr<GpioProvider> make_gpiod_provider(std::string consumer);

}  // namespace livemap::edge
