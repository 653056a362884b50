#include "hub/infer/gaussian.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <Eigen/SparseCholesky>
#include <fmt/format.h>

namespace livemap::hub::infer {

void GaussianModel::add_unary(int var, double mean, double precision) {
  if (var < 0 || var >= n_ || !(precision > 0) || !std::isfinite(precision) || !std::isfinite(mean)) {
    throw std::invalid_argument(fmt::format("GaussianModel::add_unary: variable {}, mean {}, precision {}", var, mean, precision));
  }
  diag_[var] += precision;
  h_[var] += precision * mean;
  ++factors_;
}

void GaussianModel::add_linear(const std::vector<int>& vars, const std::vector<double>& coeffs, double rhs, double variance) {
  if (vars.size() != coeffs.size() || vars.empty() || !(variance > 0) || !std::isfinite(variance) || !std::isfinite(rhs)) {
    throw std::invalid_argument("GaussianModel::add_linear: mismatched variables and coefficients, or variance not positive");
  }
  const double w = 1.0 / variance;
  for (std::size_t a = 0; a < vars.size(); ++a) {
    if (vars[a] < 0 || vars[a] >= n_ || !std::isfinite(coeffs[a])) throw std::invalid_argument("GaussianModel::add_linear: bad variable or coefficient");
    diag_[vars[a]] += w * coeffs[a] * coeffs[a];
    h_[vars[a]] += w * coeffs[a] * rhs;
    for (std::size_t b = 0; b < vars.size(); ++b) {
      if (a == b) continue;
      if (vars[a] == vars[b]) {
        diag_[vars[a]] += w * coeffs[a] * coeffs[b];
      } else {
        offdiag_.emplace_back(vars[a], vars[b], w * coeffs[a] * coeffs[b]);
      }
    }
  }
  ++factors_;
}

Eigen::SparseMatrix<double> GaussianModel::information_matrix() const {
  std::vector<Eigen::Triplet<double>> t = offdiag_;
  t.reserve(t.size() + n_);
  for (int i = 0; i < n_; ++i) t.emplace_back(i, i, diag_[i]);
  Eigen::SparseMatrix<double> J(n_, n_);
  J.setFromTriplets(t.begin(), t.end());  // duplicates summed
  J.makeCompressed();
  return J;
}

// ---- exact solve ------------------------------------------------------------------------

struct ExactSolver::Impl {
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>> ldlt;
  std::vector<int> outer, inner;  // J's pattern at the last analysis
  bool analysed = false;
};

ExactSolver::ExactSolver() : impl_(std::make_unique<Impl>()) {}
ExactSolver::~ExactSolver() = default;
ExactSolver::ExactSolver(ExactSolver&&) noexcept = default;
ExactSolver& ExactSolver::operator=(ExactSolver&&) noexcept = default;

namespace {

// Takahashi's recursion: Σ = J⁻¹ on the pattern of L for P J Pᵀ = L D Lᵀ (L unit lower,
// stored strictly below the diagonal, rows sorted in each column). Going from the last
// column to the first, with R the rows of column j and l their values:
//   Σ_Rj = −Σ_RR l,  Σ_jj = 1/D_j − lᵀ Σ_Rj,
// where every Σ_ab with a, b ∈ R is already known (R is a clique of the filled graph, so
// Σ_ab sits in column min(a, b) at row max(a, b)).
Eigen::VectorXd takahashi_diagonal(const Eigen::SparseMatrix<double>& L, const Eigen::VectorXd& D) {
  const int n = static_cast<int>(L.cols());
  const int* Lp = L.outerIndexPtr();
  const int* Li = L.innerIndexPtr();
  const double* Lx = L.valuePtr();
  std::vector<double> Zx(static_cast<std::size_t>(L.nonZeros()), 0.0);
  Eigen::VectorXd Zd(n);
  std::vector<double> acc;
  for (int j = n - 1; j >= 0; --j) {
    const int begin = Lp[j];
    const int end = Lp[j] + static_cast<int>(L.innerVector(j).nonZeros());
    const int m = end - begin;
    acc.assign(static_cast<std::size_t>(m), 0.0);
    for (int p = 0; p < m; ++p) {
      const int a = Li[begin + p];
      const double la = Lx[begin + p];
      acc[p] -= la * Zd[a];
      // Σ_{R_q, a} for q > p lives in column a. Both row lists are sorted and R_{>p} is a
      // subset of column a's rows, so one forward walk finds them all (mostly in step: the
      // columns of a supernode share their rows).
      int k = Lp[a];
      double sp = 0;
      for (int q = p + 1; q < m; ++q) {
        const int b = Li[begin + q];
        while (Li[k] < b) ++k;
        const double z = Zx[k];  // Σ_ba
        acc[q] -= la * z;
        sp += Lx[begin + q] * z;
      }
      acc[p] -= sp;
    }
    double d = 1.0 / D[j];
    for (int p = 0; p < m; ++p) {
      Zx[begin + p] = acc[p];
      d -= Lx[begin + p] * acc[p];
    }
    Zd[j] = d;
  }
  return Zd;
}

}  // namespace

Eigen::VectorXd selected_inverse_diagonal(const Eigen::SparseMatrix<double>& L, const Eigen::VectorXd& D) { return takahashi_diagonal(L, D); }

Result<Marginals> ExactSolver::solve(const Eigen::SparseMatrix<double>& J, const Eigen::VectorXd& h, bool variances) {
  if (J.rows() != J.cols() || J.rows() != h.size()) return make_error(ErrorCode::kInvalidArgument, "information matrix and vector sizes differ");
  const int n = static_cast<int>(J.rows());
  Marginals out;
  if (n == 0) return out;
  Impl& im = *impl_;
  const bool same_pattern = im.analysed && J.isCompressed() && im.outer.size() == static_cast<std::size_t>(n + 1) &&
                            std::equal(im.outer.begin(), im.outer.end(), J.outerIndexPtr()) &&
                            im.inner.size() == static_cast<std::size_t>(J.nonZeros()) &&
                            std::equal(im.inner.begin(), im.inner.end(), J.innerIndexPtr());
  if (!same_pattern) {
    im.ldlt.analyzePattern(J);
    im.outer.assign(J.outerIndexPtr(), J.outerIndexPtr() + n + 1);
    im.inner.assign(J.innerIndexPtr(), J.innerIndexPtr() + J.nonZeros());
    im.analysed = true;
  }
  im.ldlt.factorize(J);
  if (im.ldlt.info() != Eigen::Success) return make_error(ErrorCode::kInvalidArgument, "the model's information matrix is singular, not positive definite (a variable no factor constrains?)");
  const Eigen::VectorXd D = im.ldlt.vectorD();
  for (int i = 0; i < n; ++i) {
    if (!(D[i] > 0)) {
      return make_error(ErrorCode::kInvalidArgument,
                        "the model's information matrix is not positive definite (a variable no factor constrains?)");
    }
  }
  out.mean = im.ldlt.solve(h);
  const auto& L = im.ldlt.matrixL().nestedExpression();
  factor_nnz_ = L.nonZeros() + n;
  if (variances) {
    const Eigen::VectorXd zp = takahashi_diagonal(L, D);
    out.variance.resize(n);
    const auto& perm = im.ldlt.permutationP().indices();
    for (int i = 0; i < n; ++i) out.variance[i] = zp[perm[i]];
  }
  return out;
}

Eigen::MatrixXd ExactSolver::solve_more(const Eigen::MatrixXd& B) const {
  if (!impl_->analysed || impl_->ldlt.info() != Eigen::Success) throw std::logic_error("ExactSolver::solve_more before a successful solve");
  return impl_->ldlt.solve(B);
}

// ---- Gaussian belief propagation --------------------------------------------------------

GabpResult solve_gabp(const Eigen::SparseMatrix<double>& Jin, const Eigen::VectorXd& h, const GabpOptions& options) {
  GabpResult r;
  const int n = static_cast<int>(Jin.rows());
  Eigen::SparseMatrix<double> J = Jin;
  J.makeCompressed();
  // Directed edges i→j for every off-diagonal J_ij (column i holds the neighbours j of i).
  std::vector<int> start(n + 1, 0), nbr, rev;
  std::vector<double> jv;
  Eigen::VectorXd diag = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) {
    start[i] = static_cast<int>(nbr.size());
    for (Eigen::SparseMatrix<double>::InnerIterator it(J, i); it; ++it) {
      if (it.row() == i) {
        diag[i] += it.value();
      } else if (it.value() != 0) {
        nbr.push_back(static_cast<int>(it.row()));
        jv.push_back(it.value());
      }
    }
  }
  start[n] = static_cast<int>(nbr.size());
  const std::size_t m = nbr.size();
  rev.assign(m, -1);
  for (int i = 0; i < n; ++i) {
    for (int e = start[i]; e < start[i + 1]; ++e) {
      const int j = nbr[e];
      const int* b = nbr.data() + start[j];
      const int* en = nbr.data() + start[j + 1];
      const int* f = std::lower_bound(b, en, i);  // column rows are sorted
      rev[e] = (f != en && *f == i) ? static_cast<int>(f - nbr.data()) : -1;
    }
  }
  // msg_P[e], msg_h[e]: the message along edge e = (i→j), stored at i's slot for j.
  std::vector<double> mP(m, 0.0), mh(m, 0.0);
  Eigen::VectorXd P(n), H(n), mean = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) {
    P[i] = diag[i];
    H[i] = h[i];
  }
  const double keep = std::clamp(options.damping, 0.0, 0.99);
  bool broken = false;
  for (r.iterations = 1; r.iterations <= options.max_iterations; ++r.iterations) {
    double change = 0;
    for (int i = 0; i < n && !broken; ++i) {
      // Belief at i from the current incoming messages (those sent by its neighbours to i).
      double Pi = diag[i], Hi = h[i];
      for (int e = start[i]; e < start[i + 1]; ++e) {
        const int back = rev[e];
        if (back < 0) continue;
        Pi += mP[back];
        Hi += mh[back];
      }
      P[i] = Pi;
      H[i] = Hi;
      for (int e = start[i]; e < start[i + 1]; ++e) {
        const int back = rev[e];
        const double Pex = Pi - (back >= 0 ? mP[back] : 0.0);
        const double Hex = Hi - (back >= 0 ? mh[back] : 0.0);
        if (!(Pex > 0)) {
          broken = true;
          break;
        }
        const double nP = -jv[e] * jv[e] / Pex;
        const double nh = -jv[e] * Hex / Pex;
        mP[e] = keep * mP[e] + (1 - keep) * nP;
        mh[e] = keep * mh[e] + (1 - keep) * nh;
      }
      const double mu = Hi / Pi;
      change = std::max(change, std::fabs(mu - mean[i]));
      mean[i] = mu;
    }
    r.last_change = change;
    if (broken || !std::isfinite(change)) break;
    if (change <= options.tolerance * std::max(1.0, mean.cwiseAbs().maxCoeff())) {
      r.converged = true;
      break;
    }
  }
  if (r.iterations > options.max_iterations) r.iterations = options.max_iterations;
  r.marginals.mean = mean;
  r.marginals.variance = P.cwiseInverse();
  return r;
}

