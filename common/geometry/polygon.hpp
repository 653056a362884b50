// Planar polygon tests shared by the edge (segment polygons) and the hub (districts).
#pragma once

#include <vector>

#include <Eigen/Core>

namespace livemap::geo {

// Even–odd rule on a ring given without its closing point (a closing duplicate does no harm).
bool point_in_polygon(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& ring);

}  // namespace livemap::geo
