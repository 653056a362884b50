// Validates every sample that arrives and passes accepted ones to the store and live state.
// Rejects are counted per reason and logged once per camera and reason; nothing a sender does
// can crash the hub.
#pragma once

#include <array>
#include <functional>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <utility>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/time.hpp"
#include "common/geometry/crs.hpp"
#include "common/records/ports.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/live/camera_registry.hpp"
#include "hub/live/live_map.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

enum class RejectReason : uint8_t {
  kUnknownCamera,
  kUnknownSegment,
  kMalformed,
  kClockSkew,
  kTooOld,
  kOutOfRange,
  kBadSequence,
  kStoreUnavailable,
  kImpersonation,  // a camera_id its sender may not speak as (another camera's partition)
  kTrackIdAge,     // a live object whose track id is past hub_privacy.max_track_id_age_s
  kCount_
};
const char* to_string(RejectReason r);

enum class RecordKind : uint8_t { kHealth, kObject, kSegment, kSky, kMovable, kInfo, kCount_ };
const char* to_string(RecordKind k);

struct IngestCounters {
  std::array<uint64_t, static_cast<std::size_t>(RecordKind::kCount_)> accepted{};
  std::array<uint64_t, static_cast<std::size_t>(RejectReason::kCount_)> rejected{};
  uint64_t accepted_total() const;
};

using Rejection = std::optional<std::pair<RejectReason, std::string>>;

// Pure validation against the hub's clock and limits; returns the reason and a message.
Rejection validate(const EdgeHealth& h, UtcTime now, const config::IngestConfig& cfg);
Rejection validate(const ObjectState& s, UtcTime now, const config::IngestConfig& cfg);
Rejection validate(const SegmentObservation& o, UtcTime now, const config::IngestConfig& cfg);
Rejection validate(const SkyObservation& o, UtcTime now, const config::IngestConfig& cfg);
Rejection validate(const MovableObjectEvent& e, UtcTime now, const config::IngestConfig& cfg);
Rejection validate(const CameraInfo& c, UtcTime now, const config::IngestConfig& cfg);

class Ingest final : public RecordSink {
 public:
  static constexpr uint64_t kMaxSeq = 9'223'372'036'854'775'807ULL;  // SQLite's largest integer
  static constexpr std::size_t kMaxLoggedKinds = 1024;               // (camera, reason) pairs logged once each
  // `graph` may be empty: segment ids are then not checked. `projection` places live objects.
  Ingest(config::IngestConfig cfg, CameraRegistry& registry, Store& store, LiveMap& live, const RoadGraph& graph,
         const geometry::SiteProjection& projection, const Clock& clock);

  void on_record(const EdgeHealth& r) override;
  void on_record(const ObjectState& r) override;
  void on_record(const SegmentObservation& r) override;
  void on_record(const SkyObservation& r) override;
  void on_record(const MovableObjectEvent& r) override;
  void on_record(const CameraInfo& r) override;
  void on_malformed(std::string_view topic, const SampleOrigin& origin, const Error& why) override;
  void on_impersonation(std::string_view topic, const SampleOrigin& origin, std::string_view sender_partition) override;

  IngestCounters counters() const;
  // Called with every stored SkyObservation (the cloud field); set before records flow.
  void set_sky_listener(std::function<void(const SkyObservation&)> listener) { sky_listener_ = std::move(listener); }
  // Every segment window accepted (stored and in the live map), as its clock correction left it.
  void set_segment_listener(std::function<void(const SegmentObservation&)> listener) { segment_listener_ = std::move(listener); }

 private:
  void reject(const std::string& camera, RejectReason reason, const std::string& message);
  bool admit(const std::string& camera_id, const char* topic, const Rejection& bad);
  // admit() for reliable records: a content rejection is also settled in the store (its seq
  // acknowledged, the refusal kept in rejected_record), since resending cannot fix it.
  bool admit_reliable(const std::string& camera_id, uint64_t seq, const char* topic, const Rejection& bad, UtcTime now);
  void count(RecordKind k);
  // What to subtract from the camera's times: its clock offset, where that is larger than
  // ingest.clock_correct_above_s; zero otherwise or while unknown.
  Duration correction_for(const std::string& camera_id) const;

  config::IngestConfig cfg_;
  CameraRegistry& registry_;
  Store& store_;
  LiveMap& live_;
  const RoadGraph& graph_;
  const geometry::SiteProjection& projection_;
  const Clock& clock_;
  log::Logger log_;
  std::function<void(const SkyObservation&)> sky_listener_;
  std::function<void(const SegmentObservation&)> segment_listener_;
  mutable std::mutex mu_;
  IngestCounters counters_;
  std::set<std::pair<std::string, RejectReason>> logged_;
};

}  // namespace livemap::hub
