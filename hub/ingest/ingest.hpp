// Validates every sample that arrives and passes accepted ones to the store and live state.
// Rejects are counted per reason and logged once per camera and reason; nothing a sender does
// can crash the hub.
#pragma once

#include <array>
#include <atomic>
#include <mutex>
#include <set>
#include <string>
#include <utility>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/time.hpp"
#include "common/records/ports.hpp"
#include "hub/live/camera_registry.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

enum class RejectReason : uint8_t {
  kUnknownCamera,
  kMalformed,
  kClockSkew,
  kOutOfRange,
  kStoreUnavailable,
  kCount_
};
const char* to_string(RejectReason r);

struct IngestCounters {
  uint64_t accepted = 0;
  uint64_t received_other = 0;  // record kinds this hub version receives but does not store yet
  std::array<uint64_t, static_cast<std::size_t>(RejectReason::kCount_)> rejected{};
};

// Pure validation of a heartbeat against the hub's clock; returns the reason and a message.
std::optional<std::pair<RejectReason, std::string>> validate(const EdgeHealth& h, UtcTime now,
                                                             const config::IngestConfig& cfg);

class Ingest final : public RecordSink {
 public:
  Ingest(config::IngestConfig cfg, CameraRegistry& registry, Store& store, const Clock& clock);

  void on_record(const EdgeHealth& r) override;
  void on_record(const ObjectState& r) override;
  void on_record(const SegmentObservation& r) override;
  void on_record(const SkyObservation& r) override;
  void on_record(const MovableObjectEvent& r) override;
  void on_malformed(std::string_view topic, const Error& why) override;

  IngestCounters counters() const;

 private:
  void reject(const std::string& camera, RejectReason reason, const std::string& message);
  bool known(const std::string& camera_id, const char* topic);

  config::IngestConfig cfg_;
  CameraRegistry& registry_;
  Store& store_;
  const Clock& clock_;
  log::Logger log_;
  mutable std::mutex mu_;
  IngestCounters counters_;
  std::set<std::pair<std::string, RejectReason>> logged_;
};

}  // namespace livemap::hub
