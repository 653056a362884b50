// Multi-object tracking in the site frame, in metres (ARCHITECTURE.md, Edge; seed 002 §5.4–5.7).
// Every detection's foot point is georeferenced through the camera's lookup table; a track is
// a constant-velocity Kalman filter on the ground, [x, y, vx, vy]. A detection's position
// noise is the pixel noise carried through the table's local Jacobian, so far objects (where
// a pixel spans metres along the view) get elongated, honest covariances. Association is a
// minimum-cost linear assignment on the squared Mahalanobis distance plus log det S, gated
// by χ² and a maximum speed; a track is tentative until `confirm_hits` matches, confirmed
// after, and lost (coasting on its prediction, still matchable: re-identification by motion
// and geometry only) until `max_coast_s`. Tentative tracks get their velocity from their
// first two positions (two-point initialisation) so fast objects are not gated out.
// Detections are split by score as ByteTrack does: confident ones are matched first and may
// start tracks; weak ones (a half-occluded walker) only continue tracks matched on the frame
// before. A track found again after a gap is re-anchored on its last real observation
// (OC-SORT's observation-centric re-update), and a lost track whose prediction drifted may
// still take a detection close to where it was last seen (observation-centric recovery).
// A track keeps a running mean of its detections' appearance (appearance.hpp) in RAM while it
// lives, to find it again after a gap; it is never sent, stored or shared with another track
// or camera. Track ids are random 64-bit values
// from a per-process random key run through a bijective mixer: never reused in a process,
// unpredictable across restarts.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "common/config/livemap_config.hpp"
#include "common/core/time.hpp"
#include "common/geometry/camera.hpp"
#include "common/geometry/lut.hpp"
#include "common/geometry/object_geometry.hpp"
#include "edge/perception/detection.hpp"

namespace livemap::edge {

enum class TrackStatus : uint8_t { kTentative, kConfirmed, kLost };

struct Track {
  uint64_t id = 0;
  uint64_t root_id = 0;                         // the first track of the chain it continues (stitched); 0: itself
  TrackStatus status = TrackStatus::kTentative;
  Eigen::Vector4d x = Eigen::Vector4d::Zero();  // x, y (m), vx, vy (m/s), site frame
  Eigen::Matrix4d p = Eigen::Matrix4d::Identity();
  double z = 0;                                 // elevation of the foot (m)
  Eigen::Vector2d last_fix = Eigen::Vector2d::Zero();  // position of the last matched detection
  Eigen::Vector4d x_at_match = Eigen::Vector4d::Zero();  // the filter right after the last match
  Eigen::Matrix4d p_at_match = Eigen::Matrix4d::Identity();
  Eigen::Vector2d first_fix = Eigen::Vector2d::Zero();
  double travelled_m = 0;                       // farthest fix from the first one
  int hits = 0;
  int frames_since_match = 0;                   // detection frames missed since the last match
  int gap_frames = 0;                           // on the frame it was found again: the frames it missed
  // The last time it was found again after missed frames (tracker's clock; -inf: never) and
  // how long it had gone unmatched then: the edge kept its id across that gap.
  double t_resumed = -std::numeric_limits<double>::infinity();
  double resumed_gap_s = 0;
  // The gap its id was kept across since `t_s` (a sample sent then), 0 if none:
  // ObjectState::fix_gap_s of the next sample.
  double gap_bridged_since(double t_s) const { return t_resumed > t_s ? resumed_gap_s : 0; }
  double t_last_match = 0;                      // seconds on the tracker's clock
  double t_first = 0;
  UtcTime utc_first, utc_last_match;
  geo::BoxPx box;                               // last matched box, original pixels
  double confidence = 0;
  std::array<double, kObjectClassCount> class_votes{};
  geo::MedianWindow height_m{9}, width_m{9};
  geo::MedianWindow speed_window{9};           // |v| after each match
  Appearance appearance;                        // RAM only, this track alone (appearance.hpp)

  bool matched_this_frame = false;
  bool superseded = false;                      // a stitched successor carries it on: ended now

