// Object position and size from a detection box (seed 002 §4.3–4.4): the foot point is the
// centre of the box's lower edge; the height is the elevation at which the ray through the
// centre of the upper edge passes the vertical through the foot, minus the foot's; the width
// is the distance between the rays through the lower corners where they reach the foot's
// elevation. Per-frame values are noisy; MedianWindow smooths them per track.
#pragma once

#include <deque>
#include <optional>

#include "common/geometry/camera.hpp"
#include "common/geometry/lut.hpp"

namespace livemap::geo {

struct BoxPx {
  double left = 0, top = 0, width = 0, height = 0;  // pixels of the original image
};

struct ObjectGeometry {
  Eigen::Vector3d foot_in_site;
  double height_m = 0;
  double width_m = 0;
};

// nullopt when the foot pixel has no surface point or a ray is degenerate.
std::optional<ObjectGeometry> measure_object(const CameraModel& camera, const GeoLut& lut, const BoxPx& box);

// The same with an explicit foot point (a caster or the ground plane instead of a table).
std::optional<ObjectGeometry> measure_object_at(const CameraModel& camera, const Eigen::Vector3d& foot_in_site,
                                                const BoxPx& box);

// Median of the last N values.
class MedianWindow {
 public:
  explicit MedianWindow(std::size_t window) : window_(window < 1 ? 1 : window) {}
  double push(double value);
  std::optional<double> value() const;
  std::size_t size() const { return values_.size(); }

 private:
  std::size_t window_;
  std::deque<double> values_;
};

}  // namespace livemap::geo
