#include "common/dds/adapters.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>

namespace livemap::dds {
namespace {

constexpr uint16_t kTemperatureUnknown = 0x8000;
constexpr int64_t kLatestMs = 7'258'118'400'000;  // 2200-01-01T00:00:00Z

// Collects the first conversion error so each adapter reads as a list of fields.
class Pack {
 public:
  template <class I>
  I fix(double v, double scale, const char* field) {
    if (!error_.empty()) return I{};
    if (!std::isfinite(v)) {
      error_ = fmt::format("{} is not finite", field);
      return I{};
    }
    const double s = std::round(v * scale);
    if (s < static_cast<double>(std::numeric_limits<I>::min()) ||
        s > static_cast<double>(std::numeric_limits<I>::max())) {
      error_ = fmt::format("{} = {} does not fit the wire range", field, v);
      return I{};
    }
    return static_cast<I>(s);
  }
  int64_t ms(UtcTime t) { return t.ms(); }
  template <std::size_t N>
  void id(const std::string& in, char (&out)[N], const char* field) {
    if (!error_.empty()) return;
    if (in.size() >= N) {
      error_ = fmt::format("{} \"{}\" is longer than {} characters", field, in, N - 1);
      return;
    }
    std::memcpy(out, in.data(), in.size());
    out[in.size()] = '\0';
  }
  void fail(std::string message) {
    if (error_.empty()) error_ = std::move(message);
  }
  Status status() const {
    if (error_.empty()) return ok();
    return make_error(ErrorCode::kOutOfRange, error_);
  }

 private:
  std::string error_;
};

// Reading from the wire: ids must be terminated and enum values known.
class Unpack {
 public:
  template <std::size_t N>
  std::string id(const char (&in)[N], const char* field) {
    const std::size_t len = strnlen(in, N);
    if (len == N) fail(fmt::format("{} is not terminated", field));
    return std::string(in, len);
  }
  template <class E>
  E enumeration(int64_t v, std::size_t count, const char* field) {
    if (v < 0 || static_cast<std::size_t>(v) >= count) {
      fail(fmt::format("{} has the unknown value {}", field, v));
      return E{};
    }
    return static_cast<E>(v);
  }
  void version(uint16_t v) {
    if (v == 0) fail("schema_version is 0");
  }
  // Milliseconds since the epoch, from 1970 to 2200: later times overflow the nanosecond clock.
  UtcTime time(int64_t ms, const char* field) {
    if (ms < 0 || ms > kLatestMs) {
      fail(fmt::format("{} {} ms is outside 1970-2200", field, ms));
      return {};
    }
    return UtcTime::from_ms(ms);
  }
  // Sequence numbers are stored as SQLite integers: below 2^63.
  uint64_t seq(uint64_t v, const char* field) {
    if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) fail(fmt::format("{} {} is beyond 2^63 - 1", field, v));
    return v;
  }
  void fail(std::string message) {
    if (error_.empty()) error_ = std::move(message);
  }
  template <class T>
  Result<T> done(T value) {
    if (!error_.empty()) return make_error(ErrorCode::kInvalidArgument, error_);
    return value;
  }

 private:
  std::string error_;
};

constexpr std::size_t kEdgeStateCount = 6;

// An enum field as the integer that arrived: loading an out-of-range value through the enum
// type itself would be undefined behaviour.
template <class E>
int64_t raw(const E& field) {
  static_assert(sizeof(E) == sizeof(int32_t));
  int32_t v = 0;
  std::memcpy(&v, &field, sizeof v);
  return v;
}

// A wire boolean as the byte that arrived: any non-zero byte is true (reading a byte other
// than 0 or 1 through bool would be undefined behaviour).
bool flag(const bool& field) {
  uint8_t v = 0;
  std::memcpy(&v, &field, 1);
  return v != 0;
}

}  // namespace