GabpResult solve_factor_gabp(int n, const std::vector<Relation>& factors, const Eigen::VectorXd& P0, const Eigen::VectorXd& h0,
                             const GabpOptions& options) {
  GabpResult r;
  // Messages factor → variable, one slot per (factor, position).
  std::vector<std::size_t> start(factors.size() + 1, 0);
  for (std::size_t f = 0; f < factors.size(); ++f) start[f + 1] = start[f] + factors[f].vars.size();
  std::vector<double> lam(start.back(), 0.0), eta(start.back(), 0.0);
  Eigen::VectorXd P = P0, H = h0;  // beliefs: evidence plus every incoming message
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) mean[i] = P[i] > 0 ? H[i] / P[i] : 0.0;
  const double keep = std::clamp(options.damping, 0.0, 0.99);
  std::vector<double> cm, cv;  // cavity means and variances of one factor's variables
  for (r.iterations = 1; r.iterations <= options.max_iterations; ++r.iterations) {
    for (std::size_t f = 0; f < factors.size(); ++f) {
      const Relation& fac = factors[f];
      const std::size_t m = fac.vars.size(), base = start[f];
      cm.resize(m);
      cv.resize(m);
      int unknown = 0;  // variables whose cavity carries no information yet
      double S = fac.variance, M = 0;
      for (std::size_t k = 0; k < m; ++k) {
        const int v = fac.vars[k];
        const double pc = P[v] - lam[base + k], hc = H[v] - eta[base + k];
        if (pc > 1e-300 * (1 + std::fabs(P[v]))) {
          cv[k] = 1.0 / pc;
          cm[k] = hc / pc;
          S += fac.coeffs[k] * fac.coeffs[k] * cv[k];
          M += fac.coeffs[k] * cm[k];
        } else {
          cv[k] = std::numeric_limits<double>::infinity();
          cm[k] = 0;
          ++unknown;
        }
      }
      for (std::size_t k = 0; k < m; ++k) {
        const int v = fac.vars[k];
        const double a = fac.coeffs[k];
        double nl = 0, ne = 0;
        const bool self_unknown = !std::isfinite(cv[k]);
        if (a != 0 && unknown - (self_unknown ? 1 : 0) == 0) {
          const double Sk = self_unknown ? S : S - a * a * cv[k];
          const double Mk = self_unknown ? M : M - a * cm[k];
          nl = a * a / Sk;
          ne = nl * (-Mk / a);
        }
        nl = keep * lam[base + k] + (1 - keep) * nl;
        ne = keep * eta[base + k] + (1 - keep) * ne;
        P[v] += nl - lam[base + k];
        H[v] += ne - eta[base + k];
        lam[base + k] = nl;
        eta[base + k] = ne;
      }
    }
    double change = 0, scale = 1;
    for (int i = 0; i < n; ++i) {
      const double mu = P[i] > 0 ? H[i] / P[i] : 0.0;
      change = std::max(change, std::fabs(mu - mean[i]));
      scale = std::max(scale, std::fabs(mu));
      mean[i] = mu;
    }
    r.last_change = change;
    if (!std::isfinite(change)) break;
    if (change <= options.tolerance * scale) {
      r.converged = (P.array() > 0).all();
      break;
    }
  }
  if (r.iterations > options.max_iterations) r.iterations = options.max_iterations;
  r.marginals.mean = mean;
  r.marginals.variance = P.cwiseInverse();
  return r;
}

}  // namespace livemap::hub::infer
