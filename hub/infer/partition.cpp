#include "hub/infer/partition.hpp"

#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <fmt/format.h>

namespace livemap::hub::infer {

Result<SchurMessage> PartSolver::eliminate(const Eigen::SparseMatrix<double>& J, const Eigen::VectorXd& h,
                                           const std::vector<VarRole>& roles, const std::vector<std::string>& keys, bool variances) {
  n_ = static_cast<int>(J.rows());
  if (J.cols() != n_ || h.size() != n_ || static_cast<int>(roles.size()) != n_ || static_cast<int>(keys.size()) != n_) {
    return make_error(ErrorCode::kInvalidArgument, "part: the information matrix, vector, roles and keys differ in size");
  }
  variances_ = variances;
  // Local positions: interior variables 0..nI−1, separator variables 0..nS−1.
  std::vector<int> at(static_cast<std::size_t>(n_), -1);
  interior_.clear();
  separator_.clear();
  keys_.clear();
  for (int i = 0; i < n_; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (roles[k] == VarRole::kInterior) {
      at[k] = static_cast<int>(interior_.size());
      interior_.push_back(i);
    } else if (roles[k] == VarRole::kSeparator) {
      if (keys[k].empty()) return make_error(ErrorCode::kInvalidArgument, fmt::format("part: separator variable {} has no key", i));
      at[k] = static_cast<int>(separator_.size());
      separator_.push_back(i);
      keys_.push_back(keys[k]);
    }
  }
  const int nI = static_cast<int>(interior_.size()), nS = static_cast<int>(separator_.size());
  std::vector<Eigen::Triplet<double>> tII, tIS;
  Eigen::MatrixXd JSS = Eigen::MatrixXd::Zero(nS, nS);
  for (int c = 0; c < J.outerSize(); ++c) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(J, c); it; ++it) {
      const auto r = static_cast<std::size_t>(it.row()), col = static_cast<std::size_t>(it.col());
      const VarRole a = roles[r], b = roles[col];
      if (a == VarRole::kUnused || b == VarRole::kUnused) {
        if (a != b && it.value() != 0) {
          return make_error(ErrorCode::kInvalidArgument, fmt::format("part: unused variable {} touches {}", a == VarRole::kUnused ? r : col,
                                                                     a == VarRole::kUnused ? col : r));
        }
        continue;
      }
      if (a == VarRole::kInterior && b == VarRole::kInterior) tII.emplace_back(at[r], at[col], it.value());
      else if (a == VarRole::kInterior) tIS.emplace_back(at[r], at[col], it.value());
      else if (b == VarRole::kSeparator) JSS(at[r], at[col]) += it.value();
    }
  }
  Eigen::VectorXd hI(nI), hS(nS);
  for (int i = 0; i < nI; ++i) hI[i] = h[interior_[static_cast<std::size_t>(i)]];
  for (int i = 0; i < nS; ++i) hS[i] = h[separator_[static_cast<std::size_t>(i)]];
  SchurMessage m;
  m.keys = keys_;
  if (nI == 0) {
    B_.resize(0, nS);
    x0_.resize(0);
    v0_.resize(0);
    m.S = JSS;
    m.g = hS;
    return m;
  }
  Eigen::SparseMatrix<double> JII(nI, nI), JIS(nI, nS);
  JII.setFromTriplets(tII.begin(), tII.end());
  JII.makeCompressed();
  JIS.setFromTriplets(tIS.begin(), tIS.end());
  auto inner = solver_.solve(JII, hI, variances);
  if (!inner) return std::move(inner).error().with_context("part interior");
  x0_ = std::move(inner->mean);
  v0_ = std::move(inner->variance);
  B_ = nS > 0 ? solver_.solve_more(Eigen::MatrixXd(JIS)) : Eigen::MatrixXd(nI, 0);
  m.S = JSS - Eigen::MatrixXd(JIS.transpose() * B_);
  m.S = 0.5 * (m.S + m.S.transpose());
  m.g = hS - JIS.transpose() * x0_;
  return m;
}