Status to_wire(const ObjectState& in, livemap_wire_ObjectState& out) {
  Pack p;
  out = {};
  p.id(in.camera_id, out.camera_id, "camera_id");
  out.track_id = in.track_id;
  out.schema_version = kRecordSchemaVersion;
  out.t_capture_ms = p.ms(in.t_capture);
  out.object_class = static_cast<livemap_wire_ObjectClass>(in.object_class);
  out.x_mm = p.fix<int32_t>(in.position_in_site_m.x, 1000, "position.x");
  out.y_mm = p.fix<int32_t>(in.position_in_site_m.y, 1000, "position.y");
  out.z_mm = p.fix<int32_t>(in.position_in_site_m.z, 1000, "position.z");
  out.vx_cmps = p.fix<int16_t>(in.velocity_in_site_mps.x, 100, "velocity.x");
  out.vy_cmps = p.fix<int16_t>(in.velocity_in_site_mps.y, 100, "velocity.y");
  const double heading = std::fmod(std::fmod(in.heading_deg, 360.0) + 360.0, 360.0);
  out.heading_cdeg = static_cast<uint16_t>(p.fix<uint16_t>(heading, 100, "heading") % 36000);
  out.length_cm = p.fix<uint16_t>(in.length_m, 100, "length");
  out.width_cm = p.fix<uint16_t>(in.width_m, 100, "width");
  out.height_cm = p.fix<uint16_t>(in.height_m, 100, "height");
  out.confidence_pct = p.fix<uint8_t>(std::clamp(in.confidence, 0.0, 1.0), 100, "confidence");
  p.id(in.segment_id, out.segment_id, "segment_id");
  if (in.position_sd) {
    const ErrorEllipse& e = *in.position_sd;
    if (!(e.sd_major_m >= e.sd_minor_m && e.sd_minor_m >= 0)) p.fail("position_sd: the minor axis is longer than the major");
    // At least 1 cm: 0 on the wire means "not known". Past 655 m a fix says nothing anyway.
    constexpr double kMaxSd = 655.35;
    out.pos_sd_major_cm = p.fix<uint16_t>(std::clamp(e.sd_major_m, 0.01, kMaxSd), 100, "position_sd.major");
    out.pos_sd_minor_cm = p.fix<uint16_t>(std::clamp(e.sd_minor_m, 0.01, kMaxSd), 100, "position_sd.minor");
    const double bearing = std::fmod(std::fmod(e.bearing_deg, 180.0) + 180.0, 180.0);
    out.pos_sd_bearing_cdeg = static_cast<uint16_t>(p.fix<uint16_t>(bearing, 100, "position_sd.bearing") % 18000);
  }
  if (!(in.fix_gap_s >= 0)) p.fail("fix_gap: negative or not a number");
  // At least 1 ms (0 on the wire is "detected throughout"); a gap past 65.5 s reads as 65.5 s.
  if (in.fix_gap_s > 0) out.fix_gap_ms = static_cast<uint16_t>(std::clamp(std::lround(in.fix_gap_s * 1000), 1L, 65535L));
  return p.status();
}

Result<ObjectState> from_wire(const livemap_wire_ObjectState& in) {
  Unpack u;
  ObjectState out;
  out.camera_id = u.id(in.camera_id, "camera_id");
  u.version(in.schema_version);
  out.track_id = in.track_id;
  out.t_capture = u.time(in.t_capture_ms, "t_capture_ms");
  out.object_class = u.enumeration<ObjectClass>(raw(in.object_class), kObjectClassCount, "object_class");
  out.position_in_site_m = {in.x_mm / 1000.0, in.y_mm / 1000.0, in.z_mm / 1000.0};
  out.velocity_in_site_mps = {in.vx_cmps / 100.0, in.vy_cmps / 100.0};
  if (in.heading_cdeg >= 36000) u.fail(fmt::format("heading {} cdeg is out of range", in.heading_cdeg));
  out.heading_deg = in.heading_cdeg / 100.0;
  out.length_m = in.length_cm / 100.0;
  out.width_m = in.width_cm / 100.0;
  out.height_m = in.height_cm / 100.0;
  if (in.confidence_pct > 100) u.fail(fmt::format("confidence {}% is above 100", in.confidence_pct));
  out.confidence = in.confidence_pct / 100.0;
  out.segment_id = u.id(in.segment_id, "segment_id");
  if (in.pos_sd_major_cm != 0 || in.pos_sd_minor_cm != 0) {
    if (in.pos_sd_minor_cm == 0 || in.pos_sd_minor_cm > in.pos_sd_major_cm)
      u.fail(fmt::format("position sd {} x {} cm: the minor axis is 0 or longer than the major", in.pos_sd_major_cm, in.pos_sd_minor_cm));
    if (in.pos_sd_bearing_cdeg >= 18000) u.fail(fmt::format("position sd bearing {} cdeg is out of range", in.pos_sd_bearing_cdeg));
    out.position_sd = ErrorEllipse{in.pos_sd_major_cm / 100.0, in.pos_sd_minor_cm / 100.0, in.pos_sd_bearing_cdeg / 100.0};
  }
  out.fix_gap_s = in.fix_gap_ms / 1000.0;
  return u.done(std::move(out));
}

