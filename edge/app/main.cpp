// livemap-edge: one camera's edge process.
#include <cstdio>

#include <CLI/CLI.hpp>

#include "common/cli/start.hpp"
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
  cli::StartOptions start;
  cli::add_start_options(app, start, "Camera config");
  CLI11_PARSE(app, argc, argv);
  int exit_code = 0;
  auto cfg = cli::load_config<config::CameraConfig>(
      start, "livemap-edge", [](const std::string& p, const std::vector<std::string>& o) { return config::load_camera(p, o); },
      [](const config::CameraConfig& c) { return "camera " + c.id; }, exit_code);
  if (!cfg) return exit_code;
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
