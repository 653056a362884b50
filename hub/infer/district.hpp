// A district hub's share of the city's traffic model (federation, issue 24): the same
// RoadEstimator model, with each factor held by exactly one district so the city's system is
// the sum of the districts'.
//
// Ownership. Every segment names its district in the road graph. A district holds its own
// segments and their halo (the segments meeting them at a node; RoadGraph::district_graph).
// A segment's unary factors (its background and its cameras' windows, filtered in time) live
// in its own district; a junction's relations (conservation of flow, mean of speeds) live in
// the district owning most of the segments meeting there (ties: the first in name order),
// which always holds the whole junction in its graph. A segment some other district's factors also touch is a
// separator variable; every other variable is the interior of one district.
//
// A window runs in three steps, each a function here and one exchange with the city hub:
//   1. measurement_sums of the district's windows → the city adds them → WindowPrior
//      (the empirical-Bayes prior of segments with no profile is a city-wide figure);
//   2. eliminate: the district's factors reduced to its separator (partition.hpp);
//   3. complete: the district's posterior from the separator's belief the city solved.
// complete_alone solves the district's factors by themselves, for when no city answers.
// Pure: no I/O, no clocks.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "common/core/result.hpp"
#include "common/core/time.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/infer/graph_filter.hpp"
#include "hub/infer/partition.hpp"
#include "hub/infer/road_model.hpp"

namespace livemap::hub::infer {

// What a district's own segments know by themselves (the filters' evidence), by segment id:
// what a city hub needs to stand in for a district that stopped answering.
struct DistrictEvidence {
  std::vector<std::string> ids;
  std::vector<double> flow_mean, flow_var, speed_mean, speed_var;  // var +inf: nothing known
};

struct DistrictSchur {
  SchurMessage flow, speed;
};

class DistrictEstimator {
 public:
  // graph: the district's share of the city graph (its segments and their halo), every segment
  // naming its district.
  static Result<DistrictEstimator> create(const RoadGraph& graph, const std::string& district, RoadModelParams params);

  const std::string& district() const { return district_; }
  const RoadTopology& topology() const { return topo_; }
  const RoadModelParams& params() const { return params_; }
  bool owns(int segment) const { return owned_[static_cast<std::size_t>(segment)]; }
  int owned_count() const { return owned_count_; }
  int separator_count() const { return separators_; }

  // Step 1: the sums of the district's own measurements (segments it owns).
  MeasurementSums sums(const std::vector<SegmentMeasurement>& measurements) const;
  // Step 2: the window starting at `t`; measurements of segments it does not own are ignored.
  Result<DistrictSchur> eliminate(UtcTime t, const std::vector<SegmentMeasurement>& measurements, const WindowPrior& prior);
  // Step 3: the posterior of every segment the district holds (its own, and the halo segments
  // that are separators; other halo segments come back with observed false and sd +inf).
  Result<RoadUpdate> complete(const SeparatorBelief& flow, const SeparatorBelief& speed);
  Result<RoadUpdate> complete_alone();

  DistrictEvidence evidence() const;
  // Takes over a district's evidence (a stand-in continuing where the district stopped).
  void restore(const DistrictEvidence& evidence, UtcTime t);

 private:
  struct Layout;
  DistrictEstimator(Layout layout, RoadModelParams params);
  RoadTopology topo_;
  std::string district_;
  RoadModelParams params_;
  std::vector<bool> owned_;
  int owned_count_ = 0, separators_ = 0;
  std::vector<VarRole> roles_;
  std::vector<std::string> keys_;
  GraphFilter flow_, speed_;
  PartSolver flow_part_, speed_part_;
  std::optional<PreparedWindow> flow_window_, speed_window_;
  std::optional<SchurMessage> flow_msg_, speed_msg_;
  std::optional<UtcTime> last_, pending_t_;
};

}  // namespace livemap::hub::infer
