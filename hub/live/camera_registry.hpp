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

// The offset of an edge's clock from the hub's, estimated from heartbeats as NTP's clock
// filter does: each heartbeat gives offset + (one-way delay), a sample of t_sent - t_received
// that the delay can only make smaller, so the largest of the last kWindow samples is the best
// estimate. A step of the edge clock (backwards: every new sample well below the estimate)
// is taken once kStepConfirm samples in a row agree, so one late heartbeat moves nothing.
class ClockFilter {
 public:
  static constexpr std::size_t kWindow = 8;
  static constexpr std::size_t kStepConfirm = 3;
  static constexpr int64_t kStepMs = 2000;

  void add(int64_t sample_ms);
  std::optional<int64_t> offset_ms() const;
  uint64_t steps() const { return steps_; }

 private:
  std::vector<int64_t> samples_;  // newest last
  std::size_t below_ = 0;         // consecutive samples well below the estimate
  uint64_t steps_ = 0;
};

struct ClockView {
  std::optional<int64_t> offset_ms;  // edge minus hub; nullopt before the first heartbeat
  uint64_t steps = 0;                // steps of the edge clock seen
  bool fault = false;                // offset beyond the correction threshold, or the edge unsynchronised
};

struct CameraView {
  config::RegisteredCamera camera;
  std::optional<EdgeHealth> health;
  std::optional<UtcTime> t_last_heartbeat;  // when the hub received it
  bool online = false;
  ClockView clock;
  std::optional<CameraInfo> info;          // its geometry, as last sent
  std::optional<UtcTime> t_info_received;
};

class CameraRegistry {
 public:
  // A clock further off than `clock_fault_above` (or an edge reporting its clock
  // unsynchronised) shows a clock fault.
  CameraRegistry(std::vector<config::RegisteredCamera> cameras, Duration offline_after,
                 Duration clock_fault_above = std::chrono::seconds(2));

  bool is_registered(const std::string& id) const;
  // Records a heartbeat received at (utc, mono) and feeds its clock filter. Unregistered ids
  // are ignored. The newest by receipt wins: an edge clock stepping back changes nothing.
  void on_heartbeat(const EdgeHealth& h, UtcTime received, MonoTime received_mono);
  // The camera's estimated clock offset (edge minus hub); nullopt: unknown camera or no
  // heartbeat yet.
  std::optional<Duration> clock_offset(const std::string& id) const;
  // Restores the last known status after a restart; such cameras stay offline until they
  // send a new heartbeat.
  void restore(const EdgeHealth& h, UtcTime received);
  // Records the camera's geometry (the latest received wins; unregistered ids are ignored).
  void on_info(const CameraInfo& info, UtcTime received);
  // Restores the stored geometry after a restart, unless a newer one arrived already.
  void restore(const CameraInfo& info, UtcTime received);
  std::vector<CameraView> snapshot(MonoTime now) const;

 private:
  struct Entry {
    config::RegisteredCamera camera;
    std::optional<EdgeHealth> health;
    std::optional<UtcTime> received;
    std::optional<MonoTime> received_mono;
    ClockFilter clock;
    std::optional<CameraInfo> info;
    std::optional<UtcTime> info_received;
  };
  ClockView clock_view(const Entry& e) const;
  Duration offline_after_;
  Duration clock_fault_above_;
  mutable std::mutex mu_;
  std::map<std::string, Entry> entries_;
};

}  // namespace livemap::hub
