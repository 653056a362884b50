// Linear-Gaussian models on a graph and their two solvers. A model is a set of scalar
// variables with unary factors (a value and its precision) and linear factors
// (Σ cₖ·x_vₖ = b + noise of variance s²); together they define the information form
// J x = h with J = Σ aᵀa / s² sparse and positive definite. The exact solver factorises J by
// sparse Cholesky (Eigen's SimplicialLDLT with AMD ordering) and recovers every marginal
// variance from the factor by the Takahashi recursion (selected inversion on the factor's
// sparsity pattern), so exact variances cost about as much as the factorisation. Gaussian
// belief propagation solves the same system by messages on J's graph; on loopy graphs it
// reports whether it converged so the caller can fall back to the exact solve.
// Pure: no I/O, no clocks, no threads.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "common/core/result.hpp"

namespace livemap::hub::infer {

// Σ coeffs[k]·x[vars[k]] ~ N(0, variance): a linear factor.
struct Relation {
  std::vector<int> vars;
  std::vector<double> coeffs;
  double variance = 1;
};

class GaussianModel {
 public:
  explicit GaussianModel(int variables = 0) : n_(variables), h_(Eigen::VectorXd::Zero(variables)), diag_(Eigen::VectorXd::Zero(variables)) {}

  int size() const { return n_; }
  // x_var ~ N(mean, 1/precision); precision > 0.
  void add_unary(int var, double mean, double precision);
  // Σ coeffs[k]·x[vars[k]] − rhs ~ N(0, variance); variance > 0. Repeated variables add up.
  void add_linear(const std::vector<int>& vars, const std::vector<double>& coeffs, double rhs, double variance);

  // J (upper and lower triangles) and h.
  Eigen::SparseMatrix<double> information_matrix() const;
  const Eigen::VectorXd& information_vector() const { return h_; }
  // J's diagonal (unary factors and the diagonal part of linear ones).
  const Eigen::VectorXd& diagonal() const { return diag_; }
  std::size_t factor_count() const { return factors_; }

 private:
  int n_;
  Eigen::VectorXd h_, diag_;
  std::vector<Eigen::Triplet<double>> offdiag_;
  std::size_t factors_ = 0;
};

struct Marginals {
  Eigen::VectorXd mean;
  Eigen::VectorXd variance;
};

// Sparse Cholesky of J with exact marginal variances. The symbolic analysis (ordering and
// elimination tree) is kept, so models with one structure and new values refactorise
// without it (analyse once, solve every window).
class ExactSolver {
 public:
  ExactSolver();
  ~ExactSolver();
  ExactSolver(ExactSolver&&) noexcept;
  ExactSolver& operator=(ExactSolver&&) noexcept;

  // Fails when J is not positive definite (a variable no factor constrains, or a broken model).
  Result<Marginals> solve(const Eigen::SparseMatrix<double>& J, const Eigen::VectorXd& h, bool variances = true);
  // J⁻¹ B with the factor of the last successful solve (B has J's row count).
  Eigen::MatrixXd solve_more(const Eigen::MatrixXd& B) const;
  // Nonzeros of the last factor (diagnostics and benchmarks).
  std::int64_t factor_nonzeros() const { return factor_nnz_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::int64_t factor_nnz_ = 0;
};

// Every diagonal entry of J⁻¹ from a factor P J Pᵀ = L D Lᵀ (L unit lower triangular, stored
// strictly below the diagonal, rows sorted in each column, the pattern closed under fill as a
// symbolic factorisation leaves it), in the factor's order: the Takahashi recursion.
Eigen::VectorXd selected_inverse_diagonal(const Eigen::SparseMatrix<double>& L, const Eigen::VectorXd& D);

struct GabpOptions {
  int max_iterations = 200;
  double tolerance = 1e-8;  // on the largest change of a mean between sweeps, relative to the means' scale
  double damping = 0.5;     // 0: none; messages are mixed with this share of their previous value
};

struct GabpResult {
  Marginals marginals;       // variances are belief propagation's (exact on trees, approximate on loops)
  bool converged = false;
  int iterations = 0;
  double last_change = 0;
};

// Gaussian belief propagation (Weiss and Freeman 2001) on the graph of J's off-diagonal
// nonzeros, sweeping nodes in order with messages updated in place. Stops when converged,
// when a message precision turns non-positive (the model is not walk-summable: diverging),
// or after max_iterations; converged says which.
GabpResult solve_gabp(const Eigen::SparseMatrix<double>& J, const Eigen::VectorXd& h, const GabpOptions& options = {});

// Gaussian belief propagation on the factor graph itself: variables, unary evidence
// (precision and information per variable) and the linear relations as factors. A factor's
// message to one of its variables is that variable's distribution given the others' cavity
// beliefs, x_k = −Σ_{m≠k} a_m x_m / a_k with variance (s² + Σ a_m² v_m) / a_k², so message
// precisions stay positive even for near-exact factors where the pairwise form above breaks
// down. Converged means are exact on any graph (Weiss and Freeman 2001); variances are exact on
// trees and approximate (usually too small) on loops.
GabpResult solve_factor_gabp(int n, const std::vector<Relation>& factors, const Eigen::VectorXd& unary_precision,
                             const Eigen::VectorXd& unary_information, const GabpOptions& options = {});

}  // namespace livemap::hub::infer
