// Live traffic inference in the hub: every update period the latest camera windows of the
// live map become observations, hub/infer's RoadEstimator updates flow and speed (mean and
// sd) on every road-graph segment, and the state is kept for the API and written to the
// segment_state table. The model's parameters are learned at start (and every refit period)
// from the stored 15-minute history of the observed segments.
#pragma once

#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <utility>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/infer/district.hpp"
#include "hub/infer/road_model.hpp"
#include "hub/live/live_map.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

struct TrafficSnapshot {
  UtcTime t;
  Duration period{};  // the update period: each estimate is the traffic over [t − period, t]
  std::vector<std::string> ids;
  std::vector<infer::SegmentEstimate> segments;  // in ids' order
  int observed = 0;
  std::string solver;  // what solved this update: "exact", "bp", "bp→exact"
  double update_ms = 0;
  const infer::SegmentEstimate* find(const std::string& id) const;
};

// What the API reads traffic from: a hub's own inference, or a city hub's view of its districts.
class TrafficSource {
 public:
  virtual ~TrafficSource() = default;
  virtual std::shared_ptr<const TrafficSnapshot> latest() const = 0;
  virtual infer::FitReport last_fit() const = 0;
};

// A district hub's side of a federated window (hub/federation): the city's answers to the
// district's sums and separator share, each awaited for at most the exchange timeout.
class WindowExchange {
 public:
  virtual ~WindowExchange() = default;
  virtual std::optional<infer::WindowPrior> prior(UtcTime t, const infer::MeasurementSums& sums) = 0;
  virtual std::optional<std::pair<infer::SeparatorBelief, infer::SeparatorBelief>> beliefs(UtcTime t, const infer::DistrictSchur& schur) = 0;
  // The window's result, and whether it was solved with the city (false: alone).
  virtual void published(const TrafficSnapshot& snapshot, const infer::DistrictEvidence& evidence, bool with_city) = 0;
  // When the city last fitted the model's parameters (nullopt: none heard yet), and those
  // parameters on the district's topology.
  virtual std::optional<UtcTime> city_fit() const = 0;
  virtual std::optional<infer::RoadModelParams> city_params(const infer::RoadTopology& topo) const = 0;
};

// The model's parameters learned from the store's 15-minute rollups of the last
// `history_days` (hub/infer's fit_road_model over the topology's segments).
Result<infer::RoadModelParams> fit_from_store(const infer::RoadTopology& topo, Store& store, UtcTime now, double history_days,
                                              infer::FitReport* report = nullptr);

// When the update after `now` runs: `grace` after the next multiple of `period` (UTC).
UtcTime next_traffic_update(UtcTime now, Duration period, Duration grace);

class TrafficService final : public TrafficSource {
 public:
  TrafficService(config::TrafficConfig config, const RoadGraph& graph, Store& store, const LiveMap& live, const Clock& clock);
  // A district hub: `graph` is its share of the city's graph (RoadGraph::district_graph), and
  // each window is solved with the city through `exchange` (alone when it does not answer).
  // The snapshot holds the segments the district owns and the halo segments it solved.
  TrafficService(config::TrafficConfig config, const RoadGraph& graph, Store& store, const LiveMap& live, const Clock& clock,
                 std::string district, WindowExchange& exchange);
  ~TrafficService();
  // Learns the parameters from the store's history.
  Status fit(UtcTime now);
  // A district: solves with the parameters the city fitted over the whole city, once they
  // arrive and whenever the city refits (the district's own fit is the fallback until then).
  Status adopt_city_params();
  // A district: the city's fit its traffic model solves with since its last update (empty
  // while it still solves with its own fit).
  std::optional<UtcTime> city_fit_used() const;
  // One inference window at `now`; stores it when traffic.store_period_s has passed.
  Status update(UtcTime now);
  void start();
  void stop();
  std::shared_ptr<const TrafficSnapshot> latest() const override;
  infer::FitReport last_fit() const override;

 private:
  void loop();
  config::TrafficConfig config_;
  const RoadGraph& graph_;
  Store& store_;
  const LiveMap& live_;
  const Clock& clock_;
  log::Logger log_;
  infer::RoadTopology topo_;
  std::vector<int> by_id_;  // segment indices in id order
  mutable std::mutex mu_;
  // meas: the windows entering the filter now; live: every live window (the prior's level).
  Result<infer::RoadUpdate> solve(UtcTime now, const std::vector<infer::SegmentMeasurement>& meas,
                                  const std::vector<infer::SegmentMeasurement>& live, std::string& solver);
  std::unique_ptr<infer::RoadEstimator> estimator_;  // used by update() only
  std::string district_;                            // federated: this district (else empty)
  WindowExchange* exchange_ = nullptr;
  std::unique_ptr<infer::DistrictEstimator> district_estimator_;
  bool with_city_ = false;
  std::shared_ptr<const TrafficSnapshot> snapshot_;
  infer::FitReport fit_report_;
  std::optional<UtcTime> last_fit_, last_stored_;
  std::optional<UtcTime> city_fit_used_;  // a district: the city's fit it solves with
  std::map<int, UtcTime> used_window_end_, used_updated_;  // per segment: the live state last given to the filter
  std::condition_variable wake_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace livemap::hub
