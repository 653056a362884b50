// livemap-edge: one camera's edge process.
#include <cstdio>

#include <CLI/CLI.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/signals.hpp"
#include "common/core/version.hpp"
#include "common/dds/link.hpp"
#include "edge/app/edge_runner.hpp"
#include "edge/app/georeferencing.hpp"
#include "edge/capture/frame_source.hpp"

int main(int argc, char** argv) {
  using namespace livemap;
  CLI::App app{"livemap-edge: turns one camera into anonymous records for the hub"};
  std::string config_path;
  std::vector<std::string> overrides;
  bool check_only = false;
  bool version = false;
  app.add_option("-c,--config", config_path, "Camera config (YAML)");
  app.add_option("--set", overrides, "Override a config field before validation: key.path=value")->take_all();
  app.add_flag("--check-config", check_only, "Validate the config and exit");
  app.add_flag("--version", version, "Print the version and exit");
  CLI11_PARSE(app, argc, argv);
  if (version) {
    std::printf("livemap-edge %s (%s)\n", kVersion, kGitRevision);
    return 0;
  }
  if (config_path.empty()) {
    std::fprintf(stderr, "livemap-edge: --config is required\n");
    return 2;
  }
  auto cfg = config::load_camera(config_path, overrides);
  if (!cfg) {
    std::fprintf(stderr, "livemap-edge: %s\n", cfg.error().message.c_str());
    return 2;
  }
  if (check_only) {
    std::printf("%s: ok (camera %s)\n", config_path.c_str(), cfg->id.c_str());
    return 0;
  }
  log::set_level(cfg->log_level);
  auto logger = log::component("edge.main");

  TerminationSignals signals;  // before any thread starts
  SystemClock clock;
  auto georef = edge::prepare_georeferencing(*cfg, logger);
  if (!georef) {
    logger->critical("georeferencing: {}", georef.error().message);
    return 1;
  }
  auto source = edge::make_frame_source(cfg->source, clock);
  if (!source) {
    logger->critical("{}", source.error().message);
    return 1;
  }
  auto link = dds::EdgeLink::open({cfg->dds.domain_id, cfg->dds.config}, cfg->id, [](const HubAck&) {});
  if (!link) {
    logger->critical("DDS: {}", link.error().message);
    return 1;
  }
  edge::EdgeRunner runner(*cfg, std::move(*source), **link, clock);
  if (auto st = (*link)->start(); !st) {
    logger->critical("DDS: {}", st.error().message);
    return 1;
  }
  if (auto st = runner.start(); !st) {
    logger->critical("{}", st.error().message);
    return 1;
  }
  logger->info("livemap-edge {} camera {} started", kVersion, cfg->id);
  const int signo = signals.wait();
  logger->info("signal {}: stopping", signo);
  runner.stop();
  (*link)->stop();
  return 0;
}
