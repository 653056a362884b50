// The live state the map and the stream show: per road segment the latest observation of
// each camera (fused across cameras when they overlap in time), and the live anonymous
// objects, which expire when their tracks stop reporting. Written by ingest, read by the API
// and drained by the stream.
#pragma once

#include <array>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <variant>
#include <vector>

#include "common/core/time.hpp"
#include "common/records/records.hpp"
#include "hub/fusion/fusion.hpp"

namespace livemap::hub {

// A segment's current state, fused over the cameras that see it.
struct SegmentState {
  std::string segment_id;
  std::vector<std::string> cameras;  // that contributed
  std::string count_camera;          // whose window the count, flow, density and occupancy are (the best view)
  UtcTime window_start;              // of the newest contributing window
  Duration window{};
  UtcTime t_updated;                 // when the newest contribution arrived
  uint64_t count = 0;
  std::array<uint64_t, kObjectClassCount> counts_by_class{};
  double flow_vph = 0;
  double flow_sd_vph = 0;      // standard error (Poisson count over the window)
  double speed_mps = 0;
  double speed_sd_mps = 0;     // standard error of the mean speed
  double speed_spread_mps = 0; // sd of individual speeds
  double density_vpkm = 0;
  double occupancy = 0;
  uint64_t samples = 0;
};

// Fuses observations of one segment: the count, the flow, density and occupancy of one view,
// never a sum over cameras: `count_camera` when it has a current window (a view chosen in
// fusion.count_views), else the best view (better_count_view); a
// sample-weighted mean speed with a pooled spread over all of them. Pure, for tests.
SegmentState fuse(const std::string& segment_id, const std::vector<std::pair<SegmentObservation, UtcTime>>& obs,
                  const std::string& count_camera = {});
// The count view rule: whether `a` is a better view than `b` to count a segment's window,
// `most_samples` the most objects any view of it measured. Views that measured at least 80 %
// of that rank first; among them, the one that follows each object longest (time_spent_s over
// samples; views that send no time after those that do); then more objects, the larger
// count, the smaller camera id.
bool better_count_view(const SegmentObservation& a, const SegmentObservation& b, uint32_t most_samples);

struct LiveObject {
  ObjectState state;
  double lon = 0, lat = 0;
  UtcTime t_received;
  MonoTime received_mono{};
  UtcTime t_first;  // capture time of the first sample under this track id
};

// One object on the map: the cameras' tracks of one person or vehicle, fused (hub/fusion).
struct LiveFused {
  fusion::FusedObject object;
  double lon = 0, lat = 0;
};

struct LiveChanges {
  std::vector<SegmentState> segments;   // changed since the last take
  std::vector<LiveFused> objects;       // fused objects updated since the last take
  std::vector<uint64_t> objects_gone;   // fused ids gone since the last take
};

// Site (x, y) → (lon, lat); nullopt when the projection fails.
using LonLatFn = std::function<std::optional<std::pair<double, double>>(double x, double y)>;

class LiveMap {
 public:
  // At most `max_objects_per_camera` live objects per camera: past it a camera's new tracks
  // are refused (counted) until its old ones expire, so no sender can grow the map without
  // bound, and one camera's flood leaves the others' objects alone.
  // A track id seen for longer than `max_track_id_age` (an edge that does not rotate its ids,
  // privacy.max_track_id_age_s) leaves the map and is not taken again (counted); 0: no limit.
  explicit LiveMap(Duration object_ttl = std::chrono::seconds(3), std::size_t max_objects_per_camera = 2000,
                   Duration max_track_id_age = Duration::zero(), fusion::FusionConfig fusion = {});
  // Segments whose counts come from a chosen camera (segment → camera; fusion.count_views).
  void set_count_views(std::map<std::string, std::string> views);
  // A camera's ground coverage (CameraInfo), for fusion; empty: not known.
  void set_camera_coverage(const std::string& camera, const std::vector<Vec2>& ring);

  // An observation newer than the camera's current one for that segment replaces it; an
  // older one (a replay) is ignored. Returns whether it changed the live state.
  bool on_segment(const SegmentObservation& o, UtcTime received);
  // What became of a live-object sample.
  enum class Admission : uint8_t {
    kAccepted,        // on the map (or an out-of-order sample of a known track, ignored)
    kCameraFull,      // a new track of a camera at its bound (ingest.max_objects_per_camera)
    kTrackIdRetired,  // its track id is older than hub_privacy.max_track_id_age_s
  };
  Admission on_object(const ObjectState& s, double lon, double lat, UtcTime received, MonoTime received_mono);
  uint64_t objects_refused() const;
  uint64_t objects_over_age() const;  // track ids retired for their age

  std::vector<SegmentState> segments() const;
  std::optional<SegmentState> segment(const std::string& id) const;
  std::vector<LiveObject> objects(MonoTime now) const;  // the cameras' live tracks
  // Runs the fusion stage at `now` over the tracks received since the last call: the map's
  // objects (fused_objects(), the stream's changes) follow.
  void fuse(UtcTime now, const LonLatFn& lonlat);
  std::vector<LiveFused> fused_objects() const;
  std::vector<fusion::CameraCheck> camera_checks() const;
  std::map<std::string, fusion::CameraInputStats> fusion_input_stats() const;
  std::map<std::string, fusion::CoverageCheck> coverage_checks() const;
  fusion::FusionStats fusion_stats() const;
  // Changes since the previous call (for the stream); expires objects.
  LiveChanges take_changes(MonoTime now);
  // Increments on every change; lets readers cache what they render.
  uint64_t version() const;

 private:
  SegmentState fused_locked(const std::string& id) const;
  using ObjectKey = std::pair<std::string, uint64_t>;

  Duration object_ttl_;
  std::size_t max_objects_per_camera_;
  mutable std::mutex mu_;
  std::map<std::string, std::size_t> objects_per_camera_;
  uint64_t objects_refused_ = 0;
  std::map<std::string, std::map<std::string, std::pair<SegmentObservation, UtcTime>>> segments_;  // segment → camera →
  std::map<ObjectKey, LiveObject> objects_;
  Duration max_track_id_age_;
  std::set<ObjectKey> retired_;          // ids past their age; oldest forgotten past kMaxRetired
  std::deque<ObjectKey> retired_order_;
  uint64_t objects_over_age_ = 0;
  std::set<std::string> dirty_segments_;
  std::map<std::string, std::string> count_views_;  // segment → camera whose counts it takes
  // Fusion has its own lock: an update (tens of ms with thousands of objects) must not hold
  // up ingest, which only queues what fusion is to see in `pending_` (under its own short
  // lock) and is applied, in order, before fusion is next read or updated. Lock order:
  // fusion_mu_, then mu_; pending_mu_ is taken alone or last.
  struct Forget {
    std::string camera;
    uint64_t track = 0;
  };
  struct Coverage {
    std::string camera;
    std::vector<Eigen::Vector2d> ring;
  };
  using FusionInput = std::variant<std::pair<ObjectState, UtcTime>, Forget, Coverage>;
  void queue_for_fusion(FusionInput in);
  void drain_fusion_input() const;  // with fusion_mu_ held
  mutable std::mutex fusion_mu_;
  mutable fusion::Fusion fusion_;
  mutable std::mutex pending_mu_;
  mutable std::vector<FusionInput> pending_;
  std::map<uint64_t, LiveFused> fused_;
  std::set<uint64_t> dirty_fused_, gone_fused_;
  uint64_t version_ = 0;
};

}  // namespace livemap::hub
