// Clean stop on SIGTERM/SIGINT without async-signal-unsafe handlers: the binary blocks the
// signals before it starts any thread (so every thread inherits the mask), starts its
// runner, then waits here synchronously and stops the runner when a signal arrives.
#pragma once

#include <optional>

#include "common/core/time.hpp"

namespace livemap {

class TerminationSignals {
 public:
  // Blocks SIGTERM, SIGINT and SIGHUP in the calling thread; call before creating threads.
  TerminationSignals();
  // Waits until one of them is delivered; returns its number.
  int wait() const;
  // Waits at most `timeout`; the signal's number, or nullopt when none came.
  std::optional<int> wait_for(Duration timeout) const;
};

}  // namespace livemap