  // The detector's votes; without any (motion blobs), the class its measured size suggests:
  // 1.0–2.4 m tall and at most 1.3 m wide is a person, wider than 1.6 m a car.
  ObjectClass object_class() const;
  // The filter's speed, then the median of the last matches' speeds: a merge or split of
  // blobs that kicks the filter for a frame or two does not show as a speed spike.
  double speed_mps() const { return speed_window.value().value_or(filter_speed_mps()); }
  double filter_speed_mps() const { return std::hypot(x[2], x[3]); }
  // What the map may see: a confirmed (or briefly lost) track with three speed samples in its
  // median (so its speed is not the start-up transient) that has a class, or has lasted a
  // second without one (fragments of a split blob rarely do).
  bool reportable() const {
    return status != TrackStatus::kTentative && speed_window.size() >= 3 &&
           (object_class() != ObjectClass::kUnknown || t_last_match - t_first >= 1.0);
  }
  // Velocity with the filter's direction and the smoothed speed.
  Eigen::Vector2d velocity() const;
  double heading_deg() const;  // clockwise from north; 0 when standing
  Eigen::Vector2d position() const { return x.head<2>(); }
  // The identity counts are kept under: the track it was stitched to, else its own.
  uint64_t root() const { return root_id != 0 ? root_id : id; }
};

// A detection placed on the ground: its foot point in the site frame and the covariance of
// that position (pixel noise through the table's Jacobian).
struct GroundFix {
  Detection detection;
  Eigen::Vector2d z;
  double elevation = 0;
  Eigen::Matrix2d r;
};

class Tracker {
 public:
  // `camera` may be null (calibrated by a homography: no heights or widths).
  Tracker(const config::TrackingConfig& config, const geo::GeoLut& lut, const geo::CameraModel* camera, double nominal_fps);

  // Georeferences detections (those whose foot point has no surface point are dropped).
  std::vector<GroundFix> georeference(const std::vector<Detection>& detections) const;
  // One frame's fixes at time `t_s` (seconds, monotonic) / `utc`. On frames the detector
  // skips, pass `predict_only`: tracks are only predicted.
  void update(std::vector<GroundFix> fixes, double t_s, UtcTime utc, bool predict_only = false);
  // Both steps.
  void update(const std::vector<Detection>& detections, double t_s, UtcTime utc) { update(georeference(detections), t_s, utc); }

  const std::vector<Track>& tracks() const { return tracks_; }
  // Boxes of recently matched tracks of moving entities: those that have travelled at least
  // `min_travel_m` from where they started or move now. These are the seed's dynamic
  // clusters, kept out of the background update. Tracks that never moved are not included:
  // a ghost left by a departed object must be allowed to fade into the background.
  std::vector<geo::BoxPx> moving_boxes(double min_travel_m = 1.0, double min_speed_mps = 0.3) const;
  uint64_t tracks_started() const { return started_; }
  uint64_t tracks_stitched() const { return stitched_; }

 private:
  using Measurement = GroundFix;
  std::optional<GroundFix> measure(const Detection& d) const;
  void predict(Track& t, double dt) const;
  void correct(Track& t, const Measurement& m, double t_s, UtcTime utc);
  void record_match(Track& t, const Measurement& m, double t_s, UtcTime utc);
  uint64_t next_id();
  // How a round of association compares a track with a detection.
  enum class Round { kPredicted, kTwoPoint, kLastFix };
  void associate(const std::vector<Track*>& candidates, const std::vector<Measurement>& measurements, const std::vector<int>& eligible,
                 std::vector<char>& used, Round round, double t_s, UtcTime utc);
  double cost(const Track& t, const Measurement& m, Round round, double t_s) const;
  void start_track(const Measurement& m, double t_s, UtcTime utc);
  // A track confirmed this frame continues a lost or recently ended one it could have come from.
  void stitch(Track& t);

  // A confirmed track that ended (dropped after coasting), kept stitch_s for stitching.
  struct Ended {
    uint64_t root = 0;
    Eigen::Vector2d last_fix, velocity;
    double t_last_match = 0;
    ObjectClass object_class = ObjectClass::kUnknown;
    Appearance appearance;  // dropped with the entry, stitch_s after the track ended
  };
  std::vector<Ended> ended_;

  config::TrackingConfig config_;
  const geo::GeoLut& lut_;
  const geo::CameraModel* camera_;
  double nominal_dt_;
  std::vector<Track> tracks_;
  double t_last_ = -1;
  uint64_t id_key_ = 0, id_counter_ = 0, started_ = 0, stitched_ = 0;
};

}  // namespace livemap::edge
