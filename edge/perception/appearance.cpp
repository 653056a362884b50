#include "edge/perception/appearance.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace livemap::edge {

Appearance describe_appearance(const cv::Mat& bgr, const geo::BoxPx& box) {
  Appearance a;
  // The middle 60 % of the columns; the upper part 15-50 % of the height (below the head),
  // the lower 55-90 % (above the feet and their shadow).
  const double x0 = box.left + 0.2 * box.width, x1 = box.left + 0.8 * box.width;
  const std::array<std::pair<double, double>, Appearance::kParts> rows = {{{0.15, 0.50}, {0.55, 0.90}}};
  const cv::Rect image(0, 0, bgr.cols, bgr.rows);
  cv::Mat hsv;
  for (int part = 0; part < Appearance::kParts; ++part) {
    const auto [r0, r1] = rows[static_cast<std::size_t>(part)];
    const cv::Rect r = cv::Rect(cv::Point(static_cast<int>(std::lround(x0)), static_cast<int>(std::lround(box.top + r0 * box.height))),
                                cv::Point(static_cast<int>(std::lround(x1)), static_cast<int>(std::lround(box.top + r1 * box.height)))) &
                       image;
    if (r.width < 3 || r.height < 3) return Appearance{};
    cv::cvtColor(bgr(r), hsv, cv::COLOR_BGR2HSV);
    float* bins = a.bins.data() + part * Appearance::kPartBins;
    double total = 0;
    for (int y = 0; y < hsv.rows; ++y) {
      const auto* p = hsv.ptr<cv::Vec3b>(y);
      for (int x = 0; x < hsv.cols; ++x) {
        // OpenCV's 8-bit hue runs 0-179. Grey pixels (low saturation) have no reliable hue:
        // they fall in the lowest saturation bin whatever their hue.
        const int h = std::min(Appearance::kHueBins - 1, p[x][0] * Appearance::kHueBins / 180);
        const int s = std::min(Appearance::kSaturationBins - 1, p[x][1] * Appearance::kSaturationBins / 256);
        bins[(s == 0 ? 0 : h) * Appearance::kSaturationBins + s] += 1.0F;
        total += 1;
      }
    }
    for (int k = 0; k < Appearance::kPartBins; ++k) bins[k] = static_cast<float>(bins[k] / total);
  }
  a.valid = true;
  return a;
}

double appearance_distance(const Appearance& a, const Appearance& b) {
  if (!a.valid || !b.valid) return 0;
  double sum = 0;
  for (int part = 0; part < Appearance::kParts; ++part) {
    double bc = 0;
    for (int k = 0; k < Appearance::kPartBins; ++k) {
      const std::size_t i = static_cast<std::size_t>(part * Appearance::kPartBins + k);
      bc += std::sqrt(static_cast<double>(a.bins[i]) * b.bins[i]);
    }
    sum += std::sqrt(std::max(0.0, 1.0 - std::min(1.0, bc)));
  }
  return sum / Appearance::kParts;
}

void blend_appearance(Appearance& track, const Appearance& seen, double rate) {
  if (!seen.valid) return;
  if (!track.valid) {
    track = seen;
    return;
  }
  for (std::size_t i = 0; i < track.bins.size(); ++i) {
    track.bins[i] = static_cast<float>((1 - rate) * track.bins[i] + rate * seen.bins[i]);
  }
}

}  // namespace livemap::edge
