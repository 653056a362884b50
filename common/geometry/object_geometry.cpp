#include "common/geometry/object_geometry.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace livemap::geo {

std::optional<ObjectGeometry> measure_object_at(const CameraModel& camera, const Eigen::Vector3d& foot, const BoxPx& box) {
  // Height: the point of the head ray nearest (horizontally) to the foot's vertical.
  const Ray head = camera.ray_through({box.left + 0.5 * box.width, box.top});
  const Eigen::Vector2d d_xy = head.direction.head<2>();
  const double dd = d_xy.squaredNorm();
  if (dd < 1e-12) return std::nullopt;  // looking straight down: height not observable
  const double t = (foot.head<2>() - head.origin.head<2>()).dot(d_xy) / dd;
  if (t <= 0) return std::nullopt;
  const double height = head.at(t).z() - foot.z();

  // Width: the lower corners' rays at the foot's elevation.
  const double v_foot = box.top + box.height;
  auto at_foot_level = [&](double u) -> std::optional<Eigen::Vector3d> {
    const Ray r = camera.ray_through({u, v_foot});
    if (std::fabs(r.direction.z()) < 1e-12) return std::nullopt;
    const double s = (foot.z() - r.origin.z()) / r.direction.z();
    if (s <= 0) return std::nullopt;
    return r.at(s);
  };
  const auto left = at_foot_level(box.left);
  const auto right = at_foot_level(box.left + box.width);
  if (!left || !right) return std::nullopt;
  return ObjectGeometry{foot, height, (*right - *left).head<2>().norm()};
}

std::optional<ObjectGeometry> measure_object(const CameraModel& camera, const GeoLut& lut, const BoxPx& box) {
  const auto foot = lut.lookup(box.left + 0.5 * box.width, box.top + box.height);
  if (!foot) return std::nullopt;
  return measure_object_at(camera, *foot, box);
}

double MedianWindow::push(double value) {
  values_.push_back(value);
  while (values_.size() > window_) values_.pop_front();
  return *this->value();
}

std::optional<double> MedianWindow::value() const {
  if (values_.empty()) return std::nullopt;
  std::vector<double> v(values_.begin(), values_.end());
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  if (v.size() % 2 == 1) return v[mid];
  const double hi = v[mid];
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid - 1), v.end());
  return 0.5 * (hi + v[mid - 1]);
}

}  // namespace livemap::geo
