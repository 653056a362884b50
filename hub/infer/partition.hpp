// Exact inference on one linear-Gaussian system split into parts that share some variables
// (domain decomposition by Schur complements). Each part holds its own factors; a variable
// that factors of more than one part touch is a separator, every other one the interior of
// the one part that touches it. A part eliminates its interior — the Schur complement
// S = J_SS − J_SI J_II⁻¹ J_IS, g = h_S − J_SI J_II⁻¹ h_I over its separator — a coordinator
// adds the parts' complements (the interiors of different parts never meet, so the sum is the
// whole system's complement on the separator) and solves that small dense system for the
// separator's mean μ_S and joint covariance Σ_S, and each part recovers its interior exactly.
//
// How a part computes. It factorises its own J once per window with its interior first (in
// AMD order) and the separator last, P J Pᵀ = L D Lᵀ: the leading block is J_II's factor and the
// trailing dense block is the Schur complement, S = L_SS D_S L_SSᵀ and g = L_SS y_S with
// y = L⁻¹ P h. Given the separator's belief, the rest of the city adds to the part's system the
// information M = Σ_S⁻¹ − S (and Σ_S⁻¹ μ_S − g) on the separator; that changes only the
// trailing block, which becomes the factor of Σ_S⁻¹. With that block replaced the factor is
// the factor of the part's posterior, and the Takahashi recursion on it gives every marginal
// variance, as the single solve does. One exchange, no iteration: the answer equals the single
// solve of the whole system up to rounding.
// Pure: no I/O, no clocks, no threads.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "common/core/result.hpp"
#include "hub/infer/gaussian.hpp"

namespace livemap::hub::infer {

enum class VarRole : uint8_t { kInterior, kSeparator, kUnused };

// One part's share of the separator system, over its separator variables named by keys the
// parts agree on.
struct SchurMessage {
  std::vector<std::string> keys;
  Eigen::MatrixXd S;  // |keys| × |keys|, symmetric
  Eigen::VectorXd g;
};

// The separator's posterior restricted to some of its variables.
struct SeparatorBelief {
  std::vector<std::string> keys;
  Eigen::VectorXd mean;
  Eigen::MatrixXd cov;
};

class PartSolver {
 public:
  // J, h over the part's variables; per variable its role, and (separators only) its key.
  // Unused variables must not touch a used one. Fails when the interior is not positive
  // definite.
  Result<SchurMessage> eliminate(const Eigen::SparseMatrix<double>& J, const Eigen::VectorXd& h, const std::vector<VarRole>& roles,
                                 const std::vector<std::string>& keys, bool variances = true);
  // After eliminate: every used variable's mean and marginal variance given the separator's
  // belief, which must cover this part's keys. Unused variables: mean 0, variance +inf.
  Result<Marginals> complete(const SeparatorBelief& belief) const;
  int interior_size() const { return nI_; }
  int separator_size() const { return nS_; }

 private:
  int n_ = 0, nI_ = 0, nS_ = 0;
  bool variances_ = true;
  std::vector<int> at_;                    // the part's variable → its place in the factor (−1: unused)
  std::vector<std::string> keys_;          // the separator's, in the factor's order
  std::vector<int> outer_, inner_;         // J's pattern when the order was made
  Eigen::SparseMatrix<double> L_;          // unit lower, strictly below the diagonal
  Eigen::VectorXd D_, hp_;                 // the factor's D and P h
  Eigen::MatrixXd S_;
  Eigen::VectorXd g_;
};

// The coordinator's side: adds the parts' complements and solves the separator system
// (dense Cholesky).
class SeparatorSystem {
 public:
  void add(const SchurMessage& m);
  Status solve();
  int size() const { return static_cast<int>(keys_.size()); }
  // After solve: the belief on `keys` (each must be a separator variable some part sent).
  Result<SeparatorBelief> belief(const std::vector<std::string>& keys) const;

 private:
  std::map<std::string, int> index_;
  std::vector<std::string> keys_;
  std::vector<SchurMessage> owned_;
  Eigen::VectorXd mean_;
  Eigen::MatrixXd cov_;
  bool solved_ = false;
};

}  // namespace livemap::hub::infer
