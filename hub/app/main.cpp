// livemap-hub: the aggregator.
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <thread>

#include <fmt/format.h>

#include <CLI/CLI.hpp>

#include "common/cli/start.hpp"
#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/service_notifier.hpp"
#include "common/core/signals.hpp"
#include "common/core/version.hpp"
#include "hub/app/backtest_cli.hpp"
#include "hub/app/backup_cli.hpp"
#include "hub/app/graph_cli.hpp"
#include "hub/app/streets_cli.hpp"
#include "hub/app/hub_runner.hpp"
#include "hub/app/token_cli.hpp"
#include "hub/graph/road_graph.hpp"

int main(int argc, char** argv) {
  using namespace livemap;
  CLI::App app{"livemap-hub: collects edge records, stores them and serves the live map"};
  cli::StartOptions start;
  cli::add_start_options(app, start, "Hub config");
  hub::BacktestCliOptions backtest;
  auto* backtest_cmd = hub::add_backtest_command(app, backtest);
  hub::GraphCliOptions graph;
  auto* graph_cmd = hub::add_graph_command(app, graph);
  hub::StreetsCliOptions streets;
  auto* streets_cmd = hub::add_streets_command(app, streets);
  hub::BackupCliOptions backup;
  auto* backup_cmd = hub::add_backup_command(app, backup);
  hub::TokenCliOptions token;
  auto* token_cmd = hub::add_token_command(app, token);
  app.require_subcommand(0, 1);
  CLI11_PARSE(app, argc, argv);
  if (backtest_cmd->parsed()) return hub::run_backtest_command(backtest);
  if (graph_cmd->parsed()) return hub::run_graph_command(graph);
  if (streets_cmd->parsed()) return hub::run_streets_command(streets);
  if (backup_cmd->parsed()) return hub::run_backup_command(backup);
  if (token_cmd->parsed()) return hub::run_token_command(token);
  int exit_code = 0;
  auto cfg = cli::load_config<config::HubConfig>(
      start, "livemap-hub",
      [&start](const std::string& p, const std::vector<std::string>& o) -> Result<config::HubConfig> {
        auto c = config::load_hub(p, o);
        // --check-config checks what the hub would load at start: the road graph too.
        if (c && start.check_only && !c->road_graph.empty()) {
          if (auto g = hub::RoadGraph::load(c->road_graph); !g) return std::move(g).error().with_context("road_graph");
        }
        return c;
      },
      [](const config::HubConfig& c) { return "hub " + c.id + ", " + std::to_string(c.cameras.size()) + " cameras"; }, exit_code);
  if (!cfg) return exit_code;
  log::set_level(cfg->log_level);
  auto logger = log::component("hub.main");

  TerminationSignals signals;  // before any thread starts
  SystemClock clock;
  auto hub = hub::HubRunner::create(*cfg, clock);
  if (!hub) {
    logger->critical("{}", hub.error().message);
    return 1;
  }
  if (auto st = (*hub)->start(); !st) {
    logger->critical("{}", st.error().message);
    return 1;
  }
  const char* scheme = cfg->http.tls_cert_file.empty() ? "http" : "https";
  std::printf("livemap-hub listening on %s://%s:%u/\n", scheme, cfg->http.bind_address.c_str(), (*hub)->http_port());
  std::fflush(stdout);
  // READY once the store, the DDS link and HTTP are up; the watchdog is pinged while the
  // hub's own loops keep turning (HubRunner::alive).
  auto notifier = make_service_notifier();
  notifier->ready(fmt::format("serving {}://{}:{}/, {} cameras", scheme, cfg->http.bind_address, (*hub)->http_port(), cfg->cameras.size()));
  std::thread watchdog;
  std::mutex watchdog_mu;
  std::condition_variable watchdog_wake;
  bool stopping = false;
  if (const auto interval = notifier->watchdog_interval()) {
    watchdog = std::thread([&, interval = *interval] {
      std::unique_lock lock(watchdog_mu);
      std::string last_fault;
      while (!watchdog_wake.wait_for(lock, interval / 3, [&] { return stopping; })) {
        if ((*hub)->alive(clock.mono_now(), interval)) notifier->watchdog();
        // A store that cannot write is reported, not restarted: a restart frees no disk.
        std::string fault = (*hub)->store_fault();
        if (fault != last_fault) {
          notifier->status(fault.empty() ? "serving; the store writes again" : "DEGRADED: " + fault);
          last_fault = std::move(fault);
        }
      }
    });
  }
  const int signo = signals.wait();
  logger->info("signal {}: stopping", signo);
  notifier->stopping();
  {
    std::lock_guard lock(watchdog_mu);
    stopping = true;
  }
  watchdog_wake.notify_all();
  if (watchdog.joinable()) watchdog.join();
  (*hub)->stop();
  return 0;
}
