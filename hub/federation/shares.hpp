// Between the solver's types (hub/infer/partition.hpp) and the federation records: a
// symmetric matrix travels as its upper triangle, row by row.
#pragma once

#include <functional>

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

// A segment's record: its estimate, and entry i of its district's evidence (what it knows by
// itself; a variance +inf travels as sd −1).
livemap::federation::SegmentEstimate segment_record(const infer::SegmentEstimate& e, const infer::DistrictEvidence& evidence, std::size_t i);
// The evidence a district's traffic carries: where a stand-in for it starts.
infer::DistrictEvidence evidence_of(const livemap::federation::DistrictTraffic& traffic);

// The model's parameters as a district's record: the fitted scalars, and the splits and
// profiles of the segments of `topo` that `in_share` keeps (by id).
livemap::federation::DistrictParams params_record(const std::string& district, UtcTime t_fit, const infer::RoadModelParams& params,
                                                  const infer::RoadTopology& topo, const std::function<bool(const std::string&)>& in_share);
// Back onto a topology (the district's share): segments it does not hold are left out.
infer::RoadModelParams params_of(const livemap::federation::DistrictParams& record, const infer::RoadTopology& topo);

std::vector<double> upper_triangle(const Eigen::MatrixXd& m);
Eigen::MatrixXd from_upper_triangle(const std::vector<double>& v, int n);

}  // namespace livemap::hub::federation
