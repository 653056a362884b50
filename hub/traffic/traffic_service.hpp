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
#include <thread>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "hub/graph/road_graph.hpp"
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

// When the update after `now` runs: `grace` after the next multiple of `period` (UTC).
UtcTime next_traffic_update(UtcTime now, Duration period, Duration grace);

class TrafficService {
 public:
  TrafficService(config::TrafficConfig config, const RoadGraph& graph, Store& store, const LiveMap& live, const Clock& clock);
  ~TrafficService();
  // Learns the parameters from the store's history.
  Status fit(UtcTime now);
  // One inference window at `now`; stores it when traffic.store_period_s has passed.
  Status update(UtcTime now);
  void start();
  void stop();
  std::shared_ptr<const TrafficSnapshot> latest() const;
  infer::FitReport last_fit() const;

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
  std::unique_ptr<infer::RoadEstimator> estimator_;  // used by update() only
  std::shared_ptr<const TrafficSnapshot> snapshot_;
  infer::FitReport fit_report_;
  std::optional<UtcTime> last_fit_, last_stored_;
  std::map<int, UtcTime> used_window_end_, used_updated_;  // per segment: the live state last given to the filter
  std::condition_variable wake_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace livemap::hub
