// What the hub knows of each registered camera right now: its registry entry and its latest
// heartbeat. Written by ingest, read by the HTTP API. `online` is decided from the monotonic
// time of the last heartbeat, so wall-clock steps do not flip cameras on or off.
#pragma once

#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "common/config/livemap_config.hpp"
#include "common/core/time.hpp"
#include "common/records/records.hpp"

namespace livemap::hub {

struct CameraView {
  config::RegisteredCamera camera;
  std::optional<EdgeHealth> health;
  std::optional<UtcTime> t_last_heartbeat;  // when the hub received it
  bool online = false;
};

class CameraRegistry {
 public:
  CameraRegistry(std::vector<config::RegisteredCamera> cameras, Duration offline_after);

  bool is_registered(const std::string& id) const;
  // Records a heartbeat received at (utc, mono). Unregistered ids are ignored.
  void on_heartbeat(const EdgeHealth& h, UtcTime received, MonoTime received_mono);
  // Restores the last known status after a restart; such cameras stay offline until they
  // send a new heartbeat.
  void restore(const EdgeHealth& h, UtcTime received);
  std::vector<CameraView> snapshot(MonoTime now) const;

 private:
  struct Entry {
    config::RegisteredCamera camera;
    std::optional<EdgeHealth> health;
    std::optional<UtcTime> received;
    std::optional<MonoTime> received_mono;
  };
  Duration offline_after_;
  mutable std::mutex mu_;
  std::map<std::string, Entry> entries_;
};

}  // namespace livemap::hub
