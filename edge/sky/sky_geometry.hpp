// Where each pixel of a sky camera looks: zenith angle θ and azimuth φ (clockwise from
// north), and where that ray meets a horizontal cloud-base plane.
//
// Two models. An all-sky fisheye is described by its image circle (an ellipse when the
// image was resampled with non-square pixels): equidistant projection, θ = ρ · θ_max with ρ
// the normalised distance from the circle's centre. A calibrated camera (tilted pinhole,
// the pose and intrinsics of the camera config) unprojects through the camera model.
#pragma once

#include <optional>

#include <opencv2/core/mat.hpp>

#include "common/core/result.hpp"
#include "common/geometry/camera.hpp"

namespace livemap::edge::sky {

struct FisheyeModel {
  cv::Point2d centre_px;
  cv::Point2d radius_px;          // semi-axes of the circle at θ = max_zenith
  double max_zenith_deg = 90;
  double azimuth_of_up_deg = 0;   // azimuth the image's "up" direction points to
  bool east_is_left = true;       // looking up with north at the top, east is on the left
};

// The valid area of an all-sky image without a mask: the lens circle is the large bright
// region on the dark surround (pixels brighter than `level` after smoothing, the largest
// component, its convex hull). Empty when no such region covers at least 20% of the image.
cv::Mat estimate_valid_mask(const cv::Mat& bgr, int level = 45);

// The fisheye of an image of `size`: fitted to `valid` when given, else the ellipse inscribed
// in the image.
Result<FisheyeModel> fisheye_for(const cv::Mat& valid, cv::Size size);

// Fits the fisheye circle to a valid-area mask (non-zero inside the lens circle).
Result<FisheyeModel> fisheye_from_mask(const cv::Mat& valid_mask, double max_zenith_deg = 90);

class SkyGeometry {
 public:
  static SkyGeometry fisheye(const FisheyeModel& model, cv::Size image);
  static SkyGeometry calibrated(const geo::CameraModel& camera);

  cv::Size size() const { return zenith_.size(); }
  // The same camera seen at another image size (for classifying at a working resolution).
  SkyGeometry resized(cv::Size size) const;
  // Per pixel, CV_32F, radians; pixels that see no sky (below the horizon, outside the
  // lens circle) have NaN zenith.
  const cv::Mat& zenith() const { return zenith_; }
  const cv::Mat& azimuth() const { return azimuth_; }
  // Normalised radius in the image (0 at the zenith pixel, 1 at the circle); the cloud
  // classifier uses it as a position feature. For calibrated cameras θ / 90°.
  const cv::Mat& radial() const { return radial_; }
  // A scale in pixels for this image (the fisheye radius), so filters scale with resolution.
  double scale_px() const { return scale_px_; }

  // Horizontal offset (east, north) in metres from the camera to where the ray of pixel
  // (u, v) meets a plane `height_m` above it; nullopt for rays above `max_zenith_deg`.
  std::optional<cv::Point2d> on_plane(double u, double v, double height_m, double max_zenith_deg) const;
  // The same for a direction.
  static cv::Point2d plane_offset(double zenith_rad, double azimuth_rad, double height_m);

 private:
  void direction(double u, double v, double& zenith, double& azimuth) const;
  std::optional<FisheyeModel> fisheye_;
  std::optional<geo::CameraModel> camera_;
  cv::Mat zenith_, azimuth_, radial_;
  double scale_px_ = 1;
};

}  // namespace livemap::edge::sky
