#include "common/core/service_notifier.hpp"

#include <cstring>
#include <string>

#include "common/core/features.hpp"
#include "common/core/log.hpp"

#if LIVEMAP_HAVE_LIBSYSTEMD
#include <systemd/sd-daemon.h>
#endif

namespace livemap {
namespace {

class SystemdNotifier final : public ServiceNotifier {
 public:
  SystemdNotifier() : log_(log::component("service")) {
#if LIVEMAP_HAVE_LIBSYSTEMD
    uint64_t usec = 0;
    if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) interval_ = std::chrono::microseconds(usec);
#endif
  }
  void ready(std::string_view status) override { send("READY=1\nSTATUS=" + std::string(status)); }
  void watchdog() override { send("WATCHDOG=1"); }
  void stopping() override { send("STOPPING=1\nSTATUS=stopping"); }
  void status(std::string_view text) override { send("STATUS=" + std::string(text)); }
  std::optional<Duration> watchdog_interval() const override { return interval_; }

 private:
  void send(const std::string& message) {
#if LIVEMAP_HAVE_LIBSYSTEMD
    const int rc = sd_notify(0, message.c_str());
    if (rc < 0) log_->warn("service manager notification failed: {}", std::strerror(-rc));
#else
    log_->debug("no libsystemd in this build: not sent: {}", message);
#endif
  }
  log::Logger log_;
  std::optional<Duration> interval_;
};

}  // namespace

std::unique_ptr<ServiceNotifier> make_service_notifier() { return std::make_unique<SystemdNotifier>(); }

}  // namespace livemap
