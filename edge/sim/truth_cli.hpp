// `livemap-edge truth`: runs a scenario's traffic in real time beside its simulated cameras
// and writes every segment's truth (edge/sim/scenario.hpp, truth_json) to a file the hub
// serves at /api/v1/scene/truth (scene.truth_file), for the map's truth layer.
#pragma once

#include <filesystem>

#include <CLI/CLI.hpp>

namespace livemap::edge::sim {

struct TruthOptions {
  std::filesystem::path scenario;
  double epoch_unix_s = 0;   // as the cameras' source.epoch_unix_s
  std::filesystem::path out;
  double window_s = 300;
  double every_s = 5;
  double seconds = 0;        // 0: until SIGTERM
};

struct TruthCommand {
  CLI::App* command = nullptr;
  TruthOptions options;
};
void add_truth_command(CLI::App& app, TruthCommand& c);
// -1 when the command was not given; else the exit code.
int run_truth_command(const TruthCommand& c);

}  // namespace livemap::edge::sim
