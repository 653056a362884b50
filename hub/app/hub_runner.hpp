// The hub's lifecycle: open the store (migrations), load the road graph, restore live state,
// open the DDS link, bind HTTP; start them in dependency order; stop in reverse.
#pragma once

#include <atomic>

#include <condition_variable>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <thread>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/time.hpp"
#include "common/dds/link.hpp"
#include "common/geometry/crs.hpp"
#include "hub/api/api.hpp"
#include "hub/api/metrics.hpp"
#include "hub/mqtt/mqtt_publisher.hpp"
#include "hub/ngsi/ngsi_push.hpp"
#include "hub/clouds/cloud_service.hpp"
#include <nlohmann/json.hpp>

#include "hub/federation/city_traffic.hpp"
#include "hub/federation/district_exchange.hpp"
#include "hub/traffic/traffic_service.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/http/http.hpp"
#include "hub/ingest/ingest.hpp"
#include "hub/live/camera_registry.hpp"
#include "hub/live/live_map.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

// The map page this hub serves when http.web_root is empty: the build's, else the installed one.
std::filesystem::path default_web_root();

class HubRunner {
 public:
  // Opens everything; fails with the first reason it cannot run (bad database, port taken,
  // broken road graph, unreadable token file).
  static Result<std::unique_ptr<HubRunner>> create(const config::HubConfig& config, const Clock& clock);
  ~HubRunner();
  Status start();
  void stop();
  uint16_t http_port() const { return server_->port(); }
  // For the service watchdog: the hub's periodic loop turned within `within`.
  // Why the store cannot write (empty: it can), for the service status.
  std::string store_fault() const { return store_->stats().fault; }
  bool alive(MonoTime now, Duration within) const;

 private:
  HubRunner(const config::HubConfig& config, const Clock& clock);
  void stream_loop();
  // Logs each DDS writer on an edge topic that the hub's readers do not match (seen in two
  // checks running), once, and keeps their number for /metrics.
  void check_unmatched_writers();
  // Logs, per camera and at most once a minute, the samples fusion refused since the last
  // check (going back in time, duplicate track ids, outside the camera's own coverage).
  void log_fusion_refusals(MonoTime now);
  struct RefusalsSeen {
    uint64_t total = 0;
    MonoTime logged{};
  };
  std::map<std::string, RefusalsSeen> refusals_seen_;  // stream thread
  // DDS Security: when dds.security_dir/crl.pem changes, reopens the link on it.
  void reload_revocations();
  std::optional<std::filesystem::file_time_type> crl_time() const;
  dds::LinkOptions link_options() const;
  dds::LinkOptions federation_link_options() const;
  nlohmann::json federation_json() const;
  // HTTP: a changed token file replaces the token set; a changed certificate or key, the TLS
  // context of new connections. A file that does not load is logged and the old one kept.
  void reload_http_files();

  config::HubConfig config_;
  const Clock& clock_;
  log::Logger log_;
  std::unique_ptr<Store> store_;
  RoadGraph graph_;
  std::optional<geometry::SiteProjection> projection_;
  std::unique_ptr<CameraRegistry> registry_;
  std::unique_ptr<LiveMap> live_;
  std::unique_ptr<Ingest> ingest_;
  std::unique_ptr<clouds::CloudService> clouds_;
  std::unique_ptr<federation::DistrictExchange> district_;  // federation.role district
  std::unique_ptr<federation::CityTraffic> city_;           // federation.role city
  std::unique_ptr<TrafficService> traffic_;                 // null on a city hub
  const TrafficSource* traffic_source_ = nullptr;           // what the API reads
  std::unique_ptr<Scene> scene_;
  std::unique_ptr<HubMetrics> metrics_;
  std::shared_ptr<http::Broadcaster> stream_;
  std::mutex link_mu_;                   // link_ is replaced when the revocation list changes
  std::unique_ptr<dds::HubLink> link_;
  std::optional<std::filesystem::file_time_type> crl_time_;
  std::unique_ptr<http::Server> server_;
  std::shared_ptr<http::Access> access_;
  std::optional<std::filesystem::file_time_type> token_time_, tls_time_;
  std::thread stream_thread_;
  std::mutex mu_;
  std::condition_variable wake_;
  bool stopping_ = false;
  std::atomic<bool> running_{false};
  std::atomic<int64_t> stream_tick_ns_{0};  // steady_clock time of the stream loop's last turn
  // The fusion stage's updates (stream loop): how many, their total and last duration.
  std::atomic<uint64_t> fusion_updates_{0};
  std::atomic<uint64_t> district_objects_refused_{0};  // city: districts' live objects refused
  std::atomic<int64_t> fusion_update_ns_total_{0}, fusion_update_ns_last_{0};
  std::atomic<std::size_t> unmatched_writers_{0};
  std::set<std::string> unmatched_seen_;      // writer GUIDs unmatched at the last check
  std::set<std::string> unmatched_logged_;    // logged already (bounded)
  // Last, so they go first: the MQTT publisher reads everything above through api_.
  std::unique_ptr<ApiContext> api_;
  std::unique_ptr<mqtt::Publisher> mqtt_;
  std::unique_ptr<ngsi::Pusher> ngsi_;
};

}  // namespace livemap::hub
