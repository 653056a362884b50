// Backtesting traffic inference on sensor networks: hide some sensors, predict them at every
// step from the others, and score livemap's model against the seed's spatial-only model,
// inverse-distance weighting and the nearest sensor. The graph here is the sensors' own
// (an adjacency matrix, or road distances between sensors): each sensor is a node.
//
// livemap's model on a sensor graph: a Gaussian Markov random field whose pairwise relations
// x_i − x_j ~ N(0, s²/w_ij) weigh each edge by its affinity raised to a learned power β
// (adjacency) or by a learned Gaussian kernel exp(−(d/ℓ)²) of the road distance; a weak
// background prior pulls every node towards the observed network's current mean; and the
// GraphFilter's random walk carries each node between steps. The measurement and
// random-walk variances come from lag-one and lag-two differences of the observed sensors
// (a local-level model's moment estimates); β or ℓ and the three scale multipliers are chosen
// by cross-validation that hides folds of the observed sensors in the training data.
// The seed's model (000 §5.3.2) on the same graph: per instant, each sensor is the mean of
// its neighbours (speed) or the sum of its upstream neighbours' split flows (flow), noise
// fixed, no time, nothing learned.
// Pure: the caller reads the files.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "hub/infer/graph_filter.hpp"

namespace livemap::hub::infer {

enum class SensorQuantity { kSpeed, kFlow };

struct SensorEdge {
  int from = 0, to = 0;
  double value = 0;  // affinity in (0, 1] (kAffinity) or road distance in metres (kDistance)
};

struct SensorGraph {
  enum class Kind { kAffinity, kDistance } kind = Kind::kAffinity;
  int n = 0;
  std::vector<SensorEdge> edges;  // directed; an undirected adjacency lists both directions
  std::vector<Eigen::Vector2d> position_m;  // local metres (for IDW and nearest); may be empty
};

// How strongly two sensors' series correlate, learned from the observed pairs of the
// training data and tabulated by the edge's value and the sensors' distance apart (so that,
// say, sensors side by side on opposite carriageways, which barely correlate, are told from
// neighbours along one road): the median correlation per (value bin, distance bin).
struct EdgeCorrelation {
  std::vector<double> value_bins, distance_bins;  // upper bounds
  std::vector<double> median;                      // value-major; NaN: no pairs seen
  double at(double value, double distance_m) const;
  bool empty() const { return median.empty(); }
};

struct SensorModelParams {
  double kernel = 1;  // β (affinity) or ℓ in metres (distance)
  double correlation_power = 0;  // > 0: edge weights also × (learned correlation)^power
  double edge_scale = 1, background_scale = 1, q_scale = 1;  // multipliers on the estimated variances
  bool temporal = true;
  bool spatial_background = false;  // background: inverse-distance weighting of the visible sensors, not their mean
  // Estimated from the training data:
  double obs_var = 1, q_var = 1, edge_var = 1, background_var = 1;
  EdgeCorrelation correlation;
  std::string describe(SensorGraph::Kind kind) const;
};

struct Scores {
  double mae = 0, rmse = 0, mape = 0;
  long n = 0, n_mape = 0;
};

struct BacktestOptions {
  SensorQuantity quantity = SensorQuantity::kSpeed;
  int cv_folds = 8;
  int cv_max_steps = 288;   // training steps used for cross-validation, in blocks spread over the period
  double idw_power = 2;
  double mape_min_value = 1;  // MAPE over truth values at least this (zero counts have no percentage)
};

struct BacktestResult {
  Scores livemap, seed, idw, nearest;
  SensorModelParams params;
  Eigen::MatrixXd predictions;  // livemap's, test steps × held-out sensors (NaN: no prediction)
  double cv_mae = 0;
  int cv_evaluations = 0;
};

// train, test: steps × sensors, NaN for missing values. held_out: sensor indices.
BacktestResult run_backtest(const SensorGraph& graph, const Eigen::MatrixXd& train, const Eigen::MatrixXd& test,
                            const std::vector<int>& held_out, const BacktestOptions& options);

// The pieces, for tests and the live hub.
std::vector<Relation> sensor_relations(const SensorGraph& graph, const SensorModelParams& p);
std::vector<Relation> seed_sensor_relations(const SensorGraph& graph, SensorQuantity q);
SensorModelParams estimate_sensor_variances(const SensorGraph& graph, const Eigen::MatrixXd& series, const std::vector<int>& observed);
EdgeCorrelation learn_edge_correlation(const SensorGraph& graph, const Eigen::MatrixXd& series, const std::vector<int>& observed);
// Runs the filter over `series` with `visible` sensors observed; returns the predictions of every sensor.
Eigen::MatrixXd predict_sensors(const SensorGraph& graph, const SensorModelParams& p, const Eigen::MatrixXd& series,
                                const std::vector<bool>& visible);
Eigen::MatrixXd predict_seed(const SensorGraph& graph, SensorQuantity q, const Eigen::MatrixXd& series, const std::vector<bool>& visible);
Eigen::MatrixXd predict_idw(const SensorGraph& graph, const Eigen::MatrixXd& series, const std::vector<bool>& visible, double power);
Eigen::MatrixXd predict_nearest(const SensorGraph& graph, const Eigen::MatrixXd& series, const std::vector<bool>& visible);
Scores score(const Eigen::MatrixXd& truth, const Eigen::MatrixXd& predicted, const std::vector<int>& columns, double mape_min_value);

}  // namespace livemap::hub::infer
