#include "hub/ingest/ingest.hpp"

#include <cmath>

#include <fmt/format.h>

namespace livemap::hub {

const char* to_string(RejectReason r) {
  switch (r) {
    case RejectReason::kUnknownCamera: return "unknown_camera";
    case RejectReason::kMalformed: return "malformed";
    case RejectReason::kClockSkew: return "clock_skew";
    case RejectReason::kOutOfRange: return "out_of_range";
    case RejectReason::kStoreUnavailable: return "store_unavailable";
    case RejectReason::kCount_: break;
  }
  return "unknown";
}

std::optional<std::pair<RejectReason, std::string>> validate(const EdgeHealth& h, UtcTime now,
                                                             const config::IngestConfig& cfg) {
  const double ahead_s = std::chrono::duration<double>(h.t_sent - now).count();
  if (ahead_s > cfg.max_clock_skew_s) {
    return std::pair{RejectReason::kClockSkew,
                     fmt::format("heartbeat stamped {:.0f} s in the future ({})", ahead_s, h.t_sent.iso8601())};
  }
  if (h.t_sent.ms() <= 0) return std::pair{RejectReason::kOutOfRange, std::string("heartbeat has no timestamp")};
  if (!std::isfinite(h.fps) || h.fps < 0 || h.fps > 1000) {
    return std::pair{RejectReason::kOutOfRange, fmt::format("fps {} is outside [0, 1000]", h.fps)};
  }
  if (h.temperature_c && (*h.temperature_c < -80 || *h.temperature_c > 200)) {
    return std::pair{RejectReason::kOutOfRange, fmt::format("temperature {} °C is implausible", *h.temperature_c)};
  }
  if (h.drops_total > h.frames_total + h.drops_total / 2 + 1'000'000'000ULL) {
    return std::pair{RejectReason::kOutOfRange, std::string("drop counter is implausible")};
  }
  return std::nullopt;
}

Ingest::Ingest(config::IngestConfig cfg, CameraRegistry& registry, Store& store, const Clock& clock)
    : cfg_(cfg), registry_(registry), store_(store), clock_(clock), log_(log::component("hub.ingest")) {}

void Ingest::reject(const std::string& camera, RejectReason reason, const std::string& message) {
  bool first = false;
  {
    std::lock_guard lock(mu_);
    ++counters_.rejected[static_cast<std::size_t>(reason)];
    first = logged_.emplace(camera, reason).second;
  }
  if (first) {
    log_->warn("rejected a record from camera \"{}\" ({}): {}; further rejects of this kind are only counted", camera,
               to_string(reason), message);
  }
}

bool Ingest::known(const std::string& camera_id, const char* topic) {
  if (registry_.is_registered(camera_id)) return true;
  reject(camera_id, RejectReason::kUnknownCamera, fmt::format("{} from a camera not in the hub's registry", topic));
  return false;
}

void Ingest::on_record(const EdgeHealth& r) {
  if (!known(r.camera_id, "EdgeHealth")) return;
  const UtcTime now = clock_.utc_now();
  if (auto bad = validate(r, now, cfg_)) {
    reject(r.camera_id, bad->first, bad->second);
    return;
  }
  if (auto st = store_.put(r, now); !st) {
    reject(r.camera_id, RejectReason::kStoreUnavailable, st.error().message);
    return;
  }
  registry_.on_heartbeat(r, now, clock_.mono_now());
  std::lock_guard lock(mu_);
  ++counters_.accepted;
}

// The link, storage and API for these records arrive with the hub issue; until then they are
// checked against the registry and counted.
void Ingest::on_record(const ObjectState& r) {
  if (!known(r.camera_id, "ObjectState")) return;
  std::lock_guard lock(mu_);
  ++counters_.received_other;
}
void Ingest::on_record(const SegmentObservation& r) {
  if (!known(r.camera_id, "SegmentObservation")) return;
  std::lock_guard lock(mu_);
  ++counters_.received_other;
}
void Ingest::on_record(const SkyObservation& r) {
  if (!known(r.camera_id, "SkyObservation")) return;
  std::lock_guard lock(mu_);
  ++counters_.received_other;
}
void Ingest::on_record(const MovableObjectEvent& r) {
  if (!known(r.camera_id, "MovableObjectEvent")) return;
  std::lock_guard lock(mu_);
  ++counters_.received_other;
}

void Ingest::on_malformed(std::string_view topic, const Error& why) {
  reject(std::string(topic), RejectReason::kMalformed, why.message);
}

IngestCounters Ingest::counters() const {
  std::lock_guard lock(mu_);
  return counters_;
}

}  // namespace livemap::hub
