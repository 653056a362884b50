// Telling the service manager how the process is doing: systemd's notify protocol (READY,
// WATCHDOG, STOPPING, STATUS) behind an interface, so runners can be tested with a fake.
//
// The systemd implementation uses libsystemd's sd_notify, which sends one datagram to
// $NOTIFY_SOCKET; outside a Type=notify unit that variable is unset and every call is a
// no-op. The watchdog interval is $WATCHDOG_USEC (WatchdogSec=), read by sd_watchdog_enabled.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "common/core/time.hpp"

namespace livemap {

class ServiceNotifier {
 public:
  virtual ~ServiceNotifier() = default;
  // READY=1 with a status line: the service is up and doing its job.
  virtual void ready(std::string_view status) = 0;
  // WATCHDOG=1: the service is alive and doing its job (the caller decides that).
  virtual void watchdog() = 0;
  // STOPPING=1: shutdown has begun.
  virtual void stopping() = 0;
  // STATUS=...: a one-line state for `systemctl status`.
  virtual void status(std::string_view text) = 0;
  // The interval the service manager expects pings within; none: no watchdog.
  virtual std::optional<Duration> watchdog_interval() const = 0;
};

// The process's notifier: systemd's protocol when this build has libsystemd, otherwise one
// that only logs at debug level.
std::unique_ptr<ServiceNotifier> make_service_notifier();

}  // namespace livemap
