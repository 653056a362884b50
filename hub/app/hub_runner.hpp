// The hub's lifecycle: open the store (migrations), restore live state, open the DDS link,
// bind HTTP; start them in dependency order; stop in reverse.
#pragma once

#include <memory>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/time.hpp"
#include "common/dds/link.hpp"
#include "hub/http/http.hpp"
#include "hub/ingest/ingest.hpp"
#include "hub/live/camera_registry.hpp"
#include "hub/store/store.hpp"

namespace livemap::hub {

class HubRunner {
 public:
  // Opens everything; fails with the first reason it cannot run (bad database, port taken).
  static Result<std::unique_ptr<HubRunner>> create(const config::HubConfig& config, const Clock& clock);
  ~HubRunner();
  Status start();
  void stop();
  uint16_t http_port() const { return server_->port(); }

 private:
  HubRunner(const config::HubConfig& config, const Clock& clock);
  config::HubConfig config_;
  const Clock& clock_;
  log::Logger log_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<CameraRegistry> registry_;
  std::unique_ptr<Ingest> ingest_;
  std::unique_ptr<dds::HubLink> link_;
  std::unique_ptr<http::Server> server_;
  bool running_ = false;
};

}  // namespace livemap::hub
