// The camera model (seed 002 §4.1): pinhole intrinsics with skew, Brown–Conrady distortion
// (k1, k2, k3 radial; p1, p2 tangential) on normalised coordinates, and the pose
// cam_from_site. Pure, const, value types; Eigen only.
#pragma once

#include <optional>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"

namespace livemap::geo {

struct Rigid3 {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return rotation * p + translation; }
  Rigid3 inverse() const { return {rotation.transpose(), -(rotation.transpose() * translation)}; }
};

struct Ray {
  Eigen::Vector3d origin;     // site frame, metres
  Eigen::Vector3d direction;  // unit length
  Eigen::Vector3d at(double t) const { return origin + t * direction; }
};

struct PinholeIntrinsics {
  double fx = 1, fy = 1, cx = 0, cy = 0, skew = 0;
};

struct BrownDistortion {
  double k1 = 0, k2 = 0, k3 = 0, p1 = 0, p2 = 0;
  bool is_zero() const { return k1 == 0 && k2 == 0 && k3 == 0 && p1 == 0 && p2 == 0; }
};

// The pose of a camera at `centre` looking at `target` (camera x right, y down, z forward),
// with no roll: image rows stay horizontal. Fails when looking straight up or down.
Result<Rigid3> look_at(const Eigen::Vector3d& centre_in_site, const Eigen::Vector3d& target_in_site);

class CameraModel {
 public:
  CameraModel() = default;
  CameraModel(int width, int height, PinholeIntrinsics k, BrownDistortion d, Rigid3 cam_from_site)
      : width_(width), height_(height), k_(k), d_(d), cam_from_site_(cam_from_site),
        site_from_cam_(cam_from_site.inverse()) {}
  static Result<CameraModel> from_config(const config::CameraConfig& c);

  int width() const { return width_; }
  int height() const { return height_; }
  const PinholeIntrinsics& intrinsics() const { return k_; }
  const BrownDistortion& distortion() const { return d_; }
  const Rigid3& cam_from_site() const { return cam_from_site_; }
  Eigen::Vector3d centre_in_site() const { return site_from_cam_.translation; }

  // Pixel of a site point; nullopt when it lies behind the camera.
  std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& point_in_site) const;
  // Normalised undistorted → normalised distorted, and back (Newton iterations).
  Eigen::Vector2d distort(const Eigen::Vector2d& xy) const;
  Eigen::Vector2d undistort(const Eigen::Vector2d& xy_distorted) const;
  // Pixel ↔ normalised distorted coordinates.
  Eigen::Vector2d pixel_to_normalised(const Eigen::Vector2d& uv) const;
  Eigen::Vector2d normalised_to_pixel(const Eigen::Vector2d& xy) const;
  // Undistorted pixel positions (as a distortion-free camera with the same K would see them).
  Eigen::Vector2d undistort_pixel(const Eigen::Vector2d& uv) const;
  // The viewing ray through a pixel, in the site frame.
  Ray ray_through(const Eigen::Vector2d& uv) const;

 private:
  int width_ = 0, height_ = 0;
  PinholeIntrinsics k_;
  BrownDistortion d_;
  Rigid3 cam_from_site_;
  Rigid3 site_from_cam_;
};

}  // namespace livemap::geo
