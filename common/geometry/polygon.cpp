#include "common/geometry/polygon.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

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

double signed_distance_to_ring(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& ring) {
  if (ring.size() < 3) return std::numeric_limits<double>::infinity();
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const Eigen::Vector2d ab = ring[i] - ring[j];
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((p - ring[j]).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (ring[j] + t * ab - p).squaredNorm());
  }
  const double d = std::sqrt(best);
  return point_in_polygon(p, ring) ? -d : d;
}

double signed_area(const std::vector<Eigen::Vector2d>& ring) {
  double a = 0;
  for (std::size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) a += ring[j].x() * ring[i].y() - ring[i].x() * ring[j].y();
  return ring.size() < 3 ? 0.0 : a / 2;
}

}  // namespace livemap::geo
