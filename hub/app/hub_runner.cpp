#include "hub/app/hub_runner.hpp"

#include "hub/api/api.hpp"

namespace livemap::hub {

HubRunner::HubRunner(const config::HubConfig& config, const Clock& clock)
    : config_(config), clock_(clock), log_(log::component("hub.runner")) {}

HubRunner::~HubRunner() { stop(); }

Result<std::unique_ptr<HubRunner>> HubRunner::create(const config::HubConfig& config, const Clock& clock) {
  std::unique_ptr<HubRunner> h(new HubRunner(config, clock));
  auto store = open_sqlite_store({.path = config.database.path}, clock);
  if (!store) return std::move(store).error().with_context("database");
  h->store_ = std::move(*store);

  const auto offline_after = std::chrono::duration_cast<Duration>(std::chrono::duration<double>(config.ingest.offline_after_s));
  h->registry_ = std::make_unique<CameraRegistry>(config.cameras, offline_after);
  auto rows = h->store_->camera_status();
  if (!rows) return std::move(rows).error().with_context("reading camera_status");
  for (const auto& row : *rows) h->registry_->restore(row.health, row.t_received);

  h->ingest_ = std::make_unique<Ingest>(config.ingest, *h->registry_, *h->store_, clock);

  auto link = dds::HubLink::open({config.dds.domain_id, config.dds.config}, *h->ingest_);
  if (!link) return std::move(link).error().with_context("DDS");
  h->link_ = std::move(*link);

  http::Router router;
  add_api_routes(router, ApiContext{*h->registry_, *h->store_, *h->ingest_, clock});
  auto server = http::Server::create({.bind_address = config.http.bind_address,
                                      .port = static_cast<uint16_t>(config.http.port),
                                      .threads = config.http.threads},
                                     std::move(router));
  if (!server) return std::move(server).error();
  h->server_ = std::move(*server);
  return h;
}

Status HubRunner::start() {
  if (auto st = store_->start(); !st) return st;
  if (auto st = link_->start(); !st) return st;
  if (auto st = server_->start(); !st) return st;
  running_ = true;
  log_->info("hub {} running: {} cameras registered, database {}", config_.id, config_.cameras.size(),
             config_.database.path.string());
  return ok();
}

void HubRunner::stop() {
  if (!running_) return;
  running_ = false;
  server_->stop();
  link_->stop();
  store_->stop();
  log_->info("stopped");
}

}  // namespace livemap::hub
