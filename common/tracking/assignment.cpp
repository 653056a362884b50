#include "common/tracking/assignment.hpp"

#include <algorithm>
#include <cmath>

namespace livemap::track {
namespace {

// Rows ≤ columns; every row is assigned (forbidden pairs carry a large finite cost here and
// are removed by the caller).
std::vector<int> hungarian(const Eigen::MatrixXd& a) {
  const int n = static_cast<int>(a.rows()), m = static_cast<int>(a.cols());
  const double inf = std::numeric_limits<double>::infinity();
  // 1-based potentials and matching, column 0 is the virtual start.
  std::vector<double> u(n + 1, 0), v(m + 1, 0), minv(m + 1);
  std::vector<int> p(m + 1, 0), way(m + 1, 0);
  std::vector<char> used(m + 1);
  for (int i = 1; i <= n; ++i) {
    p[0] = i;
    int j0 = 0;
    std::fill(minv.begin(), minv.end(), inf);
    std::fill(used.begin(), used.end(), 0);
    do {
      used[j0] = 1;
      const int i0 = p[j0];
      double delta = inf;
      int j1 = 0;
      for (int j = 1; j <= m; ++j) {
        if (used[j]) continue;
        const double cur = a(i0 - 1, j - 1) - u[i0] - v[j];
        if (cur < minv[j]) minv[j] = cur, way[j] = j0;
        if (minv[j] < delta) delta = minv[j], j1 = j;
      }
      for (int j = 0; j <= m; ++j) {
        if (used[j]) {
          u[p[j]] += delta;
          v[j] -= delta;
        } else {
          minv[j] -= delta;
        }
      }
      j0 = j1;
    } while (p[j0] != 0);
    do {
      const int j1 = way[j0];
      p[j0] = p[j1];
      j0 = j1;
    } while (j0 != 0);
  }
  std::vector<int> row_to_col(n, -1);
  for (int j = 1; j <= m; ++j) {
    if (p[j] != 0) row_to_col[p[j] - 1] = j - 1;
  }
  return row_to_col;
}

}  // namespace

std::vector<std::pair<int, int>> solve_assignment(const Eigen::MatrixXd& cost, double forbidden) {
  std::vector<std::pair<int, int>> out;
  if (cost.rows() == 0 || cost.cols() == 0) return out;
  // Forbidden pairs get a cost larger than any sum of allowed ones, so that the optimum never
  // trades an allowed pair for a forbidden one.
  double worst = 0;
  for (Eigen::Index i = 0; i < cost.rows(); ++i) {
    for (Eigen::Index j = 0; j < cost.cols(); ++j) {
      const double c = cost(i, j);
      if (std::isfinite(c) && c < forbidden) worst = std::max(worst, std::fabs(c));
    }
  }
  const double big = (worst + 1) * static_cast<double>(std::max(cost.rows(), cost.cols()) + 1) * 2;
  const bool transpose = cost.rows() > cost.cols();
  Eigen::MatrixXd a = transpose ? Eigen::MatrixXd(cost.transpose()) : cost;
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    for (Eigen::Index j = 0; j < a.cols(); ++j) {
      if (!std::isfinite(a(i, j)) || a(i, j) >= forbidden) a(i, j) = big;
    }
  }
  const auto match = hungarian(a);
  for (int r = 0; r < static_cast<int>(match.size()); ++r) {
    const int c = match[static_cast<std::size_t>(r)];
    if (c < 0) continue;
    const int row = transpose ? c : r, col = transpose ? r : c;
    const double original = cost(row, col);
    if (std::isfinite(original) && original < forbidden) out.emplace_back(row, col);
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace livemap::track
