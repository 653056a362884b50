#include "hub/infer/partition.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <fmt/format.h>

namespace livemap::hub::infer {

Result<SchurMessage> PartSolver::eliminate(const Eigen::SparseMatrix<double>& J, const Eigen::VectorXd& h,
                                           const std::vector<VarRole>& roles, const std::vector<std::string>& keys, bool variances) {
  const int n = static_cast<int>(J.rows());
  if (J.cols() != n || h.size() != n || static_cast<int>(roles.size()) != n || static_cast<int>(keys.size()) != n) {
    return make_error(ErrorCode::kInvalidArgument, "part: the information matrix, vector, roles and keys differ in size");
  }
  variances_ = variances;
  Eigen::SparseMatrix<double> Jc = J;
  Jc.makeCompressed();
  const bool same = n == n_ && outer_.size() == static_cast<std::size_t>(n + 1) &&
                    std::equal(outer_.begin(), outer_.end(), Jc.outerIndexPtr()) && inner_.size() == static_cast<std::size_t>(Jc.nonZeros()) &&
                    std::equal(inner_.begin(), inner_.end(), Jc.innerIndexPtr());
  if (!same) {
    // The factor's order: the interior in AMD order, then the separator.
    n_ = n;
    std::vector<int> interior, separator, local(static_cast<std::size_t>(n), -1);
    keys_.clear();
    for (int i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (roles[k] == VarRole::kInterior) {
        local[k] = static_cast<int>(interior.size());
        interior.push_back(i);
      } else if (roles[k] == VarRole::kSeparator) {
        if (keys[k].empty()) return make_error(ErrorCode::kInvalidArgument, fmt::format("part: separator variable {} has no key", i));
        separator.push_back(i);
      }
    }
    nI_ = static_cast<int>(interior.size());
    nS_ = static_cast<int>(separator.size());
    std::vector<Eigen::Triplet<double>> tII;
    for (int c = 0; c < n; ++c) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(Jc, c); it; ++it) {
        const auto r = static_cast<std::size_t>(it.row()), col = static_cast<std::size_t>(it.col());
        const VarRole a = roles[r], b = roles[col];
        if ((a == VarRole::kUnused) != (b == VarRole::kUnused) && it.value() != 0) {
          return make_error(ErrorCode::kInvalidArgument, fmt::format("part: unused variable {} touches {}", a == VarRole::kUnused ? r : col,
                                                                     a == VarRole::kUnused ? col : r));
        }
        if (a == VarRole::kInterior && b == VarRole::kInterior) tII.emplace_back(local[r], local[col], 1.0);
      }
    }
    at_.assign(static_cast<std::size_t>(n), -1);
    if (nI_ > 0) {
      Eigen::SparseMatrix<double> pattern(nI_, nI_);
      pattern.setFromTriplets(tII.begin(), tII.end());
      Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> pinv;
      Eigen::AMDOrdering<int> amd;
      amd(pattern, pinv);
      const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> perm = pinv.inverse();
      for (int i = 0; i < nI_; ++i) at_[static_cast<std::size_t>(interior[static_cast<std::size_t>(i)])] = perm.indices()[i];
    }
    for (int s = 0; s < nS_; ++s) {
      at_[static_cast<std::size_t>(separator[static_cast<std::size_t>(s)])] = nI_ + s;
      keys_.push_back(keys[static_cast<std::size_t>(separator[static_cast<std::size_t>(s)])]);
    }
    outer_.assign(Jc.outerIndexPtr(), Jc.outerIndexPtr() + n + 1);
    inner_.assign(Jc.innerIndexPtr(), Jc.innerIndexPtr() + Jc.nonZeros());
  }
  const int nu = nI_ + nS_;
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(static_cast<std::size_t>(Jc.nonZeros()));
  for (int c = 0; c < n; ++c) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(Jc, c); it; ++it) {
      const int r = at_[static_cast<std::size_t>(it.row())], col = at_[static_cast<std::size_t>(c)];
      if (r >= 0 && col >= 0) t.emplace_back(r, col, it.value());
    }
  }
  // The trailing block is dense in the factor: every entry present, so its pattern does not
  // depend on which separators happen to couple in J.
  for (int a = nI_; a < nu; ++a) {
    for (int b = nI_; b < nu; ++b) t.emplace_back(a, b, 0.0);
  }
  Eigen::SparseMatrix<double> Jp(nu, nu);
  Jp.setFromTriplets(t.begin(), t.end());
  Jp.makeCompressed();
  hp_.resize(nu);
  for (int i = 0; i < n; ++i) {
    if (at_[static_cast<std::size_t>(i)] >= 0) hp_[at_[static_cast<std::size_t>(i)]] = h[i];
  }
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>> ldlt(Jp);
  if (ldlt.info() != Eigen::Success) return make_error(ErrorCode::kInvalidArgument, "part: the information matrix is not positive definite");
  D_ = ldlt.vectorD();
  for (int i = 0; i < nu; ++i) {
    if (!(D_[i] > 0)) return make_error(ErrorCode::kInvalidArgument, "part: the information matrix is not positive definite (a variable no factor constrains?)");
  }
  L_ = ldlt.matrixL().nestedExpression();
  // S = L_SS D_S L_SSᵀ and g = L_SS y_S, y = L⁻¹ P h.
  Eigen::MatrixXd Lss = Eigen::MatrixXd::Identity(nS_, nS_);
  for (int c = nI_; c < nu; ++c) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(L_, c); it; ++it) {
      if (it.row() > c) Lss(it.row() - nI_, c - nI_) = it.value();
    }
  }
  const Eigen::VectorXd y = L_.triangularView<Eigen::UnitLower>().solve(hp_);
  S_ = Lss * D_.tail(nS_).asDiagonal() * Lss.transpose();
  S_ = 0.5 * (S_ + S_.transpose());
  g_ = Lss * y.tail(nS_);
  return SchurMessage{keys_, S_, g_};
}