Status to_wire(const SegmentObservation& in, livemap_wire_SegmentObservation& out) {
  Pack p;
  out = {};
  p.id(in.camera_id, out.camera_id, "camera_id");
  p.id(in.segment_id, out.segment_id, "segment_id");
  out.window_start_ms = p.ms(in.window_start);
  out.schema_version = kRecordSchemaVersion;
  out.seq = in.seq;
  out.window_ms = p.fix<uint32_t>(static_cast<double>(in.window.count()), 1e-6, "window");
  out.count = in.count;
  for (std::size_t i = 0; i < kObjectClassCount; ++i) out.counts_by_class[i] = in.counts_by_class[i];
  out.flow_vph_milli = p.fix<uint32_t>(in.flow_vph, 1000, "flow_vph");
  out.speed_mean_cmps = p.fix<uint16_t>(in.speed_mean_mps, 100, "speed_mean");
  out.speed_sd_cmps = p.fix<uint16_t>(in.speed_sd_mps, 100, "speed_sd");
  out.density_vpkm_milli = p.fix<uint32_t>(in.density_vpkm, 1000, "density_vpkm");
  out.occupancy_permille = p.fix<uint16_t>(in.occupancy, 1000, "occupancy");
  out.samples = in.samples;
  out.time_spent_ds = p.fix<uint32_t>(in.time_spent_s, 10, "time_spent");
  return p.status();
}

Result<SegmentObservation> from_wire(const livemap_wire_SegmentObservation& in) {
  Unpack u;
  SegmentObservation out;
  out.camera_id = u.id(in.camera_id, "camera_id");
  out.segment_id = u.id(in.segment_id, "segment_id");
  u.version(in.schema_version);
  out.window_start = u.time(in.window_start_ms, "window_start_ms");
  out.seq = u.seq(in.seq, "seq");
  out.window = std::chrono::milliseconds(in.window_ms);
  out.count = in.count;
  for (std::size_t i = 0; i < kObjectClassCount; ++i) out.counts_by_class[i] = in.counts_by_class[i];
  out.flow_vph = in.flow_vph_milli / 1000.0;
  out.speed_mean_mps = in.speed_mean_cmps / 100.0;
  out.speed_sd_mps = in.speed_sd_cmps / 100.0;
  out.density_vpkm = in.density_vpkm_milli / 1000.0;
  out.occupancy = in.occupancy_permille / 1000.0;
  out.samples = in.samples;
  out.time_spent_s = in.time_spent_ds / 10.0;
  return u.done(std::move(out));
}

Status to_wire(const SkyObservation& in, livemap_wire_SkyObservation& out, WireStorage& storage) {
  Pack p;
  out = {};
  p.id(in.camera_id, out.camera_id, "camera_id");
  out.window_start_ms = p.ms(in.window_start);
  out.schema_version = kRecordSchemaVersion;
  out.seq = in.seq;
  out.window_ms = p.fix<uint32_t>(static_cast<double>(in.window.count()), 1e-6, "window");
  out.cloud_fraction_permille = p.fix<uint16_t>(in.cloud_fraction, 1000, "cloud_fraction");
  out.cloud_base_m = p.fix<uint16_t>(in.cloud_base_m, 1, "cloud_base");
  out.cloud_vx_cmps = p.fix<int16_t>(in.cloud_velocity_mps.x, 100, "cloud_velocity.x");
  out.cloud_vy_cmps = p.fix<int16_t>(in.cloud_velocity_mps.y, 100, "cloud_velocity.y");
  if (in.samples.size() > 64) return make_error(ErrorCode::kOutOfRange, "more than 64 cloud samples");
  storage.clouds.resize(in.samples.size());
  for (std::size_t i = 0; i < in.samples.size(); ++i) {
    storage.clouds[i].x_dm = p.fix<int32_t>(in.samples[i].position_in_site_m.x, 10, "sample.x");
    storage.clouds[i].y_dm = p.fix<int32_t>(in.samples[i].position_in_site_m.y, 10, "sample.y");
    storage.clouds[i].density_permille = p.fix<uint16_t>(in.samples[i].density, 1000, "sample.density");
  }
  out.samples._maximum = out.samples._length = static_cast<uint32_t>(storage.clouds.size());
  out.samples._buffer = storage.clouds.data();
  out.samples._release = false;
  return p.status();
}

