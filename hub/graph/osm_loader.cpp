// Road graphs from OpenStreetMap extracts (.osm XML or .osm.pbf) with libosmium.
#include <algorithm>
#include <map>
#include <set>

#include <fmt/format.h>
#include <osmium/handler.hpp>
#include <osmium/handler/node_locations_for_ways.hpp>
#include <osmium/index/map/sparse_mem_array.hpp>
#include <osmium/io/any_input.hpp>
#include <osmium/osm/way.hpp>
#include <osmium/visitor.hpp>

#include "hub/graph/road_graph.hpp"

namespace livemap::hub {

namespace {

// Highways motor traffic uses (OSM wiki "Key:highway"); footways, paths, tracks are left out
// (flow conservation between roads and footways would mix vehicles and walkers). A
// living_street, where people walk on the carriageway, is a mixed segment.
const std::set<std::string> kDrivable = {"motorway", "trunk", "primary", "secondary", "tertiary", "unclassified", "residential",
                                         "motorway_link", "trunk_link", "primary_link", "secondary_link", "tertiary_link",
                                         "living_street", "service", "road"};

struct OsmWay {
  int64_t id = 0;
  std::vector<std::pair<int64_t, LonLat>> nodes;  // located nodes only
  std::string name;
  int oneway = 0;  // 0 both ways, 1 forward, -1 backward
  int lanes = 0, lanes_forward = 0, lanes_backward = 0;
  SegmentMode mode = SegmentMode::kRoad;
  std::size_t missing_nodes = 0;
};

int parse_int(const char* v) {
  if (!v) return 0;
  try {
    return std::max(0, std::stoi(v));
  } catch (...) {
    return 0;
  }
}

class WayCollector : public osmium::handler::Handler {
 public:
  std::vector<OsmWay> ways;
  void way(const osmium::Way& w) {
    const char* hw = w.tags()["highway"];
    if (!hw || !kDrivable.count(hw)) return;
    const char* area = w.tags()["area"];
    if (area && std::string(area) == "yes") return;
    OsmWay o;
    o.id = w.id();
    if (const char* n = w.tags()["name"]) o.name = n;
    if (std::string(hw) == "living_street") o.mode = SegmentMode::kMixed;
    const std::string ow = w.tags()["oneway"] ? w.tags()["oneway"] : "";
    const std::string junction = w.tags()["junction"] ? w.tags()["junction"] : "";
    if (ow == "yes" || ow == "true" || ow == "1") o.oneway = 1;
    else if (ow == "-1" || ow == "reverse") o.oneway = -1;
    else if (ow != "no" && (std::string(hw) == "motorway" || junction == "roundabout" || junction == "circular")) o.oneway = 1;
    o.lanes = parse_int(w.tags()["lanes"]);
    o.lanes_forward = parse_int(w.tags()["lanes:forward"]);
    o.lanes_backward = parse_int(w.tags()["lanes:backward"]);
    for (const auto& nr : w.nodes()) {
      if (!nr.location().valid()) {
        ++o.missing_nodes;  // the way refers to a node the extract does not hold
        continue;
      }
      o.nodes.emplace_back(nr.ref(), LonLat{nr.location().lon(), nr.location().lat()});
    }
    ways.push_back(std::move(o));
  }
};

}  // namespace

Result<RoadGraph> RoadGraph::load_osm(const std::filesystem::path& file, OsmLoadReport* report) {
  if (!std::filesystem::exists(file)) return make_error(ErrorCode::kNotFound, "road graph " + file.string() + " does not exist");
  WayCollector ways;
  try {
    using Index = osmium::index::map::SparseMemArray<osmium::unsigned_object_id_type, osmium::Location>;
    Index index;
    osmium::handler::NodeLocationsForWays<Index> locations(index);
    locations.ignore_errors();  // missing nodes are counted per way, not fatal
    osmium::io::Reader reader(file.string(), osmium::osm_entity_bits::node | osmium::osm_entity_bits::way);
    osmium::apply(reader, locations, ways);
    reader.close();
  } catch (const std::exception& e) {
    return make_error(ErrorCode::kInvalidArgument, file.string() + ": not a readable OpenStreetMap file: " + e.what());
  }
  OsmLoadReport rep;
  // A way is cut at every node another drivable way shares (an intersection) and at its ends.
  std::map<int64_t, int> uses;
  for (const OsmWay& w : ways.ways) {
    for (std::size_t k = 0; k < w.nodes.size(); ++k) {
      if (k > 0 && w.nodes[k].first == w.nodes[k - 1].first) continue;
      ++uses[w.nodes[k].first];
    }
  }
  RoadGraph g;
  for (const OsmWay& w : ways.ways) {
    ++rep.ways;
    rep.missing_nodes += w.missing_nodes;
    if (w.missing_nodes) ++rep.ways_with_missing_nodes;
    if (w.nodes.size() < 2) continue;
    std::size_t start = 0;
    int piece = 0;
    for (std::size_t k = 1; k < w.nodes.size(); ++k) {
      const bool cut = k + 1 == w.nodes.size() || uses[w.nodes[k].first] > 1;
      if (!cut) continue;
      std::vector<LonLat> line;
      for (std::size_t i = start; i <= k; ++i) line.push_back(w.nodes[i].second);
      const std::string from = "n" + std::to_string(w.nodes[start].first), to = "n" + std::to_string(w.nodes[k].first);
      start = k;
      if (from == to) {
        ++rep.loops_dropped;  // a closed way with no other junction on it
        continue;
      }
      const double length = geodesic_length_m(line);
      if (!(length > 0.5)) {
        ++rep.short_pieces_dropped;
        continue;
      }
      Status added = ok();
      auto add = [&](const std::string& id, const std::string& a, const std::string& b, std::vector<LonLat> geom, int lanes, bool oneway) {
        if (!added) return;
        added = g.insert({id, a, b, length, std::clamp(lanes, 1, 16), oneway, w.name, std::move(geom), w.mode}, fmt::format("way {}", w.id));
      };
      const std::string base = fmt::format("w{}-{}", w.id, piece++);
      if (w.oneway != 0) {
        const int lanes = w.lanes ? w.lanes : 1;
        if (w.oneway > 0) add(base, from, to, line, lanes, true);
        else add(base, to, from, std::vector<LonLat>(line.rbegin(), line.rend()), lanes, true);
      } else {
        const int fw = w.lanes_forward ? w.lanes_forward : (w.lanes ? (w.lanes + 1) / 2 : 1);
        const int bw = w.lanes_backward ? w.lanes_backward : (w.lanes ? std::max(1, w.lanes / 2) : 1);
        add(base + "f", from, to, line, fw, false);
        add(base + "r", to, from, std::vector<LonLat>(line.rbegin(), line.rend()), bw, false);
      }
      if (!added) return make_error(ErrorCode::kInvalidArgument, file.string() + ": " + added.error().message);
    }
  }
  rep.segments = g.segments().size();
  for (const auto& p : g.problems()) rep.warnings.push_back(p);
  if (report) *report = rep;
  return g;
}

}  // namespace livemap::hub
