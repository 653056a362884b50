// The hub's road graph: directed segments between nodes, each with length, lanes and its
// geometry in WGS84. Loaded from GeoJSON (a FeatureCollection of LineStrings); every error
// names the feature and the property at fault.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "common/core/result.hpp"

namespace livemap::hub {

struct LonLat {
  double lon = 0, lat = 0;
};

struct RoadSegment {
  std::string id;
  std::string from_node, to_node;
  double length_m = 0;
  int lanes = 1;
  bool oneway = true;
  std::string name;
  std::vector<LonLat> geometry;  // at least two points, from → to
};

class RoadGraph {
 public:
  // GeoJSON FeatureCollection; each feature a LineString with properties
  //   id (string, required), from, to (node ids, required), length_m (number > 0; computed
  //   from the geometry on the WGS84 ellipsoid when absent), lanes (integer ≥ 1, default 1),
  //   oneway (boolean, default true), name (string).
  static Result<RoadGraph> load_geojson(const std::filesystem::path& file);
  static Result<RoadGraph> parse_geojson(const std::string& text, const std::string& origin);

  const std::vector<RoadSegment>& segments() const { return segments_; }
  const RoadSegment* find(const std::string& id) const;
  bool empty() const { return segments_.empty(); }
  // Segments ending at / leaving a node.
  std::vector<const RoadSegment*> into(const std::string& node) const;
  std::vector<const RoadSegment*> out_of(const std::string& node) const;

 private:
  std::vector<RoadSegment> segments_;
  std::map<std::string, std::size_t> by_id_;
  std::multimap<std::string, std::size_t> by_from_, by_to_;
};

// Geodesic length of a polyline on the WGS84 ellipsoid (GeographicLib), metres.
double geodesic_length_m(const std::vector<LonLat>& line);

}  // namespace livemap::hub