Result<SkyObservation> from_wire(const livemap_wire_SkyObservation& in) {
  Unpack u;
  SkyObservation out;
  out.camera_id = u.id(in.camera_id, "camera_id");
  u.version(in.schema_version);
  out.window_start = u.time(in.window_start_ms, "window_start_ms");
  out.seq = u.seq(in.seq, "seq");
  out.window = std::chrono::milliseconds(in.window_ms);
  out.cloud_fraction = in.cloud_fraction_permille / 1000.0;
  out.cloud_base_m = in.cloud_base_m;
  out.cloud_velocity_mps = {in.cloud_vx_cmps / 100.0, in.cloud_vy_cmps / 100.0};
  for (uint32_t i = 0; i < in.samples._length; ++i) {
    const auto& s = in.samples._buffer[i];
    out.samples.push_back({{s.x_dm / 10.0, s.y_dm / 10.0}, s.density_permille / 1000.0});
  }
  return u.done(std::move(out));
}

Status to_wire(const MovableObjectEvent& in, livemap_wire_MovableObjectEvent& out, WireStorage& storage) {
  Pack p;
  out = {};
  p.id(in.camera_id, out.camera_id, "camera_id");
  out.object_id = in.object_id;
  out.schema_version = kRecordSchemaVersion;
  out.seq = in.seq;
  out.kind = static_cast<livemap_wire_MovableEventKind>(in.kind);
  out.object_class = static_cast<livemap_wire_ObjectClass>(in.object_class);
  out.t_event_ms = p.ms(in.t_event);
  out.t_first_seen_ms = p.ms(in.t_first_seen);
  out.t_last_seen_ms = p.ms(in.t_last_seen);
  if (in.footprint_in_site_m.size() > 16) return make_error(ErrorCode::kOutOfRange, "more than 16 footprint points");
  storage.footprint.resize(in.footprint_in_site_m.size());
  for (std::size_t i = 0; i < in.footprint_in_site_m.size(); ++i) {
    storage.footprint[i].x_mm = p.fix<int32_t>(in.footprint_in_site_m[i].x, 1000, "footprint.x");
    storage.footprint[i].y_mm = p.fix<int32_t>(in.footprint_in_site_m[i].y, 1000, "footprint.y");
  }
  out.footprint._maximum = out.footprint._length = static_cast<uint32_t>(storage.footprint.size());
  out.footprint._buffer = storage.footprint.data();
  out.footprint._release = false;
  return p.status();
}

Result<MovableObjectEvent> from_wire(const livemap_wire_MovableObjectEvent& in) {
  Unpack u;
  MovableObjectEvent out;
  out.camera_id = u.id(in.camera_id, "camera_id");
  u.version(in.schema_version);
  out.object_id = in.object_id;
  out.seq = u.seq(in.seq, "seq");
  out.kind = u.enumeration<MovableEventKind>(raw(in.kind), 2, "kind");
  out.object_class = u.enumeration<ObjectClass>(raw(in.object_class), kObjectClassCount, "object_class");
  out.t_event = u.time(in.t_event_ms, "t_event_ms");
  out.t_first_seen = u.time(in.t_first_seen_ms, "t_first_seen_ms");
  out.t_last_seen = u.time(in.t_last_seen_ms, "t_last_seen_ms");
  for (uint32_t i = 0; i < in.footprint._length; ++i) {
    out.footprint_in_site_m.push_back({in.footprint._buffer[i].x_mm / 1000.0, in.footprint._buffer[i].y_mm / 1000.0});
  }
  return u.done(std::move(out));
}

Status to_wire(const EdgeHealth& in, livemap_wire_EdgeHealth& out) {
  Pack p;
  out = {};
  p.id(in.camera_id, out.camera_id, "camera_id");
  out.schema_version = kRecordSchemaVersion;
  out.t_sent_ms = p.ms(in.t_sent);
  out.state = static_cast<livemap_wire_EdgeState>(in.state);
  out.fps_milli = p.fix<uint32_t>(in.fps, 1000, "fps");
  out.frames_total = in.frames_total;
  out.drops_total = in.drops_total;
  out.uptime_s = in.uptime_s;
  out.temperature_dc = in.temperature_c ? p.fix<int16_t>(*in.temperature_c, 10, "temperature")
                                        : static_cast<int16_t>(kTemperatureUnknown);
  out.tamper = in.tamper;
  out.outbox_depth = in.outbox_depth;
  out.source_reconnects = in.source_reconnects;
  out.last_seq = in.last_seq;
  p.id(in.software_version, out.software_version, "software_version");
  p.id(in.board, out.board, "board");
  out.outbox_floor_seq = in.outbox_floor_seq;
  out.tamper_changed_ms = in.tamper_changed ? p.ms(*in.tamper_changed) : 0;
  out.tamper_events = in.tamper_events;
  out.illuminator_on = in.illuminator_on;
  out.hub_outages = in.hub_outages;
  out.last_outage_s = in.last_outage_s;
  out.clock_sync = static_cast<uint8_t>(in.clock_sync);
  out.clock_max_error_ms = in.clock_max_error_ms;
  return p.status();
}

