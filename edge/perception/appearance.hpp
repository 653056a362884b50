// What a detection looks like, for telling apart people and vehicles that cross or hide: a
// hue-saturation histogram of the upper and of the lower part of the box (the clothes above
// and below the waist; a vehicle's body and its lower half), the box's middle columns only, so
// that little of the background beside a walker gets in.
//
// The privacy rule (README, "Privacy"): a descriptor lives in RAM only, for the lifetime of one
// track on one camera. It is never written to disk, logged, put in a record or compared with
// another camera's. The wire types cannot carry it (tests/common/dds/records_test).
#pragma once

#include <array>

#include <opencv2/core/mat.hpp>

#include "common/geometry/object_geometry.hpp"

namespace livemap::edge {

struct Appearance {
  static constexpr int kHueBins = 8, kSaturationBins = 4, kParts = 2;
  static constexpr int kPartBins = kHueBins * kSaturationBins;
  std::array<float, kPartBins * kParts> bins{};  // each part sums to 1
  bool valid = false;                            // false: the box was too small or off the image
};

// The descriptor of `box` in the BGR frame; invalid for boxes under 6 px across.
Appearance describe_appearance(const cv::Mat& bgr, const geo::BoxPx& box);

// Mean over the parts of the Bhattacharyya distance sqrt(1 − Σ √(p q)): 0 the same look, 1
// nothing in common; 0 when either is invalid (no evidence either way).
double appearance_distance(const Appearance& a, const Appearance& b);

// A track's descriptor after seeing `seen`: a running mean with weight `rate` for the new one
// (the first valid one is taken as it is).
void blend_appearance(Appearance& track, const Appearance& seen, double rate);

}  // namespace livemap::edge
