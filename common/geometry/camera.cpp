#include "common/geometry/camera.hpp"

#include <cmath>

namespace livemap::geo {

Result<Rigid3> look_at(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x_raw = z.cross(Eigen::Vector3d::UnitZ());
  if (x_raw.norm() < 1e-9) return make_error(ErrorCode::kInvalidArgument, "look_at: looking straight up or down");
  const Eigen::Vector3d x = x_raw.normalized();
  const Eigen::Vector3d y = z.cross(x);
  Rigid3 pose;
  pose.rotation.row(0) = x;
  pose.rotation.row(1) = y;
  pose.rotation.row(2) = z;
  pose.translation = -(pose.rotation * centre);
  return pose;
}

Result<CameraModel> CameraModel::from_config(const config::CameraConfig& c) {
  if (c.cam_from_site.rotation.size() != 9 || c.cam_from_site.translation_m.size() != 3) {
    return make_error(ErrorCode::kInvalidArgument, "camera " + c.id + ": pose is incomplete");
  }
  Rigid3 pose;
  for (int i = 0; i < 9; ++i) pose.rotation(i / 3, i % 3) = c.cam_from_site.rotation[static_cast<std::size_t>(i)];
  pose.translation = {c.cam_from_site.translation_m[0], c.cam_from_site.translation_m[1], c.cam_from_site.translation_m[2]};
  const auto& i = c.intrinsics;
  const auto& d = c.distortion;
  return CameraModel(c.image.width, c.image.height, {i.fx, i.fy, i.cx, i.cy, i.skew}, {d.k1, d.k2, d.k3, d.p1, d.p2}, pose);
}

std::optional<Eigen::Vector2d> CameraModel::project(const Eigen::Vector3d& point_in_site) const {
  const Eigen::Vector3d p = cam_from_site_ * point_in_site;
  if (p.z() <= 1e-9) return std::nullopt;
  return normalised_to_pixel(distort({p.x() / p.z(), p.y() / p.z()}));
}

Eigen::Vector2d CameraModel::distort(const Eigen::Vector2d& xy) const {
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (d_.k1 + r2 * (d_.k2 + r2 * d_.k3));
  return {x * radial + 2 * d_.p1 * x * y + d_.p2 * (r2 + 2 * x * x),
          y * radial + d_.p1 * (r2 + 2 * y * y) + 2 * d_.p2 * x * y};
}

Eigen::Vector2d CameraModel::undistort(const Eigen::Vector2d& target) const {
  if (d_.is_zero()) return target;
  // Newton on distort(p) = target, starting from the target itself.
  Eigen::Vector2d p = target;
  for (int iter = 0; iter < 20; ++iter) {
    const double x = p.x(), y = p.y();
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (d_.k1 + r2 * (d_.k2 + r2 * d_.k3));
    const double dradial = d_.k1 + r2 * (2 * d_.k2 + 3 * r2 * d_.k3);  // d radial / d r2
    const Eigen::Vector2d f = distort(p) - target;
    if (f.squaredNorm() < 1e-26) break;
    Eigen::Matrix2d j;
    j(0, 0) = radial + 2 * x * x * dradial + 2 * d_.p1 * y + 6 * d_.p2 * x;
    j(0, 1) = 2 * x * y * dradial + 2 * d_.p1 * x + 2 * d_.p2 * y;
    j(1, 0) = 2 * x * y * dradial + 2 * d_.p1 * x + 2 * d_.p2 * y;
    j(1, 1) = radial + 2 * y * y * dradial + 6 * d_.p1 * y + 2 * d_.p2 * x;
    p -= j.inverse() * f;
  }
  return p;
}

Eigen::Vector2d CameraModel::pixel_to_normalised(const Eigen::Vector2d& uv) const {
  const double y = (uv.y() - k_.cy) / k_.fy;
  const double x = (uv.x() - k_.cx - k_.skew * y) / k_.fx;
  return {x, y};
}

Eigen::Vector2d CameraModel::normalised_to_pixel(const Eigen::Vector2d& xy) const {
  return {k_.fx * xy.x() + k_.skew * xy.y() + k_.cx, k_.fy * xy.y() + k_.cy};
}

Eigen::Vector2d CameraModel::undistort_pixel(const Eigen::Vector2d& uv) const {
  return normalised_to_pixel(undistort(pixel_to_normalised(uv)));
}

Ray CameraModel::ray_through(const Eigen::Vector2d& uv) const {
  const Eigen::Vector2d xy = undistort(pixel_to_normalised(uv));
  const Eigen::Vector3d dir_cam(xy.x(), xy.y(), 1.0);
  return {site_from_cam_.translation, (site_from_cam_.rotation * dir_cam).normalized()};
}

}  // namespace livemap::geo
