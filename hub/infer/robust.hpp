// Small robust statistics shared by the fits in hub/infer.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace livemap::hub::infer {

// The median (upper median for even sizes); NaN for none.
inline double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace livemap::hub::infer
