#include "hub/app/graph_cli.hpp"

#include <cstdio>
#include <fstream>

#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "hub/graph/road_graph.hpp"

namespace livemap::hub {

CLI::App* add_graph_command(CLI::App& app, GraphCliOptions& o) {
  auto* c = app.add_subcommand("graph", "Check a road graph (GeoJSON, .osm, .osm.pbf) and the camera segments that map onto it");
  c->add_option("graph", o.graph, "Road graph file")->required();
  c->add_option("--camera", o.cameras, "Camera config whose segments and count lines must be in the graph")->check(CLI::ExistingFile);
  c->add_option("--geojson-out", o.geojson_out, "Write the graph as the hub's GeoJSON (e.g. converted from OpenStreetMap)");
  c->add_flag("--json", o.json, "One JSON line");
  return c;
}

int run_graph_command(const GraphCliOptions& o) {
  OsmLoadReport report;
  auto g = RoadGraph::load(o.graph, &report);
  if (!g) {
    std::fprintf(stderr, "livemap-hub graph: %s\n", g.error().message.c_str());
    return 2;
  }
  std::vector<std::string> unmapped;
  for (const auto& path : o.cameras) {
    auto cam = config::load_camera(path);
    if (!cam) {
      std::fprintf(stderr, "livemap-hub graph: %s\n", cam.error().message.c_str());
      return 2;
    }
    for (const auto& s : cam->segments) {
      if (!g->find(s.id)) unmapped.push_back(path + ": segments[].id \"" + s.id + "\" is not in the graph");
    }
    for (const auto& l : cam->count_lines) {
      if (!l.segment.empty() && !g->find(l.segment)) unmapped.push_back(path + ": count line \"" + l.id + "\" feeds segment \"" + l.segment + "\", not in the graph");
    }
  }
  const GraphSummary s = g->summary();
  if (!o.geojson_out.empty()) {
    std::ofstream out(o.geojson_out);
    out << g->to_geojson() << '\n';
    if (!out) {
      std::fprintf(stderr, "livemap-hub graph: %s cannot be written\n", o.geojson_out.c_str());
      return 2;
    }
  }
  if (o.json) {
    nlohmann::json j{{"segments", s.segments}, {"nodes", s.nodes}, {"straight", s.straight}, {"merges", s.merges}, {"splits", s.splits},
                     {"crossings", s.crossings}, {"sources", s.sources}, {"sinks", s.sinks}, {"warnings", report.warnings},
                     {"unmapped_camera_segments", unmapped}};
    if (report.ways) j["osm"] = {{"ways", report.ways}, {"missing_nodes", report.missing_nodes}, {"loops_dropped", report.loops_dropped}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("%s: %zu segments, %zu nodes: %zu straight, %zu merges, %zu splits, %zu crossings, %zu sources, %zu sinks\n",
                o.graph.c_str(), s.segments, s.nodes, s.straight, s.merges, s.splits, s.crossings, s.sources, s.sinks);
    if (report.ways) std::printf("  OpenStreetMap: %s\n", report.summary().c_str());
    for (const auto& w : report.warnings) std::printf("  warning: %s\n", w.c_str());
    for (const auto& u : unmapped) std::printf("  error: %s\n", u.c_str());
  }
  return unmapped.empty() ? 0 : 2;
}

}  // namespace livemap::hub
