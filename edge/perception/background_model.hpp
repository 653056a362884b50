// The background model of a fixed street camera, adapted from seed 001 §7 (Fig. 7) to one
// monocular camera. It keeps three parts of the scene apart:
//   - the static scene S: per pixel a running mean s += (f − s)/w with w capped, updated
//     only where the pixel agrees with it, is still (|f_t − f_{t−1}| < θ_v, the seed's
//     |v| < θ_v) and is not covered by a tracked object (the seed's dynamic clusters ε_t);
//   - moving entities: foreground pixels, left to the detectors and the tracker;
//   - movable objects: pixels that differ from S but stay still. The seed tells "revealed
//     background" from "object put down" by depth (the farther point is background); one
//     camera has no depth, so the model remembers, per pixel, the background a movable
//     object covered. A still change that matches that memory is the object leaving
//     (removed); any other still change, older than `movable_after_s`, is an object that
//     arrived (appeared). Either way the region then joins S, so parked vehicles stop being
//     foreground, and the event is reported once with its region.
// During the first two maturing periods regions join S without events and four times sooner
// (the scene settles: ghosts of people in the first frame fade within a couple of seconds).
// Works on grey images at the configured working resolution.
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/time.hpp"
#include "common/records/records.hpp"

namespace livemap::edge {

struct MovableRegion {
  uint64_t object_id = 0;
  MovableEventKind kind = MovableEventKind::kAppeared;
  cv::Rect box;                     // original image pixels
  std::vector<cv::Point> outline;   // convex hull, original image pixels
  UtcTime t_first_seen, t_event;
  double area_px = 0;               // working resolution
};

class BackgroundModel {
 public:
  BackgroundModel(const config::BackgroundConfig& config, cv::Size image, double fps);

  // One frame (BGR, the original size); `tracked` boxes (original pixels) are kept out of the
  // background update.
  void update(const cv::Mat& frame, const std::vector<cv::Rect>& tracked, UtcTime t);

  // Foreground of the last frame (255 = differs from the static scene), working resolution.
  const cv::Mat& foreground() const { return foreground_; }
  // The static scene as an 8-bit grey image, working resolution.
  cv::Mat background() const;
  // Movable-object events since the last call.
  std::vector<MovableRegion> take_events();

  cv::Size working_size() const { return size_; }
  double scale() const { return scale_; }  // original pixels per working pixel
  uint64_t frames() const { return frames_; }

 private:
  void promote(UtcTime t, int mature_frames, bool settling);

  config::BackgroundConfig config_;
  cv::Size image_;
  cv::Size size_;
  double scale_ = 1;
  int mature_frames_ = 1;
  uint64_t frames_ = 0;
  uint64_t next_object_ = 1;

  cv::Mat gray_, previous_;   // 8U current and previous frame
  cv::Mat s_;                 // 32F static scene
  cv::Mat w_;                 // 16U accumulated values per pixel (capped)
  cv::Mat still_;             // 16U frames a pixel has differed from S while still
  cv::Mat memory_;            // 32F background a movable object covered; NaN where none
  cv::Mat owner_;             // 32S object id covering the pixel (0 none)
  cv::Mat excluded_;          // 8U tracked boxes of this frame
  cv::Mat foreground_;        // 8U
  std::vector<UtcTime> first_still_;  // per pixel, when its current still run began
  std::vector<MovableRegion> events_;
};

}  // namespace livemap::edge
