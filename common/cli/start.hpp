// The start-up every livemap binary shares: --config FILE, --set key.path=value overrides,
// --check-config and --version, and the exit codes that go with them (0 done, 2 bad command
// line or config).
#pragma once

#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/core/result.hpp"
#include "common/core/version.hpp"

namespace livemap::cli {

struct StartOptions {
  std::string config_path;
  std::vector<std::string> overrides;
  bool check_only = false;
  bool version = false;
};

inline void add_start_options(CLI::App& app, StartOptions& o, const std::string& config_what) {
  app.add_option("-c,--config", o.config_path, config_what + " (YAML)");
  app.add_option("--set", o.overrides, "Override a config field before validation: key.path=value")->take_all();
  app.add_flag("--check-config", o.check_only, "Validate the config and exit");
  app.add_flag("--version", o.version, "Print the version and exit");
}

// Loads the config, or says why the binary stops here: the exit code is set when it should.
template <class Config, class Load, class Describe>
std::optional<Config> load_config(const StartOptions& o, const char* binary, Load load, Describe describe, int& exit_code) {
  exit_code = -1;
  if (o.version) {
    std::printf("%s %s (%s)\n", binary, kVersion, kGitRevision);
    exit_code = 0;
    return std::nullopt;
  }
  if (o.config_path.empty()) {
    std::fprintf(stderr, "%s: --config is required\n", binary);
    exit_code = 2;
    return std::nullopt;
  }
  Result<Config> cfg = load(o.config_path, o.overrides);
  if (!cfg) {
    std::fprintf(stderr, "%s: %s\n", binary, cfg.error().message.c_str());
    exit_code = 2;
    return std::nullopt;
  }
  if (o.check_only) {
    std::printf("%s: ok (%s)\n", o.config_path.c_str(), describe(*cfg).c_str());
    exit_code = 0;
    return std::nullopt;
  }
  return std::move(*cfg);
}

}  // namespace livemap::cli
