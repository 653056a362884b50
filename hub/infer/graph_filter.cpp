#include "hub/infer/graph_filter.hpp"

#include <cmath>

namespace livemap::hub::infer {

GraphFilter::GraphFilter(int nodes, std::vector<Relation> relations, double q_per_h, int carried)
    : n_(nodes), carried_(carried < 0 ? nodes : std::min(carried, nodes)), relations_(std::move(relations)), q_per_h_(q_per_h) {
  // The relations' part of J never changes: assemble it once, with every diagonal entry
  // present so each window only adds to the diagonal.
  GaussianModel model(n_);
  for (const Relation& r : relations_) model.add_linear(r.vars, r.coeffs, 0.0, r.variance);
  std::vector<Eigen::Triplet<double>> t;
  const auto J = model.information_matrix();
  for (int k = 0; k < J.outerSize(); ++k) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(J, k); it; ++it) t.emplace_back(it.row(), it.col(), it.value());
  }
  for (int i = 0; i < n_; ++i) t.emplace_back(i, i, 0.0);
  relations_J_.resize(n_, n_);
  relations_J_.setFromTriplets(t.begin(), t.end());
  relations_J_.makeCompressed();
  diagonal_slot_.resize(static_cast<std::size_t>(n_));
  for (int i = 0; i < n_; ++i) diagonal_slot_[static_cast<std::size_t>(i)] = &relations_J_.coeffRef(i, i) - relations_J_.valuePtr();
}

void GraphFilter::reset() { state_.reset(); }

Result<FilterStep> GraphFilter::step(double dt_h, const std::vector<Observation>& observations,
                                     const std::vector<double>& background_mean, const std::vector<double>& background_var,
                                     SolveMethod method, bool variances) {
  GaussianModel model(n_);  // the window's unary factors
  if (state_ && std::isfinite(q_per_h_)) {
    const double q = q_per_h_ * std::max(0.0, dt_h);
    for (int i = 0; i < carried_; ++i) {
      const double p = state_->variance[i] + q;
      if (p > 0 && std::isfinite(p) && std::isfinite(state_->mean[i])) model.add_unary(i, state_->mean[i], 1.0 / p);
    }
  }
  for (int i = 0; i < n_ && i < static_cast<int>(background_var.size()); ++i) {
    const double v = background_var[i];
    if (v > 0 && std::isfinite(v) && std::isfinite(background_mean[i])) model.add_unary(i, background_mean[i], 1.0 / v);
  }
  FilterStep out;
  out.observed.assign(static_cast<std::size_t>(n_), false);
  for (const Observation& o : observations) {
    if (o.var < 0 || o.var >= n_ || !std::isfinite(o.value) || !(o.variance > 0)) continue;
    model.add_unary(o.var, o.value, 1.0 / o.variance);
    out.observed[static_cast<std::size_t>(o.var)] = true;
  }
  const Eigen::VectorXd& unary = model.diagonal();
  const auto& h = model.information_vector();
  if (method == SolveMethod::kBeliefPropagation) {
    GabpResult bp = solve_factor_gabp(n_, relations_, unary, h, {.max_iterations = 500, .tolerance = 1e-6, .damping = 0.0});
    out.bp_iterations = bp.iterations;
    if (bp.converged) {
      out.state = std::move(bp.marginals);
      out.used_bp = true;
    } else {
      out.fell_back = true;
    }
  }
  if (!out.used_bp) {
    // J = the relations' fixed part plus this window's unary precisions on the diagonal.
    Eigen::SparseMatrix<double> J = relations_J_;
    for (int i = 0; i < n_; ++i) J.valuePtr()[diagonal_slot_[static_cast<std::size_t>(i)]] += unary[i];
    auto exact = exact_.solve(J, h, variances);
    if (!exact) return std::move(exact).error();
    out.state = std::move(*exact);
  }
  if (out.state.variance.size() != n_) {
    // Without variances the filter carries the predicted ones (it stays consistent, if loose).
    Eigen::VectorXd v(n_);
    for (int i = 0; i < n_; ++i) v[i] = state_ ? state_->variance[i] : 1e6;
    out.state.variance = v;
  }
  state_ = out.state;
  return out;
}

}  // namespace livemap::hub::infer
