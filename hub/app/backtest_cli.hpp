// livemap-hub backtest: how far to trust inferred segments, measured on real sensor series.
// Reads the dataset files, hides sensors, runs hub/infer's backtest and prints the scores.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

namespace livemap::hub {

struct BacktestCliOptions {
  std::string dataset;  // metr-la | denhaag
  std::string train, test, adjacency, locations, distances, sensors, holdout_sensors, predictions_out;
  double holdout_fraction = -1;
  unsigned seed = 1;
  int cv_steps = 288;
  bool json = false;
};

CLI::App* add_backtest_command(CLI::App& app, BacktestCliOptions& o);
// Exit code: 0 done, 2 bad input (the message names the file and what was wrong).
int run_backtest_command(const BacktestCliOptions& o);

}  // namespace livemap::hub
