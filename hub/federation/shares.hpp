// Between the solver's types (hub/infer/partition.hpp) and the federation records: a
// symmetric matrix travels as its upper triangle, row by row.
#pragma once

#include "common/core/result.hpp"
#include "common/records/federation.hpp"
#include "hub/infer/district.hpp"

namespace livemap::hub::federation {

livemap::federation::SeparatorShare to_share(const std::string& district, UtcTime t, const infer::DistrictSchur& schur);
// Fails when the flow and speed complements name different separators.
Result<infer::DistrictSchur> from_share(const livemap::federation::SeparatorShare& share);

livemap::federation::SeparatorBelief to_belief(const std::string& district, UtcTime t, const infer::SeparatorBelief& flow,
                                               const infer::SeparatorBelief& speed);
std::pair<infer::SeparatorBelief, infer::SeparatorBelief> from_belief(const livemap::federation::SeparatorBelief& belief);

std::vector<double> upper_triangle(const Eigen::MatrixXd& m);
Eigen::MatrixXd from_upper_triangle(const std::vector<double>& v, int n);

}  // namespace livemap::hub::federation
