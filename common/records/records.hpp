// Domain value types of the records that travel between edge and hub. Perception, tracking,
// storage and inference use these; only common/dds knows the wire types.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/core/time.hpp"

namespace livemap {

inline constexpr uint16_t kRecordSchemaVersion = 1;

enum class ObjectClass : uint8_t { kUnknown, kPerson, kBicycle, kCar, kMotorcycle, kBus, kTruck };
inline constexpr std::size_t kObjectClassCount = 7;
const char* to_string(ObjectClass c);

// The edge's clock as its kernel sees it (adjtimex): whether NTP/timesyncd keeps it in step.
enum class ClockSync : uint8_t { kUnknown, kUnsynchronised, kSynchronised };
const char* to_string(ClockSync s);
std::optional<ClockSync> clock_sync_from_string(std::string_view s);

enum class EdgeState : uint8_t { kBooting, kRunning, kDegraded, kNoSource, kFault, kStopping };
const char* to_string(EdgeState s);
std::optional<EdgeState> edge_state_from_string(std::string_view s);

struct Vec2 {
  double x = 0, y = 0;
};
struct Vec3 {
  double x = 0, y = 0, z = 0;
};

// The 1-sigma ellipse of a ground position: standard deviations along its major axis and
// across it, and the major axis' bearing (degrees clockwise from north, 0..180).
struct ErrorEllipse {
  double sd_major_m = 0, sd_minor_m = 0, bearing_deg = 0;
};
// From and to the covariance [[xx, xy], [xy, yy]] of (east, north).
ErrorEllipse error_ellipse(double cxx, double cxy, double cyy);
std::array<double, 3> covariance(const ErrorEllipse& e);  // xx, xy, yy

struct ObjectState {
  std::string camera_id;
  uint64_t track_id = 0;
  UtcTime t_capture;
  ObjectClass object_class = ObjectClass::kUnknown;
  Vec3 position_in_site_m;
  Vec2 velocity_in_site_mps;
  double heading_deg = 0;  // clockwise from north
  double length_m = 0, width_m = 0, height_m = 0;
  double confidence = 0;   // 0..1
  std::string segment_id;
  std::optional<ErrorEllipse> position_sd;  // nullopt: not sent (an edge from before the field)
  // The track went undetected for this long since its previous sample, and the edge's tracker
  // kept its id across the gap (it found it again); 0: detected throughout, or an edge from
  // before the field. The hub weighs such an identity afresh (fusion.reassociate_gap_s).
  double fix_gap_s = 0;
};

struct SegmentObservation {
  std::string camera_id;
  std::string segment_id;
  UtcTime window_start;
  uint64_t seq = 0;
  Duration window{};
  uint32_t count = 0;
  std::array<uint32_t, kObjectClassCount> counts_by_class{};
  double flow_vph = 0;
  double speed_mean_mps = 0;
  double speed_sd_mps = 0;
  double density_vpkm = 0;
  double occupancy = 0;  // 0..1
  uint16_t samples = 0;
  // Object-seconds in the segment as this camera tracked them (summed over objects); 0: not
  // sent (an edge from before the field). Over samples: how long it follows each object.
  double time_spent_s = 0;
};

struct CloudSample {
  Vec2 position_in_site_m;
  double density = 0;  // 0..1
};

struct SkyObservation {
  std::string camera_id;
  UtcTime window_start;
  uint64_t seq = 0;
  Duration window{};
  double cloud_fraction = 0;
  double cloud_base_m = 0;
  Vec2 cloud_velocity_mps;
  std::vector<CloudSample> samples;
};

enum class MovableEventKind : uint8_t { kAppeared, kRemoved };

struct MovableObjectEvent {
  std::string camera_id;
  uint64_t object_id = 0;
  uint64_t seq = 0;
  MovableEventKind kind = MovableEventKind::kAppeared;
  ObjectClass object_class = ObjectClass::kUnknown;
  UtcTime t_event, t_first_seen, t_last_seen;
  std::vector<Vec2> footprint_in_site_m;
};

struct EdgeHealth {
  std::string camera_id;
  UtcTime t_sent;
  EdgeState state = EdgeState::kBooting;
  double fps = 0;
  uint64_t frames_total = 0;
  uint64_t drops_total = 0;
  uint64_t uptime_s = 0;
  std::optional<double> temperature_c;
  bool tamper = false;
  uint32_t outbox_depth = 0;
  uint32_t source_reconnects = 0;
  uint64_t last_seq = 0;
  std::string software_version;
  std::string board;
  // Lowest seq the edge's outbox can still send (everything lower is acknowledged or was
  // dropped by the outbox's bounds); 0: the edge keeps no outbox.
  uint64_t outbox_floor_seq = 0;
  // The unit on its pole (edge/appliance).
  std::optional<UtcTime> tamper_changed;  // last accepted change of the tamper switch
  uint32_t tamper_events = 0;             // enclosure openings since the process started
  bool illuminator_on = false;
  uint32_t hub_outages = 0;               // hub link losses since start, counted when the link returns
  uint32_t last_outage_s = 0;             // how long the last one lasted
  ClockSync clock_sync = ClockSync::kUnknown;
  uint32_t clock_max_error_ms = 0;        // the kernel's maximum error estimate; 0: unknown
};

// The camera's pose in the site frame, as angles a person can read.
struct CameraPose {
  Vec3 position_in_site_m;  // optical centre
  double yaw_deg = 0;       // bearing of the optical axis, clockwise from north, 0..360
  double pitch_deg = 0;     // elevation of the optical axis; negative: looking down
  double roll_deg = 0;      // about the axis; positive: clockwise seen from behind the camera
};

// The camera's geometry (wire: CameraInfo): sent at start and whenever it changes.
struct CameraInfo {
  std::string camera_id;
  UtcTime t_sent;
  std::optional<CameraPose> pose;  // nullopt: calibrated by a ground homography only
  double hfov_deg = 0, vfov_deg = 0;
  int width_px = 0, height_px = 0;
  double fps = 0;
  uint64_t geometry_hash = 0;
  double coverage_area_m2 = 0;
  // Outer ring of the ground the camera sees, counter-clockwise, without the closing point;
  // empty: not known.
  std::vector<Vec2> coverage_in_site_m;
};

struct HubAck {
  std::string camera_id;
  uint64_t acked_seq = 0;
  UtcTime t_ack;
  std::string hub_id;
};

}  // namespace livemap
