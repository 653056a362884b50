#include "common/geometry/polygon.hpp"

namespace livemap::geo {

bool point_in_polygon(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& ring) {
  bool inside = false;
  if (ring.size() < 3) return false;
  for (std::size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const auto& a = ring[i];
    const auto& b = ring[j];
    if ((a.y() > p.y()) != (b.y() > p.y()) && p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x()) inside = !inside;
  }
  return inside;
}

}  // namespace livemap::geo
