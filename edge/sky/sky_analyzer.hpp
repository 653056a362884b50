// Sky analysis of one camera (seed 000 §5.4.1, ARCHITECTURE.md Edge/Measurement): the cloud
// mask, cloud fraction overall and per sky sector, the sun, and cloud motion projected onto
// the cloud-base plane; SkyObserver turns the frames of a window into a SkyObservation.
#pragma once

#include <deque>
#include <memory>
#include <optional>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "common/core/time.hpp"
#include "common/records/records.hpp"
#include "edge/sky/cloud_mask.hpp"
#include "edge/sky/sky_geometry.hpp"

namespace livemap::edge::sky {

struct AnalyzerOptions {
  int sun_level = 245;            // all channels at least this: saturated (the sun's disc)
  double sun_min_area_px = 40;    // at a 220 px lens radius; scaled with the lens
  double sun_exclusion = 1.5;     // pixels within this many sun radii are not scored
  double sun_min_exclusion = 0.05;  // ... and at least this fraction of the lens radius
  double sample_max_zenith_deg = 70;  // sectors reach this far from the zenith
  int rings = 3;                  // zenith rings; the innermost is one sector
  int sectors = 8;                // azimuth sectors in each outer ring
  float probability_threshold = 0.5f;
  double smoothing_px = 0;        // Gaussian σ on the probability map at a 220 px lens radius (0: none; on WSISEG it costs F1)
};

struct SkySector {
  double zenith_lo_deg = 0, zenith_hi_deg = 0;
  double azimuth_lo_deg = 0, azimuth_hi_deg = 360;
  double zenith_deg = 0, azimuth_deg = 0;  // where the sector's sample is placed
  int valid_pixels = 0;
  double cloud_fraction = 0;
};

struct SkyAnalysis {
  cv::Mat cloud_mask;       // CV_8U, image size: 255 cloud, 0 not cloud or not sky
  cv::Mat probability;      // CV_32F, image size: P(cloud), 0 outside the sky
  cv::Mat sky;              // CV_8U: 255 where the pixel was classified (valid, not the sun)
  int sky_pixels = 0;
  double cloud_fraction = 0;  // over `sky`
  int okta = 0;
  std::vector<SkySector> sectors;
  std::optional<Sun> sun;
};

// Okta (eighths of sky covered) from a fraction, rounding to the nearest eighth.
int okta_from_fraction(double fraction);

class SkyAnalyzer {
 public:
  // `valid` (may be empty: the lens circle / the pixels above the horizon) is the camera's
  // valid-area mask at the image size.
  SkyAnalyzer(SkyGeometry geometry, cv::Mat valid, std::unique_ptr<CloudClassifier> classifier, AnalyzerOptions options = {});
  Result<SkyAnalysis> analyze(const cv::Mat& bgr) const;
  const SkyGeometry& geometry() const { return geometry_; }
  const cv::Mat& valid() const { return valid_; }
  const CloudClassifier& classifier() const { return *classifier_; }

 private:
  SkyGeometry geometry_;
  cv::Mat valid_;
  std::unique_ptr<CloudClassifier> classifier_;
  AnalyzerOptions options_;
  SkyGeometry work_geometry_;  // at the classifier's working scale
  cv::Mat sector_index_;  // CV_16S: sector of each sky pixel, -1 none
  std::vector<SkySector> sector_template_;
};

struct MotionOptions {
  double max_zenith_deg = 60;   // flow is used only this close to the zenith
  int working_width = 320;      // frames are downscaled to this width for the flow
  int min_points = 50;          // fewer tracked cloud points: no estimate
  double max_speed_mps = 80;    // faster than the jet stream: frames unrelated (stills, a jump), no estimate
  double min_coherence = 0.5;   // share of flow vectors agreeing with the median motion
};

struct CloudVelocity {
  cv::Point2d velocity_mps;  // east, north on the cloud-base plane
  int points = 0;
  double coherence = 0;      // share of flow vectors near the median displacement
};

// Cloud motion from dense optical flow (Farnebäck) between consecutive frames, each flow
// vector carried onto the cloud-base plane and the median displacement taken.
class CloudMotion {
 public:
  CloudMotion(const SkyGeometry& geometry, MotionOptions options = {});
  // The velocity between the previous frame and this one, if both exist and enough cloud
  // texture moved; `cloud_mask` (image size, may be empty) limits the points to clouds.
  std::optional<CloudVelocity> update(const cv::Mat& bgr, const cv::Mat& cloud_mask, MonoTime t, double cloud_base_m);

 private:
  const SkyGeometry& geometry_;
  MotionOptions options_;
  cv::Mat previous_;
  MonoTime t_previous_{};
  double scale_ = 1;
};

struct ObserverOptions {
  std::string camera_id;
  cv::Point2d position_in_site;  // camera x, y
  double cloud_base_m = 1500;     // above the camera
  Duration window = std::chrono::seconds(60);
};

// Accumulates analyses over windows aligned to multiples of the window length; `add`
// returns the observation of a window once a frame of a later window arrives.
class SkyObserver {
 public:
  explicit SkyObserver(ObserverOptions options) : options_(std::move(options)) {}
  std::optional<SkyObservation> add(const SkyAnalysis& analysis, const std::optional<CloudVelocity>& velocity, UtcTime t);
  std::optional<SkyObservation> flush();

 private:
  std::optional<SkyObservation> close_window();
  ObserverOptions options_;
  std::optional<UtcTime> window_start_;
  int frames_ = 0;
  double fraction_sum_ = 0;
  std::vector<SkySector> sectors_;
  std::vector<double> sector_sum_;
  std::vector<int> sector_frames_;
  std::vector<cv::Point2d> velocities_;
};

}  // namespace livemap::edge::sky