Result<Marginals> PartSolver::complete(const SeparatorBelief& belief) const {
  const int nI = static_cast<int>(interior_.size()), nS = static_cast<int>(separator_.size());
  std::map<std::string, int> pos;
  for (std::size_t i = 0; i < belief.keys.size(); ++i) pos[belief.keys[i]] = static_cast<int>(i);
  std::vector<int> from(static_cast<std::size_t>(nS));
  for (int s = 0; s < nS; ++s) {
    auto it = pos.find(keys_[static_cast<std::size_t>(s)]);
    if (it == pos.end()) return make_error(ErrorCode::kInvalidArgument, "part: the separator belief lacks " + keys_[static_cast<std::size_t>(s)]);
    from[static_cast<std::size_t>(s)] = it->second;
  }
  Eigen::VectorXd xS(nS);
  Eigen::MatrixXd cS(nS, nS);
  for (int a = 0; a < nS; ++a) {
    xS[a] = belief.mean[from[static_cast<std::size_t>(a)]];
    for (int b = 0; b < nS; ++b) cS(a, b) = belief.cov(from[static_cast<std::size_t>(a)], from[static_cast<std::size_t>(b)]);
  }
  Marginals out;
  out.mean = Eigen::VectorXd::Zero(n_);
  out.variance = Eigen::VectorXd::Constant(n_, std::numeric_limits<double>::infinity());
  for (int s = 0; s < nS; ++s) {
    out.mean[separator_[static_cast<std::size_t>(s)]] = xS[s];
    out.variance[separator_[static_cast<std::size_t>(s)]] = cS(s, s);
  }
  if (nI == 0) return out;
  const Eigen::VectorXd xI = x0_ - B_ * xS;
  Eigen::VectorXd vI;
  if (variances_) {
    vI = v0_;
    if (nS > 0) vI += (B_ * cS).cwiseProduct(B_).rowwise().sum();
  }
  for (int i = 0; i < nI; ++i) {
    const int v = interior_[static_cast<std::size_t>(i)];
    out.mean[v] = xI[i];
    out.variance[v] = variances_ ? vI[i] : std::numeric_limits<double>::quiet_NaN();
  }
  if (!variances_) out.variance.resize(0);
  return out;
}

void SeparatorSystem::add(const SchurMessage& m) {
  for (const std::string& k : m.keys) {
    if (index_.emplace(k, static_cast<int>(keys_.size())).second) keys_.push_back(k);
  }
  owned_.push_back(m);
  solved_ = false;
}

Status SeparatorSystem::solve() {
  const int n = size();
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(n);
  for (const SchurMessage& m : owned_) {
    const int k = static_cast<int>(m.keys.size());
    if (m.S.rows() != k || m.S.cols() != k || m.g.size() != k) return make_error(ErrorCode::kInvalidArgument, "separator: a part's complement is malformed");
    std::vector<int> at(static_cast<std::size_t>(k));
    for (int i = 0; i < k; ++i) at[static_cast<std::size_t>(i)] = index_.at(m.keys[static_cast<std::size_t>(i)]);
    for (int a = 0; a < k; ++a) {
      g[at[static_cast<std::size_t>(a)]] += m.g[a];
      for (int b = 0; b < k; ++b) S(at[static_cast<std::size_t>(a)], at[static_cast<std::size_t>(b)]) += m.S(a, b);
    }
  }
  Eigen::LLT<Eigen::MatrixXd> llt(S);
  if (llt.info() != Eigen::Success) {
    return make_error(ErrorCode::kInvalidArgument, "separator: the summed complements are not positive definite (a part missing?)");
  }
  cov_ = llt.solve(Eigen::MatrixXd::Identity(n, n));
  mean_ = cov_ * g;
  solved_ = true;
  return ok();
}

Result<SeparatorBelief> SeparatorSystem::belief(const std::vector<std::string>& keys) const {
  if (!solved_) return make_error(ErrorCode::kInvalidArgument, "separator: not solved");
  SeparatorBelief b;
  b.keys = keys;
  const int k = static_cast<int>(keys.size());
  std::vector<int> at(static_cast<std::size_t>(k));
  for (int i = 0; i < k; ++i) {
    auto it = index_.find(keys[static_cast<std::size_t>(i)]);
    if (it == index_.end()) return make_error(ErrorCode::kInvalidArgument, "separator: no part sent " + keys[static_cast<std::size_t>(i)]);
    at[static_cast<std::size_t>(i)] = it->second;
  }
  b.mean.resize(k);
  b.cov.resize(k, k);
  for (int a = 0; a < k; ++a) {
    b.mean[a] = mean_[at[static_cast<std::size_t>(a)]];
    for (int c = 0; c < k; ++c) b.cov(a, c) = cov_(at[static_cast<std::size_t>(a)], at[static_cast<std::size_t>(c)]);
  }
  return b;
}

}  // namespace livemap::hub::infer
