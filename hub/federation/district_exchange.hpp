// A district hub's link to its city hub: each traffic window's exchange (WindowExchange, on the
// traffic thread, waiting at most the exchange timeout for each answer), its results as
// DistrictTraffic, and a heartbeat every health period.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "common/core/log.hpp"
#include "common/dds/federation.hpp"
#include "hub/store/store.hpp"
#include "hub/traffic/traffic_service.hpp"

namespace livemap::hub::federation {

struct DistrictExchangeOptions {
  std::string district, hub_id;
  Duration timeout = std::chrono::seconds(10);
  Duration health_period = std::chrono::seconds(1);
  dds::LinkOptions link;
  // A window another district forwarded: the hub takes the ones of segments it owns seen by
  // cameras not its own (a camera at the border that sees across it) into its live state, so
  // its inference and fusion have every camera on its segments. Returns whether it took it.
  std::function<bool(const SegmentObservation&)> on_border_window;
};

struct DistrictExchangeStats {
  uint64_t windows_with_city = 0, windows_alone = 0;
  uint64_t replays = 0, windows_replayed = 0;
  uint64_t border_windows = 0;  // other districts' cameras' windows of this district's segments, taken
  uint64_t objects_forwarded = 0;  // fused-object samples sent to the city
};

ObjectState district_track(const std::string& district, const fusion::FusedObject& f);

class DistrictExchange final : public WindowExchange {
 public:
  // `store` (may be null): where the windows are replayed from when the city comes back.
  static Result<std::unique_ptr<DistrictExchange>> open(DistrictExchangeOptions options, const Clock& clock,
                                                        std::function<uint32_t()> cameras_online, Store* store = nullptr);
  ~DistrictExchange() override;
  Status start();
  void stop();
  // Closes the federation link and opens it again with `link` (the hub's new revocation list:
  // Cyclone reads it when a participant is created). What the district sends meanwhile is
  // not sent; the windows among it are replayed once the new link meets the city.
  Status reopen(const dds::LinkOptions& link);

  std::optional<infer::WindowPrior> prior(UtcTime t, const infer::MeasurementSums& sums) override;
  std::optional<std::pair<infer::SeparatorBelief, infer::SeparatorBelief>> beliefs(UtcTime t, const infer::DistrictSchur& schur) override;
  void published(const TrafficSnapshot& snapshot, const infer::DistrictEvidence& evidence, bool with_city) override;
  std::optional<UtcTime> city_fit() const override;
  std::optional<infer::RoadModelParams> city_params(const infer::RoadTopology& topo) const override;
  DistrictExchangeStats stats() const;
  // A sky camera's window this district accepted: forwarded for the city's cloud field.
  void forward(const SkyObservation& o);
  // A segment window this district accepted: forwarded for the city's windows and rollups.
  void forward(const SegmentObservation& o);
  // The district's fused live objects that changed (each as a track of the district, its
  // random fused id for a track id) and the ones gone: the city's live map.
  void forward(const std::vector<LiveFused>& changed, const std::vector<uint64_t>& gone);

 private:
  DistrictExchange(DistrictExchangeOptions options, const Clock& clock, std::function<uint32_t()> cameras_online);
  dds::DistrictHandlers handlers();
  void health_loop();
  void heartbeat();
  // Forwards again every stored window received since `from`: what a city hub that was away
  // (or not yet there) missed. Its store settles the duplicates.
  void replay(UtcTime from);
  DistrictExchangeOptions options_;
  const Clock& clock_;
  std::function<uint32_t()> cameras_online_;
  Store* store_ = nullptr;
  log::Logger log_;
  // Swapped by reopen while other threads publish on it: each use loads its own reference.
  std::atomic<std::shared_ptr<dds::DistrictLink>> link_;
  std::atomic<uint64_t> link_generation_{0};
  std::mutex reopen_mu_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::map<int64_t, livemap::federation::WindowPrior> priors_;       // by window end (ms)
  std::map<int64_t, livemap::federation::SeparatorBelief> beliefs_;
  std::optional<livemap::federation::DistrictParams> params_;        // the city's latest fit for this district
  bool stopping_ = false;
  std::atomic<int64_t> last_window_ms_{0};
  std::atomic<int64_t> last_contact_ms_{0};  // the city's last answer (a prior or a belief), ms
  std::atomic<uint32_t> owned_{0};
  DistrictExchangeStats stats_;
  std::thread health_;
};

}  // namespace livemap::hub::federation
