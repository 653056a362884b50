// The hub's road graph: directed segments between nodes, each with length, lanes and its
// geometry in WGS84. Loaded from GeoJSON (a FeatureCollection of LineStrings); every error
// names the feature and the property at fault.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/core/result.hpp"

namespace livemap::hub {

struct LonLat {
  double lon = 0, lat = 0;
};

// Who a segment carries: motor traffic (road), people on foot (footway), cyclists (cycleway),
// or people and vehicles sharing it (mixed: a campus road, a living street). Counts and flows
// are reported in the mode's unit (veh/h, persons/h, bicycles/h, objects/h).
enum class SegmentMode : uint8_t { kRoad, kFootway, kCycleway, kMixed };
const char* to_string(SegmentMode m);
std::optional<SegmentMode> segment_mode_from_string(const std::string& s);
// "veh/h", "persons/h", "bicycles/h" or "objects/h".
const char* flow_unit(SegmentMode m);

struct RoadSegment {
  std::string id;
  std::string from_node, to_node;
  double length_m = 0;
  int lanes = 1;
  bool oneway = true;
  std::string name;
  std::vector<LonLat> geometry;  // at least two points, from → to
  SegmentMode mode = SegmentMode::kRoad;
  // The district hub that owns the segment in a federated city (empty: not federated).
  std::string district;
};

// What reading an OpenStreetMap extract skipped, and the problems found.
struct OsmLoadReport {
  std::size_t ways = 0, segments = 0;
  std::size_t missing_nodes = 0, ways_with_missing_nodes = 0;  // dangling node references (clipped extracts)
  std::size_t loops_dropped = 0, short_pieces_dropped = 0;
  std::vector<std::string> warnings;
  std::string summary() const;
};

// Junction types found from the topology (nodes with segments in and out).
struct GraphSummary {
  std::size_t segments = 0, nodes = 0, straight = 0, merges = 0, splits = 0, crossings = 0, sources = 0, sinks = 0;
};

class RoadGraph {
 public:
  // By extension: .geojson/.json (problems() are errors), .osm/.pbf/.osm.bz2 (problems() are
  // warnings in the report: an extract clipped at its border is expected to have some).
  static Result<RoadGraph> load(const std::filesystem::path& file, OsmLoadReport* report = nullptr);
  // OpenStreetMap (libosmium): drivable highway=* ways cut at shared nodes into segments;
  // oneway (and motorways, roundabouts) give one direction, other ways two segments; lanes
  // from lanes / lanes:forward / lanes:backward.
  static Result<RoadGraph> load_osm(const std::filesystem::path& file, OsmLoadReport* report = nullptr);
  // GeoJSON FeatureCollection; each feature a LineString with properties
  //   id (string, required), from, to (node ids, required), length_m (number > 0; computed
  //   from the geometry on the WGS84 ellipsoid when absent), lanes (integer ≥ 1, default 1),
  //   oneway (boolean, default true), name (string), mode, district (string: the district hub
  //   owning it in a federated city).
  static Result<RoadGraph> load_geojson(const std::filesystem::path& file);
  static Result<RoadGraph> parse_geojson(const std::string& text, const std::string& origin);

  const std::vector<RoadSegment>& segments() const { return segments_; }
  const RoadSegment* find(const std::string& id) const;
  bool empty() const { return segments_.empty(); }
  // Segments ending at / leaving a node.
  std::vector<const RoadSegment*> into(const std::string& node) const;
  std::vector<const RoadSegment*> out_of(const std::string& node) const;
  // Topology problems: groups of one-way segments that form a cycle traffic can enter but
  // never leave (or leave but never enter), named by their segment ids.
  std::vector<std::string> problems() const;
  GraphSummary summary() const;
  // Federation: the districts the segments name (sorted), and one district's share — the
  // segments it owns and every segment that meets one of them at a node (its halo, which it
  // needs to state flow conservation at the junctions on its border). Fails when no segment
  // names the district.
  std::vector<std::string> districts() const;
  Result<RoadGraph> district_graph(const std::string& district) const;
  // The graph as the GeoJSON load_geojson reads.
  std::string to_geojson() const;

 private:
  static Result<RoadGraph> parse_geojson_checked(const std::string& text, const std::string& origin);
  // Checks a segment against the graph (id length and uniqueness, distinct ends, positive
  // length, lanes, geometry) and adds it; `where` names it in the error.
  Status insert(RoadSegment s, const std::string& where);
  std::vector<RoadSegment> segments_;
  std::map<std::string, std::size_t> by_id_;
  std::multimap<std::string, std::size_t> by_from_, by_to_;
};

// Geodesic length of a polyline on the WGS84 ellipsoid (GeographicLib), metres.
double geodesic_length_m(const std::vector<LonLat>& line);

}  // namespace livemap::hub
