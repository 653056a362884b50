// livemap-hub streets: a road graph derived from a city's DSM and DEM (hub/scene/streets.hpp),
// written as the hub's GeoJSON (both directions of every street), with an optional preview
// image of the streets over the surface to check it by eye.
#pragma once

#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "hub/scene/streets.hpp"

namespace livemap::hub {

struct StreetsCliOptions {
  std::string dsm, dem, out, preview, name_prefix = "street";
  int epsg = 0;
  std::vector<double> origin = {0, 0, 0};
  double two_lane_width_m = 12;  // streets at least this wide get two lanes each way
  StreetOptions streets;
  bool json = false;
};

CLI::App* add_streets_command(CLI::App& app, StreetsCliOptions& o);
int run_streets_command(const StreetsCliOptions& o);

}  // namespace livemap::hub
