// Planar polygon tests shared by the edge (segment polygons) and the hub (districts).
#pragma once

#include <vector>

#include <Eigen/Core>

namespace livemap::geo {

// Even–odd rule on a ring given without its closing point (a closing duplicate does no harm).
bool point_in_polygon(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& ring);
// Distance from p to the ring's boundary, negative inside (even–odd); +inf for fewer than 3 points.
double signed_distance_to_ring(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& ring);
// Area enclosed by the ring (shoelace), positive counter-clockwise.
double signed_area(const std::vector<Eigen::Vector2d>& ring);

}  // namespace livemap::geo
