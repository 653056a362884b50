// The city hub's traffic (federation): it coordinates every district's window — the
// city-wide prior from their sums, the separator system from their shares, each district's
// belief back — stands in for a district that is silent (stale) or late, from that
// district's last evidence and with no cameras (its uncertainty grows), and assembles the
// city's snapshot from the districts' results, which the API serves and the store keeps
// (segment_state, every traffic.store_period_s, stand-in windows included: no gaps).
#pragma once

#include <atomic>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/dds/federation.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/infer/district.hpp"
#include "hub/store/store.hpp"
#include "hub/traffic/traffic_service.hpp"

namespace livemap::hub::federation {

struct CityTrafficOptions {
  std::string city_id;
  Duration timeout = std::chrono::seconds(10);
  Duration stale_after = std::chrono::seconds(5);
  Duration store_period = std::chrono::seconds(60);
  // The model's parameters: fitted from the city's store (every district's windows) at start
  // and every refit period, and sent to each district for its share.
  double history_days = 7;
  Duration refit_period = std::chrono::hours(24);
  dds::LinkOptions link;
  std::function<void(const SkyObservation&)> on_sky;  // the districts' sky windows (the city's cloud field)
  std::function<void(const SegmentObservation&)> on_window;  // the districts' segment windows (the city's store and live map)
  std::function<void(const ObjectState&)> on_object;  // the districts' fused objects (the city's live map)
};

struct DistrictStatus {
  std::string id, hub_id;
  bool live = false;
  bool stand_in = false;                 // the city infers its segments itself now
  std::optional<UtcTime> last_health;    // the district's clock
  int64_t last_window_ms = 0;            // its last own DistrictTraffic
  std::string solver;                    // of that window
  uint32_t cameras_online = 0;
  int segments = 0;                      // owned, from the city's graph
};

struct CityStats {
  uint64_t windows = 0, stand_in_windows = 0, malformed = 0;
  // Windows whose prior went out before every live district's sums had come (a district
  // answering later than the city's phase): their empirical-Bayes prior leaves it out.
  uint64_t partial_priors = 0;
  // Samples refused because they claimed another district (or a camera another district
  // forwards) than the partition they came from.
  uint64_t impersonations = 0;
  double last_solve_ms = 0;
  int separator_size = 0;
};

class CityTraffic final : public TrafficSource {
 public:
  // `graph`: the city's road graph, every segment naming its district.
  static Result<std::unique_ptr<CityTraffic>> open(CityTrafficOptions options, const RoadGraph& graph, Store& store, const Clock& clock);
  ~CityTraffic() override;
  Status start();
  void stop();
  // Closes the federation link and opens it again with `link` (the hub's new revocation list:
  // Cyclone reads it when a participant is created), then sends every district its model
  // parameters again (the new writer holds none). Windows solved meanwhile go without the
  // districts' answers; the districts replay their windows once they meet the new link.
  Status reopen(const dds::LinkOptions& link);
  std::shared_ptr<const TrafficSnapshot> latest() const override;
  infer::FitReport last_fit() const override;
  std::vector<DistrictStatus> districts() const;
  CityStats stats() const;

 private:
  CityTraffic(CityTrafficOptions options, const RoadGraph& graph, Store& store, const Clock& clock);
  struct Window {
    std::map<std::string, livemap::federation::WindowSums> sums;
    std::map<std::string, livemap::federation::SeparatorShare> shares;
    MonoTime first{};
    MonoTime prior_sent{};
    std::optional<infer::WindowPrior> prior;
    bool solved = false;
  };
  struct District {
    DistrictStatus status;
    std::optional<MonoTime> last_heard;
    std::optional<livemap::federation::DistrictTraffic> own;      // its last own window
    std::optional<livemap::federation::DistrictTraffic> standin;  // the city's, while it stands in
    std::unique_ptr<infer::DistrictEstimator> estimator;          // the stand-in
    RoadGraph graph;                                              // its share of the city's graph
  };
  dds::CityHandlers handlers();
  District* heard(const std::string& district, const char* what);  // under mu_
  void loop();
  void step(MonoTime now);                                        // under mu_
  bool live(const District& d, MonoTime now) const;
  void solve(UtcTime t, Window& w);                               // under mu_
  void rebuild();                                                 // under mu_
  void refit(UtcTime now);                                        // without mu_
  infer::RoadModelParams stand_in_params(const std::string& district, const RoadGraph& share) const;  // under mu_
  CityTrafficOptions options_;
  const RoadGraph& graph_;
  Store& store_;
  const Clock& clock_;
  log::Logger log_;
  // Swapped by reopen while the loop publishes on it: each use loads its own reference.
  std::atomic<std::shared_ptr<dds::CityLink>> link_;
  std::mutex reopen_mu_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false, dirty_ = false;
  std::map<std::string, District> districts_;
  std::map<int64_t, Window> windows_;   // by window end (ms)
  std::vector<std::string> ids_;        // the city's segments, sorted
  std::vector<std::string> owner_;      // in ids_' order
  std::shared_ptr<const TrafficSnapshot> snapshot_;
  std::optional<UtcTime> last_stored_;
  std::optional<MonoTime> last_fit_;
  infer::FitReport fit_report_;
  std::map<std::string, livemap::federation::DistrictParams> params_;  // by district, as sent
  CityStats stats_;
  std::set<std::string> impersonators_;  // claim and partition pairs already logged
  std::thread thread_;
};

}  // namespace livemap::hub::federation
