#include "edge/sky/sky_geometry.hpp"

#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

namespace livemap::edge::sky {
namespace {
constexpr double kDeg = M_PI / 180.0;
}

cv::Mat estimate_valid_mask(const cv::Mat& bgr, int level) {
  cv::Mat gray, bright;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  cv::GaussianBlur(gray, gray, cv::Size(), 3);
  bright = gray > level;
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(bright, labels, stats, centroids, 8, CV_32S);
  int best = -1, best_area = 0;
  for (int i = 1; i < n; ++i) {
    if (stats.at<int>(i, cv::CC_STAT_AREA) > best_area) {
      best_area = stats.at<int>(i, cv::CC_STAT_AREA);
      best = i;
    }
  }
  if (best < 0 || best_area < 0.2 * bgr.rows * bgr.cols) return {};
  std::vector<cv::Point> points, hull;
  cv::findNonZero(labels == best, points);
  cv::convexHull(points, hull);
  cv::Mat mask = cv::Mat::zeros(bgr.size(), CV_8U);
  cv::fillConvexPoly(mask, hull, cv::Scalar(255));
  return mask;
}

Result<FisheyeModel> fisheye_from_mask(const cv::Mat& valid_mask, double max_zenith_deg) {
  if (valid_mask.empty() || valid_mask.type() != CV_8UC1) {
    return make_error(ErrorCode::kInvalidArgument, "valid-area mask must be a non-empty 8-bit single-channel image");
  }
  const cv::Mat inside = valid_mask > 0;
  const int area = cv::countNonZero(inside);
  if (area < 64) return make_error(ErrorCode::kInvalidArgument, "valid-area mask has fewer than 64 valid pixels");
  const cv::Rect box = cv::boundingRect(inside);
  const cv::Moments m = cv::moments(inside, true);
  FisheyeModel f;
  f.centre_px = {m.m10 / m.m00, m.m01 / m.m00};
  f.radius_px = {box.width / 2.0, box.height / 2.0};
  f.max_zenith_deg = max_zenith_deg;
  return f;
}

Result<FisheyeModel> fisheye_for(const cv::Mat& valid, cv::Size size) {
  if (!valid.empty()) return fisheye_from_mask(valid);
  FisheyeModel f;
  f.centre_px = {(size.width - 1) / 2.0, (size.height - 1) / 2.0};
  f.radius_px = {size.width / 2.0, size.height / 2.0};
  return f;
}

SkyGeometry SkyGeometry::fisheye(const FisheyeModel& model, cv::Size image) {
  SkyGeometry g;
  g.fisheye_ = model;
  g.scale_px_ = std::max(1.0, std::sqrt(model.radius_px.x * model.radius_px.y));
  g.zenith_.create(image, CV_32F);
  g.azimuth_.create(image, CV_32F);
  g.radial_.create(image, CV_32F);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int v = 0; v < image.height; ++v) {
    auto* z = g.zenith_.ptr<float>(v);
    auto* a = g.azimuth_.ptr<float>(v);
    auto* r = g.radial_.ptr<float>(v);
    for (int u = 0; u < image.width; ++u) {
      const double dx = (u - model.centre_px.x) / model.radius_px.x;
      const double dy = (v - model.centre_px.y) / model.radius_px.y;
      const double rho = std::hypot(dx, dy);
      double zen = 0, az = 0;
      g.direction(u, v, zen, az);
      r[u] = static_cast<float>(rho);
      z[u] = static_cast<float>(rho <= 1.0 && zen <= M_PI / 2 ? zen : nan);
      a[u] = static_cast<float>(az);
    }
  }
  return g;
}

SkyGeometry SkyGeometry::calibrated(const geo::CameraModel& camera) {
  SkyGeometry g;
  g.camera_ = camera;
  const cv::Size image(camera.width(), camera.height());
  g.scale_px_ = std::max(1.0, std::min(image.width, image.height) / 2.0);
  g.zenith_.create(image, CV_32F);
  g.azimuth_.create(image, CV_32F);
  g.radial_.create(image, CV_32F);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int v = 0; v < image.height; ++v) {
    for (int u = 0; u < image.width; ++u) {
      double zen = 0, az = 0;
      g.direction(u, v, zen, az);
      g.zenith_.at<float>(v, u) = static_cast<float>(zen < M_PI / 2 ? zen : nan);
      g.azimuth_.at<float>(v, u) = static_cast<float>(az);
      g.radial_.at<float>(v, u) = static_cast<float>(zen / (M_PI / 2));
    }
  }
  return g;
}

SkyGeometry SkyGeometry::resized(cv::Size size) const {
  if (size == this->size()) return *this;
  SkyGeometry g = *this;
  const double sx = static_cast<double>(size.width) / this->size().width, sy = static_cast<double>(size.height) / this->size().height;
  g.scale_px_ = scale_px_ * std::sqrt(sx * sy);
  cv::resize(zenith_, g.zenith_, size, 0, 0, cv::INTER_NEAREST);
  cv::resize(azimuth_, g.azimuth_, size, 0, 0, cv::INTER_NEAREST);
  cv::resize(radial_, g.radial_, size, 0, 0, cv::INTER_LINEAR);
  if (g.fisheye_) {
    g.fisheye_->centre_px = {(fisheye_->centre_px.x + 0.5) * sx - 0.5, (fisheye_->centre_px.y + 0.5) * sy - 0.5};
    g.fisheye_->radius_px = {fisheye_->radius_px.x * sx, fisheye_->radius_px.y * sy};
  } else {
    g.camera_.reset();  // a resized calibrated geometry serves classification only
  }
  return g;
}

void SkyGeometry::direction(double u, double v, double& zenith, double& azimuth) const {
  if (fisheye_) {
    const FisheyeModel& m = *fisheye_;
    const double dx = (u - m.centre_px.x) / m.radius_px.x;
    const double dy = (v - m.centre_px.y) / m.radius_px.y;
    zenith = std::hypot(dx, dy) * m.max_zenith_deg * kDeg;
    // Angle of the pixel clockwise from the image's up direction.
    const double alpha = std::atan2(dx, -dy);
    azimuth = m.azimuth_of_up_deg * kDeg + (m.east_is_left ? -alpha : alpha);
  } else {
    const geo::Ray ray = camera_->ray_through(Eigen::Vector2d(u, v));
    const Eigen::Vector3d& d = ray.direction;  // site frame: x east, y north, z up
    zenith = std::acos(std::clamp(d.z(), -1.0, 1.0));
    azimuth = std::atan2(d.x(), d.y());
  }
  azimuth = std::remainder(azimuth, 2 * M_PI);
  if (azimuth < 0) azimuth += 2 * M_PI;
}

cv::Point2d SkyGeometry::plane_offset(double zenith_rad, double azimuth_rad, double height_m) {
  const double r = height_m * std::tan(zenith_rad);
  return {r * std::sin(azimuth_rad), r * std::cos(azimuth_rad)};
}

std::optional<cv::Point2d> SkyGeometry::on_plane(double u, double v, double height_m, double max_zenith_deg) const {
  double zen = 0, az = 0;
  direction(u, v, zen, az);
  if (!(zen <= max_zenith_deg * kDeg) || zen >= M_PI / 2) return std::nullopt;
  return plane_offset(zen, az, height_m);
}

}  // namespace livemap::edge::sky
