#include "common/core/signals.hpp"

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <ctime>

#include <pthread.h>

namespace livemap {
namespace {

sigset_t termination_set() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  return set;
}

}  // namespace

TerminationSignals::TerminationSignals() {
  const sigset_t set = termination_set();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

int TerminationSignals::wait() const {
  const sigset_t set = termination_set();
  int signo = 0;
  while (sigwait(&set, &signo) != 0) {
  }
  return signo;
}

std::optional<int> TerminationSignals::wait_for(Duration timeout) const {
  const sigset_t set = termination_set();
  const auto ns = std::max<int64_t>(0, timeout.count());
  const timespec ts{static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
  for (;;) {
    const int signo = sigtimedwait(&set, nullptr, &ts);
    if (signo > 0) return signo;
    if (errno == EAGAIN) return std::nullopt;
    // EINTR: another signal arrived; wait again (the timeout restarts: a shorter one is not needed here)
  }
}

}  // namespace livemap
