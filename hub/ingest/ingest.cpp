#include "hub/ingest/ingest.hpp"

#include "common/geometry/polygon.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace livemap::hub {

const char* to_string(RejectReason r) {
  switch (r) {
    case RejectReason::kUnknownCamera: return "unknown_camera";
    case RejectReason::kUnknownSegment: return "unknown_segment";
    case RejectReason::kMalformed: return "malformed";
    case RejectReason::kClockSkew: return "clock_skew";
    case RejectReason::kTooOld: return "too_old";
    case RejectReason::kOutOfRange: return "out_of_range";
    case RejectReason::kBadSequence: return "bad_sequence";
    case RejectReason::kStoreUnavailable: return "store_unavailable";
    case RejectReason::kImpersonation: return "impersonation";
    case RejectReason::kTrackIdAge: return "track_id_age";
    case RejectReason::kCount_: break;
  }
  return "unknown";
}

const char* to_string(RecordKind k) {
  switch (k) {
    case RecordKind::kHealth: return "EdgeHealth";
    case RecordKind::kObject: return "ObjectState";
    case RecordKind::kSegment: return "SegmentObservation";
    case RecordKind::kSky: return "SkyObservation";
    case RecordKind::kMovable: return "MovableObjectEvent";
    case RecordKind::kInfo: return "CameraInfo";
    case RecordKind::kCount_: break;
  }
  return "unknown";
}

uint64_t IngestCounters::accepted_total() const {
  uint64_t n = 0;
  for (auto a : accepted) n += a;
  return n;
}

namespace {

Rejection out_of_range(std::string message) { return std::pair{RejectReason::kOutOfRange, std::move(message)}; }

// Not too far in the future (clock skew) and, for reliable records, not absurdly old.
Rejection check_time(UtcTime t, const char* what, UtcTime now, const config::IngestConfig& cfg, bool check_age) {
  if (t.ms() <= 0) return out_of_range(fmt::format("{} is not set", what));
  const double ahead_s = std::chrono::duration<double>(t - now).count();
  if (ahead_s > cfg.max_clock_skew_s) {
    return std::pair{RejectReason::kClockSkew, fmt::format("{} is {:.0f} s in the future ({})", what, ahead_s, t.iso8601())};
  }
  if (check_age && -ahead_s > cfg.max_record_age_s) {
    return std::pair{RejectReason::kTooOld, fmt::format("{} is {:.0f} s old ({}), more than ingest.max_record_age_s", what, -ahead_s, t.iso8601())};
  }
  return std::nullopt;
}

bool finite_in(double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; }

Rejection check_position(double x, double y, const config::IngestConfig& cfg, const char* what) {
  if (!std::isfinite(x) || !std::isfinite(y) || std::hypot(x, y) > cfg.max_distance_m) {
    return out_of_range(fmt::format("{} ({}, {}) is not within {} m of the site origin", what, x, y, cfg.max_distance_m));
  }
  return std::nullopt;
}

Rejection check_window(Duration window) {
  const double s = std::chrono::duration<double>(window).count();
  if (!(s >= 1 && s <= 3600)) return out_of_range(fmt::format("window of {} s is outside [1 s, 1 h]", s));
  return std::nullopt;
}

}  // namespace