Result<EdgeHealth> from_wire(const livemap_wire_EdgeHealth& in) {
  Unpack u;
  EdgeHealth out;
  out.camera_id = u.id(in.camera_id, "camera_id");
  u.version(in.schema_version);
  out.t_sent = u.time(in.t_sent_ms, "t_sent_ms");
  out.state = u.enumeration<EdgeState>(raw(in.state), kEdgeStateCount, "state");
  out.fps = in.fps_milli / 1000.0;
  out.frames_total = in.frames_total;
  out.drops_total = in.drops_total;
  out.uptime_s = in.uptime_s;
  if (static_cast<uint16_t>(in.temperature_dc) != kTemperatureUnknown) out.temperature_c = in.temperature_dc / 10.0;
  out.tamper = flag(in.tamper);
  out.outbox_depth = in.outbox_depth;
  out.source_reconnects = in.source_reconnects;
  out.last_seq = u.seq(in.last_seq, "last_seq");
  out.software_version = u.id(in.software_version, "software_version");
  out.board = u.id(in.board, "board");
  out.outbox_floor_seq = u.seq(in.outbox_floor_seq, "outbox_floor_seq");
  if (in.tamper_changed_ms != 0) out.tamper_changed = u.time(in.tamper_changed_ms, "tamper_changed_ms");
  out.tamper_events = in.tamper_events;
  out.illuminator_on = flag(in.illuminator_on);
  out.hub_outages = in.hub_outages;
  out.last_outage_s = in.last_outage_s;
  out.clock_sync = u.enumeration<ClockSync>(in.clock_sync, 3, "clock_sync");
  out.clock_max_error_ms = in.clock_max_error_ms;
  return u.done(std::move(out));
}

Status to_wire(const CameraInfo& in, livemap_wire_CameraInfo& out, WireStorage& storage) {
  Pack p;
  out = {};
  p.id(in.camera_id, out.camera_id, "camera_id");
  out.schema_version = kRecordSchemaVersion;
  out.t_sent_ms = p.ms(in.t_sent);
  out.has_pose = in.pose.has_value();
  if (in.pose) {
    const CameraPose& c = *in.pose;
    out.x_mm = p.fix<int32_t>(c.position_in_site_m.x, 1000, "pose.x");
    out.y_mm = p.fix<int32_t>(c.position_in_site_m.y, 1000, "pose.y");
    out.z_mm = p.fix<int32_t>(c.position_in_site_m.z, 1000, "pose.z");
    const double yaw = std::fmod(std::fmod(c.yaw_deg, 360.0) + 360.0, 360.0);
    out.yaw_cdeg = static_cast<uint16_t>(p.fix<uint16_t>(yaw, 100, "pose.yaw") % 36000);
    if (!(std::fabs(c.pitch_deg) <= 90)) p.fail(fmt::format("pose.pitch {} is outside -90..90 degrees", c.pitch_deg));
    if (!(std::fabs(c.roll_deg) <= 180)) p.fail(fmt::format("pose.roll {} is outside -180..180 degrees", c.roll_deg));
    out.pitch_cdeg = p.fix<int16_t>(c.pitch_deg, 100, "pose.pitch");
    out.roll_cdeg = p.fix<int16_t>(c.roll_deg, 100, "pose.roll");
  }
  if (!(in.hfov_deg >= 0 && in.hfov_deg < 360 && in.vfov_deg >= 0 && in.vfov_deg < 360)) {
    p.fail(fmt::format("field of view {} x {} degrees is outside 0..360", in.hfov_deg, in.vfov_deg));
  }
  out.hfov_cdeg = p.fix<uint16_t>(in.hfov_deg, 100, "hfov");
  out.vfov_cdeg = p.fix<uint16_t>(in.vfov_deg, 100, "vfov");
  out.width_px = p.fix<uint16_t>(in.width_px, 1, "width_px");
  out.height_px = p.fix<uint16_t>(in.height_px, 1, "height_px");
  out.fps_milli = p.fix<uint32_t>(in.fps, 1000, "fps");
  out.geometry_hash = in.geometry_hash;
  out.coverage_area_m2 = p.fix<uint32_t>(in.coverage_area_m2, 1, "coverage_area");
  const std::size_t n = in.coverage_in_site_m.size();
  if (n > kCameraCoverageMaxPoints) return make_error(ErrorCode::kOutOfRange, fmt::format("coverage has {} points, more than {}", n, kCameraCoverageMaxPoints));
  if (n == 1 || n == 2) return make_error(ErrorCode::kOutOfRange, fmt::format("coverage has {} points: a ring needs at least 3", n));
  storage.coverage.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    storage.coverage[i].x_mm = p.fix<int32_t>(in.coverage_in_site_m[i].x, 1000, "coverage.x");
    storage.coverage[i].y_mm = p.fix<int32_t>(in.coverage_in_site_m[i].y, 1000, "coverage.y");
  }
  out.coverage._maximum = out.coverage._length = static_cast<uint32_t>(n);
  out.coverage._buffer = storage.coverage.data();
  out.coverage._release = false;
  return p.status();
}