Result<Marginals> PartSolver::complete(const SeparatorBelief& belief) const {
  const int nu = nI_ + nS_;
  std::map<std::string, int> pos;
  for (std::size_t i = 0; i < belief.keys.size(); ++i) pos[belief.keys[i]] = static_cast<int>(i);
  std::vector<int> from(static_cast<std::size_t>(nS_));
  for (int s = 0; s < nS_; ++s) {
    auto it = pos.find(keys_[static_cast<std::size_t>(s)]);
    if (it == pos.end()) return make_error(ErrorCode::kInvalidArgument, "part: the separator belief lacks " + keys_[static_cast<std::size_t>(s)]);
    from[static_cast<std::size_t>(s)] = it->second;
  }
  Eigen::VectorXd xS(nS_);
  Eigen::MatrixXd cS(nS_, nS_);
  for (int a = 0; a < nS_; ++a) {
    xS[a] = belief.mean[from[static_cast<std::size_t>(a)]];
    for (int b = 0; b < nS_; ++b) cS(a, b) = belief.cov(from[static_cast<std::size_t>(a)], from[static_cast<std::size_t>(b)]);
  }
  // The posterior's factor: L and D with the trailing block replaced by the factor of Σ_S⁻¹,
  // the posterior's information vector with the rest of the city's Σ_S⁻¹ μ_S − g added.
  Eigen::SparseMatrix<double> L = L_;
  Eigen::VectorXd D = D_, hpost = hp_;
  if (nS_ > 0) {
    Eigen::LLT<Eigen::MatrixXd> cov_llt(cS);
    if (cov_llt.info() != Eigen::Success) return make_error(ErrorCode::kInvalidArgument, "part: the separator covariance is not positive definite");
    const Eigen::MatrixXd info = cov_llt.solve(Eigen::MatrixXd::Identity(nS_, nS_));
    Eigen::LLT<Eigen::MatrixXd> info_llt(info);
    if (info_llt.info() != Eigen::Success) return make_error(ErrorCode::kInvalidArgument, "part: the separator information is not positive definite");
    const Eigen::MatrixXd C = info_llt.matrixL();  // Σ_S⁻¹ = C Cᵀ = (C diag(c)⁻¹) diag(c²) (…)ᵀ
    for (int c = nI_; c < nu; ++c) {
      const double d = C(c - nI_, c - nI_);
      D[c] = d * d;
      for (Eigen::SparseMatrix<double>::InnerIterator it(L, c); it; ++it) {
        if (it.row() > c) it.valueRef() = C(it.row() - nI_, c - nI_) / d;
      }
    }
    hpost.tail(nS_) += info * xS - g_;
  }
  const Eigen::VectorXd y = L.triangularView<Eigen::UnitLower>().solve(hpost);
  const Eigen::VectorXd z = y.cwiseQuotient(D);
  const Eigen::VectorXd x = L.transpose().triangularView<Eigen::UnitUpper>().solve(z);
  Eigen::VectorXd v;
  if (variances_) v = selected_inverse_diagonal(L, D);
  Marginals out;
  out.mean = Eigen::VectorXd::Zero(n_);
  out.variance = Eigen::VectorXd::Constant(n_, std::numeric_limits<double>::infinity());
  for (int i = 0; i < n_; ++i) {
    const int p = at_[static_cast<std::size_t>(i)];
    if (p < 0) continue;
    out.mean[i] = x[p];
    if (variances_) out.variance[i] = v[p];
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
