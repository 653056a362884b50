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
// pairs (row, column) of an assignment with as many allowed pairs as there can be and, of
// those, the one of least cost; a row or column is left out rather than matched to a
// forbidden partner. To minimise the cost alone (a pair may be left out to let a cheaper one
// in, as in a maximum-weight matching), give the pairs that should rather stay apart a cost of
// 0 and the others a negative one, instead of forbidding them.
std::vector<std::pair<int, int>> solve_assignment(const Eigen::MatrixXd& cost,
                                                  double forbidden = std::numeric_limits<double>::infinity());

}  // namespace livemap::track
