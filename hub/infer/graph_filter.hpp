// A Kalman filter on a graph for one scalar quantity per node (a segment's flow, or its
// speed, or a sensor's reading). Between windows every node's value is a Gaussian random
// walk (variance grows by q·Δt); at each window the predicted values meet the graph's
// spatial factors (fixed linear relations between nodes, seed 000 §5.3.2), a weak
// background prior per node (a time-of-day profile, or the network's current level) and the
// window's observations, and the posterior is solved exactly (sparse Cholesky with exact
// marginal variances) or by Gaussian belief propagation on the factor graph with the exact
// solve as fallback.
//
// Approximation, stated: between windows the filter keeps each node's marginal mean and
// variance, not the joint covariance (a dense n×n matrix is out of reach at city scale), so
// correlations the spatial factors induce are rebuilt every window from the factors rather
// than carried. With q → ∞ the filter reduces to the per-instant spatial model.
// Pure: no I/O, no clocks; time enters as the step length.
#pragma once

#include <limits>
#include <optional>
#include <vector>

#include "hub/infer/gaussian.hpp"

namespace livemap::hub::infer {

struct Observation {
  int var = 0;
  double value = 0;
  double variance = 1;
};

enum class SolveMethod { kExact, kBeliefPropagation };

struct FilterStep {
  Marginals state;
  std::vector<bool> observed;  // per node: an observation entered this window
  bool used_bp = false;        // belief propagation converged: its means, and its variances (exact on trees, approximate on loops)
  bool fell_back = false;      // belief propagation did not converge; the exact solve was used
  int bp_iterations = 0;
};

// One window's model before it is solved: J and h of the relations and the window's unary
// factors, and what each node knows by itself (kept as the filter's evidence on commit).
struct PreparedWindow {
  Eigen::SparseMatrix<double> J;
  Eigen::VectorXd h;
  Eigen::VectorXd unary;  // J's unary part (the diagonal the relations do not give)
  Marginals evidence;
  std::vector<bool> observed;
};

class GraphFilter {
 public:
  // q_per_h: random-walk variance added per hour; infinity makes every window independent.
  // Only the first `carried` nodes (all when negative) carry their value between windows;
  // the rest are auxiliary, fixed by the relations in each window.
  GraphFilter(int nodes, std::vector<Relation> relations, double q_per_h, int carried = -1);

  int size() const { return n_; }
  // Advances by dt_h hours and takes the window's observations. background: per node a mean
  // and variance (variance ≤ 0 or NaN: none for that node). Fails only if the model is
  // degenerate (a node nothing constrains).
  Result<FilterStep> step(double dt_h, const std::vector<Observation>& observations, const std::vector<double>& background_mean,
                          const std::vector<double>& background_var, SolveMethod method = SolveMethod::kExact,
                          bool variances = true);
  // step() in two halves, for a solver outside the filter (a district's share of a city):
  // the window's model, and the posterior that solved it.
  PreparedWindow prepare(double dt_h, const std::vector<Observation>& observations, const std::vector<double>& background_mean,
                         const std::vector<double>& background_var) const;
  void commit(PreparedWindow window, Marginals state);
  const std::vector<Relation>& relations() const { return relations_; }
  void reset();
  const std::optional<Marginals>& last() const { return state_; }
  // What each node knows by itself after the last window (mean, variance; +inf: nothing).
  const std::optional<Marginals>& evidence() const { return evidence_; }
  void set_evidence(Marginals evidence) { evidence_ = std::move(evidence); }

 private:
  int n_, carried_;
  std::vector<Relation> relations_;
  double q_per_h_;
  std::optional<Marginals> state_;
  std::optional<Marginals> evidence_;  // per node: its own background and observations, filtered (see step)
  ExactSolver exact_;
  Eigen::SparseMatrix<double> relations_J_;
  std::vector<std::ptrdiff_t> diagonal_slot_;
};

}  // namespace livemap::hub::infer
