// Minimum-cost linear assignment of tracks to detections. Written here because none of the
// project's libraries exposes one (OpenCV keeps its Hungarian solver internal to the shape
// module; dlib would be a large dependency for one function): the shortest-augmenting-path
// form of the Hungarian method (Jonker–Volgenant), O(n²m) for an n×m matrix.
#pragma once

#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace livemap::track {

// Costs at or above `forbidden` (for example +inf, or a gate) are never assigned. Returns the
// pairs (row, column) of a minimum-cost assignment among the allowed pairs; a row or column
// is left out rather than matched to a forbidden partner.
std::vector<std::pair<int, int>> solve_assignment(const Eigen::MatrixXd& cost,
                                                  double forbidden = std::numeric_limits<double>::infinity());

}  // namespace livemap::track
