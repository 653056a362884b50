// Exact inference on one linear-Gaussian system split into parts that share some variables
// (domain decomposition by Schur complements). Each part holds its own factors; a variable
// that factors of more than one part touch is a separator, every other one the interior of
// the one part that touches it. A part eliminates its interior — the Schur complement
// S = J_SS − J_SI J_II⁻¹ J_IS, g = h_S − J_SI J_II⁻¹ h_I over its separator — a coordinator
// adds the parts' complements (the interiors of different parts never meet, so the sum is the
// whole system's complement on the separator) and solves that small dense system for the
// separator's mean and joint covariance, and each part recovers its interior exactly:
//   x_I = J_II⁻¹ h_I − B x_S,   Cov_I = J_II⁻¹ + B Σ_S Bᵀ,   B = J_II⁻¹ J_IS,
// whose diagonal is every interior variable's marginal variance (J_II⁻¹'s diagonal by the
// Takahashi recursion, the second term through the |S| columns of B). One exchange, no
// iteration: the answer equals the single solve of the whole system up to rounding.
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
  int interior_size() const { return static_cast<int>(interior_.size()); }
  int separator_size() const { return static_cast<int>(separator_.size()); }

 private:
  ExactSolver solver_;
  int n_ = 0;
  bool variances_ = true;
  std::vector<int> interior_, separator_;  // the part's variable indices
  std::vector<std::string> keys_;          // the separator's, in separator_'s order
  Eigen::MatrixXd B_;                      // J_II⁻¹ J_IS
  Eigen::VectorXd x0_, v0_;                // J_II⁻¹ h_I and diag J_II⁻¹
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
