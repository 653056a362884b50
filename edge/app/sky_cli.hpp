// `livemap-edge sky` and `livemap-edge sky-train`: the sky analysis of one image, and
// training the cloud classifier from annotated images.
#pragma once

#include <CLI/CLI.hpp>

namespace livemap::edge {

// Adds both subcommands to `app`; after parsing, run_sky_commands returns the exit code of
// the one given, or -1 when none was.
struct SkyCommands {
  CLI::App* sky = nullptr;
  CLI::App* train = nullptr;
  std::string image, valid_mask, mask_out, model, config;
  std::vector<std::string> overrides;
  bool json = false;
  bool threshold = false;
  std::string images_dir, annotations_dir, out;
  int trees = 24;
  double working_scale = 0.5;
};
void add_sky_commands(CLI::App& app, SkyCommands& c);
int run_sky_commands(const SkyCommands& c);

}  // namespace livemap::edge
