// livemap-bench subcommands. Each prints its figures as JSON (one line with --json), with
// baselines measured in the same run so that ratios survive a noisy machine.
#pragma once

#include <filesystem>

namespace livemap::bench {

struct GeorefOptions {
  std::filesystem::path dsm;
  int width = 1920, height = 1080;
  int rays = 20'000;
  int reference_rays = 2'000;
  int repeats = 3;
  double max_range_m = 500;
  double camera_height_m = 25;  // above the surface at the DSM's centre
  double look_ahead_m = 70;     // the image centre looks at the surface this far ahead
  bool json = false;
};
int run_georef(const GeorefOptions& o);

}  // namespace livemap::bench
