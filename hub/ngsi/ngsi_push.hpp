// Pushes the hub's NGSI-LD entities to a context broker (Orion-LD, Scorpio, Stellio): after
// each traffic update (and at least every period while the live state changes) every
// TrafficFlowObserved entity goes to POST /ngsi-ld/v1/entityOperations/upsert in batches,
// replacing the broker's copy. A broker that is away or answers 5xx is retried with back-off
// and then gets the state of that moment; nothing waits on it but this thread.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/result.hpp"

namespace livemap::hub::ngsi {

// http[s]://host[:port][/path]: where the broker's /ngsi-ld/v1 lives.
struct BrokerUrl {
  bool tls = false;
  std::string host;
  uint16_t port = 0;
  std::string base;  // path before /ngsi-ld/v1, no trailing slash
};
Result<BrokerUrl> parse_broker_url(const std::string& url);

struct PushStats {
  uint64_t pushes = 0;          // complete pushes of every entity
  uint64_t batches = 0;         // upsert requests the broker accepted
  uint64_t entities = 0;        // entities in them
  uint64_t failures = 0;        // requests that failed (connection, timeout, non-2xx)
  uint64_t entity_errors = 0;   // entities a 207 answer reported as not upserted
};

class Pusher {
 public:
  struct Source {
    // The entities to push (normalised NGSI-LD, without @context).
    std::function<std::vector<nlohmann::json>()> entities;
    // Changes with each traffic update: pushed at once.
    std::function<uint64_t()> traffic_version;
    // Changes with the live camera windows: pushed at most once a period.
    std::function<uint64_t()> live_version;
  };
  static Result<std::unique_ptr<Pusher>> create(const config::NgsiLdConfig& config, Source source);
  ~Pusher();
  Pusher(const Pusher&) = delete;
  Pusher& operator=(const Pusher&) = delete;
  void start();
  void stop();
  PushStats stats() const;

 private:
  Pusher(const config::NgsiLdConfig& config, BrokerUrl url, Source source);
  void loop();
  bool push_all();
  // One POST; the HTTP status (0: no answer) and the body.
  std::pair<int, std::string> post(const std::string& body);

  config::NgsiLdConfig config_;
  BrokerUrl url_;
  Source source_;
  log::Logger log_;
  std::atomic<uint64_t> pushes_{0}, batches_{0}, entities_{0}, failures_{0}, entity_errors_{0};
  std::mutex mu_;
  std::condition_variable wake_;
  bool stopping_ = false, started_ = false;
  std::thread thread_;
};

}  // namespace livemap::hub::ngsi
