// The road-graph loaders: any bytes as the hub's GeoJSON and as an OpenStreetMap XML extract.
#include <string>

#include "hub/graph/road_graph.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace livemap;
  (void)hub::RoadGraph::parse_geojson(std::string(reinterpret_cast<const char*>(data), size), "fuzz.geojson");
  (void)hub::RoadGraph::load_osm(fuzz::as_file(data, size, ".osm"));
  return 0;
}
