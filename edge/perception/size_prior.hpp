// What size an object of each class can have, checked through the camera's calibration (seed
// 002 §4.4): a box whose foot point, height and width on the ground are impossible for its
// class is not one whole object of that class. A person is 1.5–1.9 m tall; a detector's box
// of one is 1.0–2.4 m (box noise, children, a raised arm) and 0.25–1.4 m wide at its depth.
// A box cut by the image's left or right edge and narrower than its class ever is (width over
// height) shows part of a body whose foot point would be wrong: it is dropped too.
//
// With a pose (`camera`), heights and widths are measured as geo::measure_object_at does.
// Calibrated by a homography alone, only the width along the ground is known (the table's
// points under the box's lower corners), so only that is checked.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include <opencv2/core/types.hpp>

#include "common/geometry/camera.hpp"
#include "common/geometry/lut.hpp"
#include "edge/perception/detection.hpp"

namespace livemap::edge {

struct SizeRange {
  double min_height_m = 0, max_height_m = 0;  // of the box at the foot's depth
  double min_width_m = 0, max_width_m = 0;
  double min_aspect = 0;                      // box width over height, of a whole object
};

// The range of a class; kUnknown (motion blobs, not yet classified) spans all classes.
const SizeRange& size_range(ObjectClass c);

enum class SizeVerdict { kPlausible, kTooShort, kTooTall, kTooNarrow, kTooWide, kCutByBorder, kOffGround };
inline constexpr std::size_t kSizeVerdictCount = 7;
// Detections per verdict, indexed by SizeVerdict.
using SizeVerdictCounts = std::array<uint64_t, kSizeVerdictCount>;
std::string_view to_string(SizeVerdict v);

class SizePrior {
 public:
  // `camera` may be null (homography calibration). Both must outlive the prior.
  SizePrior(const geo::CameraModel* camera, const geo::GeoLut& lut, cv::Size image) : camera_(camera), lut_(lut), image_(image) {}

  SizeVerdict check(const Detection& d) const;
  // Drops implausible detections; counts per verdict are added to `dropped` when given.
  void apply(std::vector<Detection>& detections, SizeVerdictCounts* dropped = nullptr) const;

  // The height in pixels of an upright object `height_m` tall standing at foot pixel (u, v);
  // nullopt without a pose or where the pixel has no ground.
  std::optional<double> expected_height_px(double u, double v, double height_m) const;
  // The width in metres along the ground of `px` pixels at foot pixel (u, v).
  std::optional<double> ground_width_m(double u, double v, double px) const;

 private:
  const geo::CameraModel* camera_;
  const geo::GeoLut& lut_;
  cv::Size image_;
};

}  // namespace livemap::edge