Rejection validate(const EdgeHealth& h, UtcTime, const config::IngestConfig&) {
  // A heartbeat's time is not checked against the hub's clock: heartbeats are how the hub
  // measures the camera's clock offset, and a camera with a wrong clock must still be seen.
  if (h.t_sent.ms() <= 0) return out_of_range("heartbeat has no timestamp");
  if (!finite_in(h.fps, 0, 1000)) return out_of_range(fmt::format("fps {} is outside [0, 1000]", h.fps));
  if (h.temperature_c && !finite_in(*h.temperature_c, -80, 200)) {
    return out_of_range(fmt::format("temperature {} °C is implausible", *h.temperature_c));
  }
  if (h.drops_total > h.frames_total + h.drops_total / 2 + 1'000'000'000ULL) return out_of_range("drop counter is implausible");
  if (h.outbox_floor_seq > h.last_seq + 1) {
    return std::pair{RejectReason::kBadSequence,
                     fmt::format("outbox floor {} is beyond the last seq {} + 1", h.outbox_floor_seq, h.last_seq)};
  }
  return std::nullopt;
}

Rejection validate(const CameraInfo& c, UtcTime, const config::IngestConfig& cfg) {
  // Its time is not checked against the hub's clock: the geometry holds whatever the clock says.
  if (c.t_sent.ms() <= 0) return out_of_range("camera info has no timestamp");
  if (c.pose) {
    const Vec3& p = c.pose->position_in_site_m;
    if (auto bad = check_position(p.x, p.y, cfg, "camera position")) return bad;
    if (!finite_in(p.z, -1000, 10000)) return out_of_range(fmt::format("camera height {} m is implausible", p.z));
  }
  if (!finite_in(c.hfov_deg, 0, 360) || !finite_in(c.vfov_deg, 0, 360)) {
    return out_of_range(fmt::format("field of view {} x {} degrees is outside [0, 360]", c.hfov_deg, c.vfov_deg));
  }
  if (!finite_in(c.fps, 0, 1000)) return out_of_range(fmt::format("fps {} is outside [0, 1000]", c.fps));
  if (c.width_px <= 0 || c.height_px <= 0) return out_of_range(fmt::format("image size {}x{} is empty", c.width_px, c.height_px));
  for (const Vec2& v : c.coverage_in_site_m) {
    if (auto bad = check_position(v.x, v.y, cfg, "coverage point")) return bad;
  }
  // A ring that encloses no area (collinear or repeated points) cannot say where the camera sees.
  std::vector<Eigen::Vector2d> ring;
  for (const Vec2& v : c.coverage_in_site_m) ring.emplace_back(v.x, v.y);
  if (!ring.empty() && std::fabs(geo::signed_area(ring)) < 0.01) return out_of_range("coverage ring encloses no area");
  return std::nullopt;
}

Rejection validate(const ObjectState& s, UtcTime now, const config::IngestConfig& cfg) {
  if (auto bad = check_time(s.t_capture, "capture time", now, cfg, false)) return bad;
  // A live sample is live: one captured long ago (by the camera's corrected clock) is not.
  const double age_s = std::chrono::duration<double>(now - s.t_capture).count();
  if (age_s > std::max(60.0, 10 * cfg.object_ttl_s)) {
    return std::pair{RejectReason::kTooOld, fmt::format("live object captured {:.0f} s ago ({})", age_s, s.t_capture.iso8601())};
  }
  if (auto bad = check_position(s.position_in_site_m.x, s.position_in_site_m.y, cfg, "position")) return bad;
  if (!finite_in(s.position_in_site_m.z, -1000, 10000)) return out_of_range(fmt::format("height {} m is implausible", s.position_in_site_m.z));
  if (!finite_in(std::hypot(s.velocity_in_site_mps.x, s.velocity_in_site_mps.y), 0, 100)) return out_of_range("speed above 100 m/s");
  if (!finite_in(s.heading_deg, 0, 360)) return out_of_range(fmt::format("heading {} is outside [0, 360]", s.heading_deg));
  for (double d : {s.length_m, s.width_m, s.height_m}) {
    if (!finite_in(d, 0, 50)) return out_of_range(fmt::format("dimension {} m is outside [0, 50]", d));
  }
  if (!finite_in(s.confidence, 0, 1)) return out_of_range(fmt::format("confidence {} is outside [0, 1]", s.confidence));
  return std::nullopt;
}

Rejection validate(const SegmentObservation& o, UtcTime now, const config::IngestConfig& cfg) {
  if (o.seq == 0) return std::pair{RejectReason::kBadSequence, std::string("seq 0 (sequence numbers start at 1)")};
  if (o.segment_id.empty()) return out_of_range("no segment id");
  if (auto bad = check_time(o.window_start, "window start", now, cfg, true)) return bad;
  if (auto bad = check_window(o.window)) return bad;
  if (!finite_in(o.flow_vph, 0, 20'000)) return out_of_range(fmt::format("flow {} veh/h is outside [0, 20000]", o.flow_vph));
  if (!finite_in(o.speed_mean_mps, 0, 100)) return out_of_range(fmt::format("speed {} m/s is outside [0, 100]", o.speed_mean_mps));
  if (!finite_in(o.speed_sd_mps, 0, 100)) return out_of_range(fmt::format("speed sd {} m/s is outside [0, 100]", o.speed_sd_mps));
  if (!finite_in(o.density_vpkm, 0, 1000)) return out_of_range(fmt::format("density {} veh/km is outside [0, 1000]", o.density_vpkm));
  if (!finite_in(o.occupancy, 0, 1)) return out_of_range(fmt::format("occupancy {} is outside [0, 1]", o.occupancy));
  // No object spends more than the window in it: a larger time would make the view the count
  // view by claim alone.
  const double most_s = std::chrono::duration<double>(o.window).count() * std::max<double>(o.samples, 1) + 1;
  if (!finite_in(o.time_spent_s, 0, most_s)) {
    return out_of_range(fmt::format("time spent {} s is outside [0, {:.0f}] ({} objects over the window)", o.time_spent_s, most_s, o.samples));
  }
  for (std::size_t c = 0; c < kObjectClassCount; ++c) {
    if (o.counts_by_class[c] > o.count) {
      return out_of_range(fmt::format("{} count {} exceeds the total {}", to_string(static_cast<ObjectClass>(c)), o.counts_by_class[c], o.count));
    }
  }
  return std::nullopt;
}

Rejection validate(const SkyObservation& o, UtcTime now, const config::IngestConfig& cfg) {
  if (o.seq == 0) return std::pair{RejectReason::kBadSequence, std::string("seq 0 (sequence numbers start at 1)")};
  if (auto bad = check_time(o.window_start, "window start", now, cfg, true)) return bad;
  if (auto bad = check_window(o.window)) return bad;
  if (!finite_in(o.cloud_fraction, 0, 1)) return out_of_range(fmt::format("cloud fraction {} is outside [0, 1]", o.cloud_fraction));
  if (!finite_in(o.cloud_base_m, 0, 20'000)) return out_of_range(fmt::format("cloud base {} m is outside [0, 20000]", o.cloud_base_m));
  if (!finite_in(std::hypot(o.cloud_velocity_mps.x, o.cloud_velocity_mps.y), 0, 150)) return out_of_range("cloud speed above 150 m/s");
  for (const auto& s : o.samples) {
    if (auto bad = check_position(s.position_in_site_m.x, s.position_in_site_m.y, cfg, "cloud sample")) return bad;
    if (!finite_in(s.density, 0, 1)) return out_of_range(fmt::format("cloud density {} is outside [0, 1]", s.density));
  }
  return std::nullopt;
}

Rejection validate(const MovableObjectEvent& e, UtcTime now, const config::IngestConfig& cfg) {
  if (e.seq == 0) return std::pair{RejectReason::kBadSequence, std::string("seq 0 (sequence numbers start at 1)")};
  if (auto bad = check_time(e.t_event, "event time", now, cfg, true)) return bad;
  if (e.t_first_seen > e.t_last_seen) return out_of_range("first seen after last seen");
  if (e.t_last_seen > e.t_event + std::chrono::seconds(1)) return out_of_range("last seen after the event");
  if (e.footprint_in_site_m.empty()) return out_of_range("empty footprint");
  for (const auto& p : e.footprint_in_site_m) {
    if (auto bad = check_position(p.x, p.y, cfg, "footprint point")) return bad;
  }
  return std::nullopt;
}

Ingest::Ingest(config::IngestConfig cfg, CameraRegistry& registry, Store& store, LiveMap& live, const RoadGraph& graph,
               const geometry::SiteProjection& projection, const Clock& clock)
    : cfg_(cfg), registry_(registry), store_(store), live_(live), graph_(graph), projection_(projection), clock_(clock),
      log_(log::component("hub.ingest")) {}

void Ingest::reject(const std::string& camera, RejectReason reason, const std::string& message) {
  bool first = false;
  {
    std::lock_guard lock(mu_);
    ++counters_.rejected[static_cast<std::size_t>(reason)];
    // Bounded: a peer inventing camera ids cannot grow the set (past the bound, one line per
    // reason for all further cameras).
    if (logged_.size() < kMaxLoggedKinds) {
      first = logged_.emplace(camera, reason).second;
    } else {
      first = logged_.emplace("(further cameras)", reason).second;
    }
  }
  if (first) {
    log_->warn("rejected a record from camera \"{}\" ({}): {}; further rejects of this kind are only counted", camera,
               to_string(reason), message);
  }
}

bool Ingest::admit(const std::string& camera_id, const char* topic, const Rejection& bad) {
  if (!registry_.is_registered(camera_id)) {
    reject(camera_id, RejectReason::kUnknownCamera, fmt::format("{} from a camera not in the hub's registry", topic));
    return false;
  }
  if (bad) {
    reject(camera_id, bad->first, fmt::format("{}: {}", topic, bad->second));
    return false;
  }
  return true;
}

bool Ingest::admit_reliable(const std::string& camera_id, uint64_t seq, const char* topic, const Rejection& bad, UtcTime now) {
  if (!admit(camera_id, topic, bad)) {
    // Unknown cameras are not acknowledged (the hub does not talk to them); a bad seq cannot be.
    // A record refused for its time is settled only when it is old by a clock the hub knows:
    // ahead of the hub (even after correction), or old before the camera's clock offset is
    // known, it stays unacknowledged at the edge and comes again, so a wrong clock loses nothing.
    const bool clock_doubt = bad && (bad->first == RejectReason::kClockSkew ||
                                     (bad->first == RejectReason::kTooOld && !registry_.clock_offset(camera_id)));
    if (bad && !clock_doubt && registry_.is_registered(camera_id) && seq > 0 && bad->first != RejectReason::kBadSequence) {
      if (auto st = store_.put(RejectedRecord{camera_id, seq, topic, to_string(bad->first), bad->second, now}); !st) {
        log_->warn("rejected {} seq {} of camera \"{}\" not settled: {}", topic, seq, camera_id, st.error().message);
      }
    }
    return false;
  }
  return true;
}

Duration Ingest::correction_for(const std::string& camera_id) const {
  const auto offset = registry_.clock_offset(camera_id);
  if (!offset || std::abs(std::chrono::duration<double>(*offset).count()) <= cfg_.clock_correct_above_s) return {};
  return *offset;
}

void Ingest::count(RecordKind k) {
  std::lock_guard lock(mu_);
  ++counters_.accepted[static_cast<std::size_t>(k)];
}

void Ingest::on_record(const EdgeHealth& r) {
  const UtcTime now = clock_.utc_now();
  if (!admit(r.camera_id, "EdgeHealth", validate(r, now, cfg_))) return;
  // The camera is seen, and its clock measured, even while the store cannot write.
  registry_.on_heartbeat(r, now, clock_.mono_now());
  if (auto st = store_.put(r, now); !st) {
    reject(r.camera_id, RejectReason::kStoreUnavailable, st.error().message);
    return;
  }
  count(RecordKind::kHealth);
}

void Ingest::on_record(const CameraInfo& r) {
  const UtcTime now = clock_.utc_now();
  if (!admit(r.camera_id, "CameraInfo", validate(r, now, cfg_))) return;
  registry_.on_info(r, now);
  live_.set_camera_coverage(r.camera_id, r.coverage_in_site_m);
  if (auto st = store_.put(r, now); !st) {
    reject(r.camera_id, RejectReason::kStoreUnavailable, st.error().message);
    return;
  }
  count(RecordKind::kInfo);
}

void Ingest::on_record(const ObjectState& in) {
  const UtcTime now = clock_.utc_now();
  ObjectState r = in;
  r.t_capture = r.t_capture - correction_for(r.camera_id);
  if (!admit(r.camera_id, "ObjectState", validate(r, now, cfg_))) return;
  auto ll = projection_.to_lonlat({r.position_in_site_m.x, r.position_in_site_m.y});
  if (!ll) {
    reject(r.camera_id, RejectReason::kOutOfRange, "ObjectState: " + ll.error().message);
    return;
  }
  switch (live_.on_object(r, ll->x(), ll->y(), now, clock_.mono_now())) {
    case LiveMap::Admission::kAccepted: break;
    case LiveMap::Admission::kCameraFull:
      reject(r.camera_id, RejectReason::kOutOfRange,
             fmt::format("ObjectState: the camera has {} live objects already (ingest.max_objects_per_camera)", cfg_.max_objects_per_camera));
      return;
    case LiveMap::Admission::kTrackIdRetired:
      reject(r.camera_id, RejectReason::kTrackIdAge,
             "ObjectState: its track id was seen longer than hub_privacy.max_track_id_age_s (the edge must give a tracked object a new "
             "random id before then; see privacy.max_track_id_age_s in its config)");
      return;
  }
  count(RecordKind::kObject);
}

void Ingest::on_record(const SegmentObservation& in) {
  const UtcTime now = clock_.utc_now();
  const Duration correction = correction_for(in.camera_id);
  SegmentObservation r = in;
  r.window_start = r.window_start - correction;
  Rejection bad = validate(r, now, cfg_);
  if (!bad && !graph_.empty() && !graph_.find(r.segment_id)) {
    bad = std::pair{RejectReason::kUnknownSegment, fmt::format("segment \"{}\" is not in the road graph", r.segment_id)};
  }
  if (!admit_reliable(r.camera_id, r.seq, "SegmentObservation", bad, now)) return;
  if (auto st = store_.put(r, Receipt(now, correction)); !st) {
    reject(r.camera_id, RejectReason::kStoreUnavailable, st.error().message);
    return;
  }
  live_.on_segment(r, now);
  if (segment_listener_) segment_listener_(r);
  count(RecordKind::kSegment);
}

void Ingest::on_record(const SkyObservation& in) {
  const UtcTime now = clock_.utc_now();
  const Duration correction = correction_for(in.camera_id);
  SkyObservation r = in;
  r.window_start = r.window_start - correction;
  if (!admit_reliable(r.camera_id, r.seq, "SkyObservation", validate(r, now, cfg_), now)) return;
  if (auto st = store_.put(r, Receipt(now, correction)); !st) {
    reject(r.camera_id, RejectReason::kStoreUnavailable, st.error().message);
    return;
  }
  if (sky_listener_) sky_listener_(r);
  count(RecordKind::kSky);
}

void Ingest::on_record(const MovableObjectEvent& in) {
  const UtcTime now = clock_.utc_now();
  const Duration correction = correction_for(in.camera_id);
  MovableObjectEvent r = in;
  r.t_event = r.t_event - correction;
  r.t_first_seen = r.t_first_seen - correction;
  r.t_last_seen = r.t_last_seen - correction;
  if (!admit_reliable(r.camera_id, r.seq, "MovableObjectEvent", validate(r, now, cfg_), now)) return;
  if (auto st = store_.put(r, Receipt(now, correction)); !st) {
    reject(r.camera_id, RejectReason::kStoreUnavailable, st.error().message);
    return;
  }
  count(RecordKind::kMovable);
}

void Ingest::on_malformed(std::string_view topic, const SampleOrigin& origin, const Error& why) {
  const UtcTime now = clock_.utc_now();
  const std::string camera = origin.camera_id.empty() ? std::string("(unreadable id)") : origin.camera_id;
  const Rejection bad = std::pair{RejectReason::kMalformed, why.message};
  // A reliable record that still names a registered camera and a seq is settled like any
  // content rejection: resending the same bytes cannot fix it, and an unsettled seq would
  // hold the camera's acknowledgement back for ever.
  if (origin.seq > 0 && origin.seq <= kMaxSeq && registry_.is_registered(origin.camera_id)) {
    (void)admit_reliable(camera, origin.seq, std::string(topic).c_str(), bad, now);
    return;
  }
  reject(camera, RejectReason::kMalformed, fmt::format("{}: {}", topic, why.message));
}

void Ingest::on_impersonation(std::string_view topic, const SampleOrigin& origin, std::string_view sender_partition) {
  // Counted and logged (once per claimed camera), never stored or settled: settling would let
  // one camera move another's acknowledgement.
  const std::string camera = origin.camera_id.empty() ? std::string("(unreadable id)") : origin.camera_id;
  reject(camera, RejectReason::kImpersonation,
         fmt::format("{} seq {} claims camera \"{}\" but was sent in partition \"{}\" (only \"cam/{}\" may speak as it)", topic,
                     origin.seq, camera, sender_partition, camera));
}

IngestCounters Ingest::counters() const {
  std::lock_guard lock(mu_);
  return counters_;
}

}  // namespace livemap::hub
