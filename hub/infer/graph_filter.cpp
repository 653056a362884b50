#include "hub/infer/graph_filter.hpp"

#include <cmath>
#include <limits>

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

void GraphFilter::reset() {
  state_.reset();
  evidence_.reset();
}

PreparedWindow GraphFilter::prepare(double dt_h, const std::vector<Observation>& observations,
                                    const std::vector<double>& background_mean, const std::vector<double>& background_var) const {
  GaussianModel model(n_);  // the window's unary factors
  // What a carried node knows by itself — its background and its own observations, filtered
  // over time — is kept apart from what the relations add. Each window predicts that
  // evidence forward, folds in the window's observations, and only then joins it with the
  // relations. Carrying the posterior instead would apply every relation (and every
  // background) once more per window: over an hour of windows the network grows certain of
  // the prior and no camera can move it.
  //
  // The prediction reverts towards the background as an Ornstein–Uhlenbeck process whose
  // stationary variance is the background's and whose diffusion is q; without a background
  // it is the plain random walk.
  std::vector<double> ev_m(static_cast<std::size_t>(n_), 0.0), ev_p(static_cast<std::size_t>(n_), 0.0);  // mean, precision
  auto has_bg = [&](int i) {
    return i < static_cast<int>(background_var.size()) && background_var[i] > 0 && std::isfinite(background_var[i]) &&
           std::isfinite(background_mean[i]);
  };
  for (int i = 0; i < n_; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (i < carried_ && evidence_ && std::isfinite(q_per_h_) && evidence_->variance[i] > 0 && std::isfinite(evidence_->variance[i])) {
      const double dt = std::max(0.0, dt_h);
      double m = evidence_->mean[i], p = evidence_->variance[i] + q_per_h_ * dt;
      if (has_bg(i) && q_per_h_ > 0) {
        const double a = std::exp(-dt / (2.0 * background_var[i] / q_per_h_));
        m = a * evidence_->mean[i] + (1 - a) * background_mean[i];
        p = a * a * evidence_->variance[i] + (1 - a * a) * background_var[i];
      }
      if (p > 0 && std::isfinite(p) && std::isfinite(m)) ev_m[k] = m, ev_p[k] = 1.0 / p;
    } else if (has_bg(i)) {
      ev_m[k] = background_mean[i];
      ev_p[k] = 1.0 / background_var[i];
    }
  }
  PreparedWindow w;
  w.observed.assign(static_cast<std::size_t>(n_), false);
  for (const Observation& o : observations) {
    if (o.var < 0 || o.var >= n_ || !std::isfinite(o.value) || !(o.variance > 0)) continue;
    const auto k = static_cast<std::size_t>(o.var);
    const double weight = 1.0 / o.variance;
    ev_m[k] = (ev_m[k] * ev_p[k] + o.value * weight) / (ev_p[k] + weight);
    ev_p[k] += weight;
    w.observed[k] = true;
  }
  w.evidence.mean = Eigen::VectorXd::Zero(n_);
  w.evidence.variance = Eigen::VectorXd::Constant(n_, std::numeric_limits<double>::infinity());
  for (int i = 0; i < n_; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (ev_p[k] <= 0) continue;
    model.add_unary(i, ev_m[k], ev_p[k]);
    w.evidence.mean[i] = ev_m[k];
    w.evidence.variance[i] = 1.0 / ev_p[k];
  }
  w.unary = model.diagonal();
  w.h = model.information_vector();
  // J = the relations' fixed part plus this window's unary precisions on the diagonal.
  w.J = relations_J_;
  for (int i = 0; i < n_; ++i) w.J.valuePtr()[diagonal_slot_[static_cast<std::size_t>(i)]] += w.unary[i];
  return w;
}

void GraphFilter::commit(PreparedWindow window, Marginals state) {
  if (state.variance.size() != n_) {
    // Without variances the filter carries the predicted ones (it stays consistent, if loose).
    Eigen::VectorXd v(n_);
    for (int i = 0; i < n_; ++i) v[i] = state_ ? state_->variance[i] : 1e6;
    state.variance = v;
  }
  state_ = std::move(state);
  evidence_ = std::move(window.evidence);
}

Result<FilterStep> GraphFilter::step(double dt_h, const std::vector<Observation>& observations,
                                     const std::vector<double>& background_mean, const std::vector<double>& background_var,
                                     SolveMethod method, bool variances) {
  PreparedWindow w = prepare(dt_h, observations, background_mean, background_var);
  FilterStep out;
  out.observed = w.observed;
  if (method == SolveMethod::kBeliefPropagation) {
    GabpResult bp = solve_factor_gabp(n_, relations_, w.unary, w.h, {.max_iterations = 500, .tolerance = 1e-6, .damping = 0.0});
    out.bp_iterations = bp.iterations;
    if (bp.converged) {
      out.state = std::move(bp.marginals);
      out.used_bp = true;
    } else {
      out.fell_back = true;
    }
  }
  if (!out.used_bp) {
    auto exact = exact_.solve(w.J, w.h, variances);
    if (!exact) return std::move(exact).error();
    out.state = std::move(*exact);
  }
  commit(std::move(w), out.state);
  out.state = *state_;
  return out;
}

}  // namespace livemap::hub::infer