Result<CameraInfo> from_wire(const livemap_wire_CameraInfo& in) {
  Unpack u;
  CameraInfo out;
  out.camera_id = u.id(in.camera_id, "camera_id");
  u.version(in.schema_version);
  out.t_sent = u.time(in.t_sent_ms, "t_sent_ms");
  if (flag(in.has_pose)) {
    if (in.yaw_cdeg >= 36000) u.fail(fmt::format("yaw {} cdeg is out of range", in.yaw_cdeg));
    if (in.pitch_cdeg < -9000 || in.pitch_cdeg > 9000) u.fail(fmt::format("pitch {} cdeg is outside -9000..9000", in.pitch_cdeg));
    if (in.roll_cdeg < -18000 || in.roll_cdeg > 18000) u.fail(fmt::format("roll {} cdeg is outside -18000..18000", in.roll_cdeg));
    out.pose = CameraPose{.position_in_site_m = {in.x_mm / 1000.0, in.y_mm / 1000.0, in.z_mm / 1000.0},
                          .yaw_deg = in.yaw_cdeg / 100.0, .pitch_deg = in.pitch_cdeg / 100.0, .roll_deg = in.roll_cdeg / 100.0};
  }
  if (in.hfov_cdeg >= 36000 || in.vfov_cdeg >= 36000) u.fail(fmt::format("field of view {} x {} cdeg is out of range", in.hfov_cdeg, in.vfov_cdeg));
  out.hfov_deg = in.hfov_cdeg / 100.0;
  out.vfov_deg = in.vfov_cdeg / 100.0;
  out.width_px = in.width_px;
  out.height_px = in.height_px;
  out.fps = in.fps_milli / 1000.0;
  out.geometry_hash = in.geometry_hash;
  out.coverage_area_m2 = in.coverage_area_m2;
  if (in.coverage._length == 1 || in.coverage._length == 2) u.fail(fmt::format("coverage has {} points: a ring needs at least 3", in.coverage._length));
  for (uint32_t i = 0; i < in.coverage._length; ++i) {
    out.coverage_in_site_m.push_back({in.coverage._buffer[i].x_mm / 1000.0, in.coverage._buffer[i].y_mm / 1000.0});
  }
  return u.done(std::move(out));
}

Status to_wire(const HubAck& in, livemap_wire_HubAck& out) {
  Pack p;
  out = {};
  p.id(in.camera_id, out.camera_id, "camera_id");
  out.schema_version = kRecordSchemaVersion;
  out.acked_seq = in.acked_seq;
  out.t_ack_ms = p.ms(in.t_ack);
  p.id(in.hub_id, out.hub_id, "hub_id");
  return p.status();
}

Result<HubAck> from_wire(const livemap_wire_HubAck& in) {
  Unpack u;
  HubAck out;
  out.camera_id = u.id(in.camera_id, "camera_id");
  u.version(in.schema_version);
  out.acked_seq = u.seq(in.acked_seq, "acked_seq");
  out.t_ack = u.time(in.t_ack_ms, "t_ack_ms");
  out.hub_id = u.id(in.hub_id, "hub_id");
  return u.done(std::move(out));
}

}  // namespace livemap::dds
