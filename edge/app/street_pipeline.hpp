// The street camera's per-frame pipeline (ARCHITECTURE.md, Edge): background model →
// detector → georeferencing → tracker → segment measurement, with the records each frame
// produces: ObjectState for the live view (rate-limited per track), SegmentObservation per
// window and MovableObjectEvent as they happen. The same object runs in `livemap-edge`,
// `livemap-edge replay` and `livemap-bench edge`; it is single-threaded and owns no thread.
#pragma once

#include <memory>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "common/config/livemap_config.hpp"
#include "common/records/records.hpp"
#include "edge/app/georeferencing.hpp"
#include "edge/app/track_id_rotation.hpp"
#include "edge/capture/frame_source.hpp"
#include "edge/measure/segment_meter.hpp"
#include "edge/outbox/outbox.hpp"
#include "edge/perception/background_model.hpp"
#include "edge/perception/detection.hpp"
#include "edge/perception/size_prior.hpp"
#include "edge/tracking/tracker.hpp"

namespace livemap::edge {

// Milliseconds spent in each stage on the last frame.
struct StageTimes {
  double background = 0, detect = 0, georeference = 0, track = 0, measure = 0;
};

struct FrameOutput {
  std::vector<ObjectState> objects;
  std::vector<ReliableRecord> reliable;
};

class StreetPipeline {
 public:
  // `georef` must outlive the pipeline. `fps`: the source's frame rate.
  static Result<std::unique_ptr<StreetPipeline>> create(const config::CameraConfig& camera, const Georeferencing& georef, double fps);

  // `given`: the frame's detections from a DetectionFeed (a simulated camera); the background
  // model and the detector are then skipped.
  FrameOutput process(const Frame& frame, const std::vector<Detection>* given = nullptr);
  // Closes the current window (end of a replay).
  FrameOutput finish(UtcTime now);

  const Tracker& tracker() const { return tracker_; }
  const BackgroundModel& background() const { return background_; }
  const SegmentMeter& meter() const { return meter_; }
  SegmentMeter& meter() { return meter_; }
  const StageTimes& times() const { return times_; }
  const std::vector<Detection>& detections() const { return detections_; }
  // Detections dropped by the size check so far, by SizeVerdict.
  const SizeVerdictCounts& dropped_by_size() const { return dropped_by_size_; }
  std::string describe() const;

 private:
  StreetPipeline(const config::CameraConfig& camera, const Georeferencing& georef, double fps, std::unique_ptr<Detector> detector);
  MovableObjectEvent to_event(const MovableRegion& r) const;
  // Georeferencing, tracker, segment meter and the records, after this frame's detections.
  FrameOutput track_and_measure(const Frame& frame, double t_s, double dt, bool run_detector, FrameOutput out);

  config::CameraConfig camera_;
  const Georeferencing& georef_;
  double fps_;
  std::unique_ptr<Detector> detector_;
  BackgroundModel background_;
  SizePrior size_prior_;
  SizeVerdictCounts dropped_by_size_{};
  Tracker tracker_;
  SegmentMeter meter_;
  StageTimes times_;
  std::vector<Detection> detections_;
  uint64_t frames_ = 0;
  std::optional<double> last_t_;
  TrackIdRotation wire_ids_;
  std::unordered_map<uint64_t, double> last_sent_;  // track id → time of its last ObjectState
};

// A track as the live view's record.
ObjectState to_object_state(const Track& t, const std::string& camera_id, UtcTime t_capture, const std::string& segment_id);

}  // namespace livemap::edge
