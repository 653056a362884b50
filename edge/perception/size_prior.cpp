#include "edge/perception/size_prior.hpp"

#include <cmath>

#include "common/geometry/object_geometry.hpp"

namespace livemap::edge {

const SizeRange& size_range(ObjectClass c) {
  static const std::array<SizeRange, kObjectClassCount> ranges = [] {
    std::array<SizeRange, kObjectClassCount> r{};
    r[static_cast<std::size_t>(ObjectClass::kUnknown)] = {0.4, 6.0, 0.2, 20.0, 0.1};
    r[static_cast<std::size_t>(ObjectClass::kPerson)] = {1.0, 2.4, 0.25, 1.4, 0.2};
    r[static_cast<std::size_t>(ObjectClass::kBicycle)] = {0.8, 2.6, 0.3, 2.5, 0.25};
    r[static_cast<std::size_t>(ObjectClass::kMotorcycle)] = {0.8, 2.6, 0.3, 3.0, 0.25};
    // Seen from a pole, a vehicle's box rises over its roof to the far side: its "height"
    // at the foot's depth is more than the roof's.
    r[static_cast<std::size_t>(ObjectClass::kCar)] = {0.6, 6.0, 1.2, 7.0, 0.4};
    r[static_cast<std::size_t>(ObjectClass::kBus)] = {1.5, 10.0, 2.0, 20.0, 0.4};
    r[static_cast<std::size_t>(ObjectClass::kTruck)] = {1.2, 10.0, 1.6, 20.0, 0.4};
    return r;
  }();
  return ranges[static_cast<std::size_t>(c)];
}

std::string_view to_string(SizeVerdict v) {
  switch (v) {
    case SizeVerdict::kPlausible: return "plausible";
    case SizeVerdict::kTooShort: return "too short";
    case SizeVerdict::kTooTall: return "too tall";
    case SizeVerdict::kTooNarrow: return "too narrow";
    case SizeVerdict::kTooWide: return "too wide";
    case SizeVerdict::kCutByBorder: return "cut by the image border";
    case SizeVerdict::kOffGround: return "foot point off the ground";
  }
  return "?";
}

std::optional<double> SizePrior::expected_height_px(double u, double v, double height_m) const {
  if (!camera_) return std::nullopt;
  const auto foot = lut_.lookup(u, v);
  if (!foot) return std::nullopt;
  const auto head = camera_->project(*foot + Eigen::Vector3d(0, 0, height_m));
  if (!head) return std::nullopt;
  return v - head->y();
}

std::optional<double> SizePrior::ground_width_m(double u, double v, double px) const {
  const auto a = lut_.lookup(u - px / 2, v), b = lut_.lookup(u + px / 2, v);
  if (!a || !b) return std::nullopt;
  return (*a - *b).head<2>().norm();
}

SizeVerdict SizePrior::check(const Detection& d) const {
  const SizeRange& r = size_range(d.object_class);
  const auto& b = d.box;
  const double u = b.left + b.width / 2 - 0.5, v = b.top + b.height - 0.5;
  const auto foot = lut_.lookup(u, v);
  if (!foot) return SizeVerdict::kOffGround;
  const bool at_border = b.left <= 2 || b.left + b.width >= image_.width - 2;
  if (at_border && b.height > 0 && b.width / b.height < r.min_aspect) return SizeVerdict::kCutByBorder;
  double width_m = 0;
  if (camera_) {
    const auto g = geo::measure_object_at(*camera_, *foot, b);
    if (!g) return SizeVerdict::kOffGround;
    // A box reaching the top of the image may hold only the lower part of a tall object.
    if (g->height_m < r.min_height_m && b.top > 2) return SizeVerdict::kTooShort;
    if (g->height_m > r.max_height_m) return SizeVerdict::kTooTall;
    width_m = g->width_m;
  } else {
    const auto w = ground_width_m(u, v, b.width);
    if (!w) return SizeVerdict::kOffGround;
    width_m = *w;
  }
  if (width_m > r.max_width_m) return SizeVerdict::kTooWide;
  if (width_m < r.min_width_m && !at_border) return SizeVerdict::kTooNarrow;
  return SizeVerdict::kPlausible;
}

void SizePrior::apply(std::vector<Detection>& detections, SizeVerdictCounts* dropped) const {
  std::erase_if(detections, [&](const Detection& d) {
    const SizeVerdict v = check(d);
    if (v != SizeVerdict::kPlausible && dropped) ++(*dropped)[static_cast<std::size_t>(v)];
    return v != SizeVerdict::kPlausible;
  });
}

}  // namespace livemap::edge
