// livemap-edge: one camera's edge process.
#include <cstdio>

#include <CLI/CLI.hpp>

#include "common/cli/start.hpp"
#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/service_notifier.hpp"
#include "common/core/signals.hpp"
#include "common/core/version.hpp"
#include "common/dds/link.hpp"
#include "edge/app/edge_runner.hpp"
#include "edge/app/georeferencing.hpp"
#include "edge/app/replay.hpp"
#include "edge/app/segments_cli.hpp"
#include "edge/app/sky_cli.hpp"
#include "edge/appliance/appliance.hpp"
#include "edge/appliance/board.hpp"
#include "edge/capture/frame_source.hpp"
#include "edge/outbox/sender.hpp"
#include "edge/sim/simulated_source.hpp"
#include "edge/sim/truth_cli.hpp"

int main(int argc, char** argv) {
  using namespace livemap;
  CLI::App app{"livemap-edge: turns one camera into anonymous records for the hub"};
  cli::StartOptions start;
  cli::add_start_options(app, start, "Camera config");
  edge::SkyCommands sky_commands;
  edge::add_sky_commands(app, sky_commands);
  edge::ReplayCommand replay_command;
  edge::add_replay_command(app, replay_command);
  edge::SegmentsCommand segments_command;
  edge::add_segments_command(app, segments_command);
  edge::sim::TruthCommand truth_command;
  edge::sim::add_truth_command(app, truth_command);
  app.require_subcommand(0, 1);
  CLI11_PARSE(app, argc, argv);
  if (const int rc = edge::run_sky_commands(sky_commands); rc >= 0) return rc;
  if (const int rc = edge::run_replay_command(replay_command); rc >= 0) return rc;
  if (const int rc = edge::run_segments_command(segments_command); rc >= 0) return rc;
  if (const int rc = edge::sim::run_truth_command(truth_command); rc >= 0) return rc;
  int exit_code = 0;
  auto cfg = cli::load_config<config::CameraConfig>(
      start, "livemap-edge", [](const std::string& p, const std::vector<std::string>& o) { return config::load_camera(p, o); },
      [](const config::CameraConfig& c) { return "camera " + c.id; }, exit_code);
  if (!cfg) return exit_code;
  log::set_level(cfg->log_level);
  auto logger = log::component("edge.main");

  TerminationSignals signals;  // before any thread starts
  SystemClock clock;
  auto notifier = make_service_notifier();
  notifier->status("preparing georeferencing");
  std::unique_ptr<edge::Georeferencing> georef;
  if (cfg->role == config::CameraRole::kStreet) {
    // The georeferencing table is built (and cached) at start; sky cameras have none.
    auto prepared = edge::prepare_georeferencing(*cfg, logger);
    if (!prepared) {
      logger->critical("georeferencing: {}", prepared.error().message);
      return 1;
    }
    georef = std::move(*prepared);
  }
  config::SourceConfig source_config = cfg->source;
  if (source_config.width == 0) source_config.width = cfg->image.width;    // capture at the calibrated size
  if (source_config.height == 0) source_config.height = cfg->image.height;
  auto make_source = [&]() -> Result<std::unique_ptr<edge::FrameSource>> {
    if (source_config.kind != config::SourceKind::kSimulated) return edge::make_frame_source(source_config, clock);
    auto simulated = edge::sim::SimulatedSource::create(*cfg, clock);  // a city scenario's detections, no pixels
    if (!simulated) return std::move(simulated).error();
    return std::unique_ptr<edge::FrameSource>(std::move(*simulated));
  };
  auto source = make_source();
  if (!source) {
    logger->critical("{}", source.error().message);
    return 1;
  }
  const auto outbox_path = cfg->outbox.dir / (cfg->id + ".sqlite3");
  auto outbox = edge::Outbox::open(outbox_path,  cfg->id,
                                   {.max_records = static_cast<std::size_t>(cfg->outbox.max_records),
                                    .max_age = from_seconds(cfg->outbox.max_age_s)},
                                   clock);
  if (!outbox) {
    logger->critical("{}", outbox.error().message);
    return 1;
  }
  const edge::OutboxStats held = (*outbox)->stats();
  logger->info("outbox {}: {} records unacknowledged, last seq {}", outbox_path.string(), held.depth, held.last_seq);
  std::unique_ptr<edge::OutboxSender> sender;
  auto link = dds::EdgeLink::open({cfg->dds.domain_id, cfg->dds.config, true, dds::SecurityFiles::in_dir(cfg->dds.security_dir)}, cfg->id, [&sender](const HubAck& ack) {
    if (sender) sender->on_ack(ack);
  });
  if (!link) {
    logger->critical("DDS: {}", link.error().message);
    return 1;
  }
  sender = std::make_unique<edge::OutboxSender>(
      **outbox, **link, clock,
      edge::SenderOptions{.resend_after = from_seconds(cfg->outbox.resend_after_s), .hub_id = cfg->outbox.hub_id});
  edge::EdgeRunner runner(*cfg, std::move(*source), **link, clock, {}, outbox->get(),
                          [&sender](edge::ReliableRecord& r) { return sender->submit(r); });
  // The board: a missing profile, chip or line is an error in the log (naming the profile
  // field), and the unit runs on without that part.
  std::unique_ptr<edge::GpioProvider> gpio;
  std::unique_ptr<edge::Appliance> appliance;
  std::string thermal_zone;
  if (auto board = edge::load_board_of(*cfg)) {
    thermal_zone = board->profile.thermal_zone;
    if (cfg->appliance.gpio) gpio = edge::make_gpiod_provider("livemap-edge@" + cfg->id);
    appliance = std::make_unique<edge::Appliance>(board->profile, board->file.string(), cfg->appliance, gpio.get(), clock);
    appliance->start();
  } else {
    logger->error("board profile: {}; running without GPIO and temperature", board.error().message);
  }
  runner.attach(appliance.get(), notifier.get(), thermal_zone);
  if (georef) {
    if (auto st = runner.configure_street(std::move(georef)); !st) {
      logger->critical("{}", st.error().message);
      return 1;
    }
  }
  if (auto st = runner.configure_sky(); !st) {
    logger->critical("{}", st.error().message);
    return 1;
  }
  if (auto st = (*link)->start(); !st) {
    logger->critical("DDS: {}", st.error().message);
    return 1;
  }
  sender->start();
  if (auto st = runner.start(); !st) {
    logger->critical("{}", st.error().message);
    return 1;
  }
  logger->info("livemap-edge {} camera {} started", kVersion, cfg->id);
  notifier->status("waiting for the first frame");
  const int signo = signals.wait();
  logger->info("signal {}: stopping", signo);
  notifier->stopping();
  runner.stop();
  if (appliance) appliance->stop();
  sender->stop();
  (*link)->stop();
  return 0;
}
