// livemap-hub graph: loads a road graph (GeoJSON or OpenStreetMap) as the hub would, reports
// its junctions and topology problems, and checks that every segment the given camera
// configs measure is in it.
#pragma once

#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace livemap::hub {

struct GraphCliOptions {
  std::string graph;
  std::vector<std::string> cameras;
  std::string geojson_out;
  bool json = false;
};

CLI::App* add_graph_command(CLI::App& app, GraphCliOptions& o);
// Exit code: 0 the graph is usable and every camera segment maps onto it; 2 otherwise.
int run_graph_command(const GraphCliOptions& o);

}  // namespace livemap::hub
