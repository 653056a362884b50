// The traffic model on the road graph (seed 000 §5.3.2, extended): per segment a flow
// (veh/h) and a speed (m/s). Flow is conserved at junctions: each segment leaving a node
// carries its split share α of the flow entering the node (α = 1 on straight and merging
// roads); speed on a segment is the mean speed of the segments entering its start node.
// Each relation's noise variance is proportional to the segment's length. Between windows
// flow and speed follow Gaussian random walks (two GraphFilters); each window also carries a
// weak prior from the segment's time-of-day profile. Parameters — noise scales, split ratios,
// profiles, random-walk rates — are learned from the history of observed segments
// (fit_road_model). Pure: no I/O, no clocks.
#pragma once

#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/core/result.hpp"
#include "common/core/time.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/infer/graph_filter.hpp"

namespace livemap::hub::infer {

// Junctions found from the graph's topology.
struct Junction {
  std::string node;
  std::vector<int> in, out;  // segment indices
  bool is_merge() const { return in.size() > 1 && out.size() == 1; }
  bool is_split() const { return in.size() == 1 && out.size() > 1; }
  bool is_straight() const { return in.size() == 1 && out.size() == 1; }
};

struct RoadTopology {
  std::vector<std::string> ids;
  std::vector<double> length_m;
  std::vector<int> lanes;
  std::vector<Junction> junctions;        // nodes with at least one segment in and one out
  std::vector<int> start_junction;        // per segment: the junction it leaves (−1: a source)
  std::map<std::string, int> index;

  static RoadTopology from_graph(const RoadGraph& graph);
  int size() const { return static_cast<int>(ids.size()); }
  int find(const std::string& id) const;
};

constexpr int kProfileBins = 96;  // 15-minute bins of the day (UTC)

struct Profile {
  std::array<double, kProfileBins> mean{};
  std::array<double, kProfileBins> sd{};
  std::array<int, kProfileBins> n{};
  bool has(int bin) const { return n[bin] > 0; }
};

struct RoadModelParams {
  double flow_sd_vph_per_sqrt_km = 120;   // conservation noise: sd = this · √(length / 1 km)
  double speed_sd_mps_per_sqrt_km = 1.5;
  double flow_rw_sd_vph_per_sqrt_h = 300;  // random walk between windows
  double speed_rw_sd_mps_per_sqrt_h = 3;
  double prior_flow_vph = 300, prior_flow_sd_vph = 900;      // a segment with no profile
  double prior_speed_mps = 8, prior_speed_sd_mps = 8;
  double profile_sd_scale = 2;  // the profile prior's sd = this × the profile's own sd (weak)
  std::map<int, double> split;  // segment → its share of its start junction's inflow (learned)
  std::map<int, Profile> flow_profile, speed_profile;  // learned per segment
};

// The seed's relations for one quantity, over road_variables(topo) variables: one per
// segment, then one per junction (its inflow, or its mean incoming speed).
enum class Quantity { kFlow, kSpeed };
int road_variables(const RoadTopology& topo);
std::vector<Relation> road_relations(const RoadTopology& topo, const RoadModelParams& params, Quantity q);
// α for segment s: the learned share, else its lanes over the lanes leaving its junction.
double split_share(const RoadTopology& topo, const RoadModelParams& params, int segment);

struct SegmentMeasurement {
  int segment = 0;
  double flow_vph = 0, flow_sd_vph = 0;
  std::optional<double> speed_mps;  // absent when nothing moved through (no speed measured)
  double speed_sd_mps = 0;
};

struct SegmentEstimate {
  double flow_vph = 0, flow_sd_vph = 0;
  double speed_mps = 0, speed_sd_mps = 0;
  bool observed = false;
  bool stale = false;  // federated city: its district is silent; the city infers it without its cameras
};

// The sums a window's empirical-Bayes prior is drawn from: a single hub takes them over all
// its measurements, a city adds its districts'.
struct MeasurementSums {
  int flows = 0, speeds = 0;
  double flow_sum = 0, flow_sq = 0, speed_sum = 0, speed_sq = 0;
  MeasurementSums& operator+=(const MeasurementSums& o);
};
// Over the measurements of segments 0..segments−1 (and, with `counted`, only those it marks).
MeasurementSums measurement_sums(const std::vector<SegmentMeasurement>& measurements, int segments,
                                 const std::vector<bool>* counted = nullptr);

// The prior of a segment with no profile in one window: before any history its best guess is
// a segment like the ones the cameras see now (the mean and spread of the cameras' live
// windows, from three on: the traffic service passes them all, not only those entering the
// filter on this update), else the configured generic prior.
struct WindowPrior {
  double flow_vph = 0, flow_sd_vph = 0, speed_mps = 0, speed_sd_mps = 0;
};
WindowPrior window_prior(const RoadModelParams& params, const MeasurementSums& sums);

// One window's background per segment (mean and variance of flow and speed) and the
// measurements as observations: what RoadEstimator and a district's share of it feed their
// filters. `include` (when given) limits backgrounds and observations to the segments it marks.
struct WindowInputs {
  std::vector<double> flow_mean, flow_var, speed_mean, speed_var;
  std::vector<Observation> flow_obs, speed_obs;
};
WindowInputs window_inputs(const RoadModelParams& params, const WindowPrior& prior, UtcTime t, double dt_h, int segments,
                           const std::vector<SegmentMeasurement>& measurements, const std::vector<bool>* include = nullptr);

struct RoadUpdate {
  std::vector<SegmentEstimate> segments;
  bool used_bp = false, fell_back = false;
  int bp_iterations = 0;
};

class RoadEstimator {
 public:
  RoadEstimator(RoadTopology topo, RoadModelParams params);
  // The window starting at `t`: advances the random walks from the previous window.
  // `level`: the sums the window's empirical prior is drawn from (window_prior), when they are
  // to cover more than `measurements` (the hub's every live camera window, where
  // `measurements` holds only those entering the filter now); without it, `measurements`'.
  Result<RoadUpdate> update(UtcTime t, const std::vector<SegmentMeasurement>& measurements, SolveMethod method = SolveMethod::kExact,
                            const MeasurementSums* level = nullptr);
  const RoadTopology& topology() const { return topo_; }
  const RoadModelParams& params() const { return params_; }

 private:
  RoadTopology topo_;
  RoadModelParams params_;
  GraphFilter flow_, speed_;
  std::optional<UtcTime> last_;
};

// One observed window of one segment, from the store.
struct HistoryPoint {
  int segment = 0;
  UtcTime t;
  double flow_vph = 0;
  std::optional<double> speed_mps;
};

struct FitReport {
  int points = 0, segments_with_profile = 0, split_ratios = 0;
  std::string summary() const;
};

// Learns profiles (mean and sd per 15-minute bin), split ratios (least squares of a
// child's flow on its junction's inflow where both were observed in one window) and the
// random-walk and conservation noise scales (from lag-one differences and junction
// residuals), starting from `defaults`.
RoadModelParams fit_road_model(const RoadTopology& topo, const std::vector<HistoryPoint>& history, RoadModelParams defaults,
                               Duration window, FitReport* report = nullptr);

int profile_bin(UtcTime t);

}  // namespace livemap::hub::infer
