#include <gtest/gtest.h>

#include "hub/graph/road_graph.hpp"

namespace livemap::hub {
namespace {

std::string graph(const std::string& features) { return R"({"type": "FeatureCollection", "features": [)" + features + "]}"; }
std::string line(const std::string& props, const std::string& coords = "[[4.30, 52.07], [4.31, 52.07]]") {
  return R"({"type": "Feature", "geometry": {"type": "LineString", "coordinates": )" + coords + R"(}, "properties": )" + props + "}";
}

TEST(RoadGraph, LoadsSegmentsWithTopologyAndMeasuredLengths) {
  auto g = RoadGraph::parse_geojson(graph(line(R"({"id": "a", "from": "n1", "to": "n2", "lanes": 2})") + "," +
                                          line(R"({"id": "b", "from": "n2", "to": "n3", "length_m": 120.5, "oneway": false})") + "," +
                                          line(R"({"id": "c", "from": "n2", "to": "n4", "name": "Spui"})")),
                                    "g");
  ASSERT_TRUE(g) << g.error().message;
  ASSERT_EQ(g->segments().size(), 3u);
  // 0.01° of longitude at 52.07° N on the WGS84 ellipsoid.
  EXPECT_NEAR(g->find("a")->length_m, 686.0, 1.0);
  EXPECT_EQ(g->find("a")->lanes, 2);
  EXPECT_DOUBLE_EQ(g->find("b")->length_m, 120.5);
  EXPECT_FALSE(g->find("b")->oneway);
  EXPECT_EQ(g->find("c")->name, "Spui");
  EXPECT_EQ(g->out_of("n2").size(), 2u) << "a split at n2";
  EXPECT_EQ(g->into("n2").size(), 1u);
  EXPECT_EQ(g->find("zzz"), nullptr);
}

TEST(RoadGraph, BadGraphsAreReportedWithTheFeatureAndProperty) {
  const struct {
    std::string text;
    std::string expect;
  } cases[] = {
      {"not json", "not JSON"},
      {R"({"type": "Feature"})", "not a GeoJSON FeatureCollection"},
      {graph(line(R"({"from": "a", "to": "b"})")), "features[0].properties.id: required"},
      {graph(line(R"({"id": "x", "from": "a", "to": "b"})") + "," + line(R"({"id": "x", "from": "b", "to": "c"})")), "features[1].properties.id: \"x\" appears twice"},
      {graph(line(R"({"id": "x", "from": "a", "to": "a"})")), "starts and ends at node \"a\""},
      {graph(line(R"({"id": "x", "from": "a", "to": "b", "length_m": 0})")), "lengths must be positive"},
      {graph(line(R"({"id": "x", "from": "a", "to": "b", "lanes": 0})")), "features[0].properties.lanes"},
      {graph(line(R"({"id": "x", "from": "a", "to": "b"})", "[[4.3, 52.0]]")), "at least two positions"},
      {graph(line(R"({"id": "x", "from": "a", "to": "b"})", "[[430000, 52.0], [4.3, 52.1]]")), "is not WGS84"},
      {graph(line(R"({"id": "an-id-that-is-far-too-long-for-the-wire", "from": "a", "to": "b"})")), "longer than 31"},
  };
  for (const auto& c : cases) {
    auto g = RoadGraph::parse_geojson(c.text, "roads.geojson");
    ASSERT_FALSE(g) << c.text;
    EXPECT_NE(g.error().message.find(c.expect), std::string::npos) << g.error().message;
    EXPECT_EQ(g.error().message.rfind("roads.geojson: ", 0), 0u) << g.error().message;
  }
}

}  // namespace
}  // namespace livemap::hub
