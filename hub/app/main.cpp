// livemap-hub: the aggregator.
#include <cstdio>

#include <CLI/CLI.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/signals.hpp"
#include "common/core/version.hpp"
#include "hub/app/hub_runner.hpp"

int main(int argc, char** argv) {
  using namespace livemap;
  CLI::App app{"livemap-hub: collects edge records, stores them and serves the live map"};
  std::string config_path;
  std::vector<std::string> overrides;
  bool check_only = false;
  bool version = false;
  app.add_option("-c,--config", config_path, "Hub config (YAML)");
  app.add_option("--set", overrides, "Override a config field before validation: key.path=value")->take_all();
  app.add_flag("--check-config", check_only, "Validate the config and exit");
  app.add_flag("--version", version, "Print the version and exit");
  CLI11_PARSE(app, argc, argv);
  if (version) {
    std::printf("livemap-hub %s (%s)\n", kVersion, kGitRevision);
    return 0;
  }
  if (config_path.empty()) {
    std::fprintf(stderr, "livemap-hub: --config is required\n");
    return 2;
  }
  auto cfg = config::load_hub(config_path, overrides);
  if (!cfg) {
    std::fprintf(stderr, "livemap-hub: %s\n", cfg.error().message.c_str());
    return 2;
  }
  if (check_only) {
    std::printf("%s: ok (hub %s, %zu cameras)\n", config_path.c_str(), cfg->id.c_str(), cfg->cameras.size());
    return 0;
  }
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
  std::printf("livemap-hub listening on http://%s:%u/\n", cfg->http.bind_address.c_str(), (*hub)->http_port());
  std::fflush(stdout);
  const int signo = signals.wait();
  logger->info("signal {}: stopping", signo);
  (*hub)->stop();
  return 0;
}
