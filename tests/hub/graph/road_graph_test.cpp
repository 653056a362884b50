#include <gtest/gtest.h>

#include "hub/graph/road_graph.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub {
namespace {

std::string graph(const std::string& features) { return R"({"type": "FeatureCollection", "features": [)" + features + "]}"; }
std::string line(const std::string& props, const std::string& coords = "[[4.30, 52.07], [4.31, 52.07]]") {
  return R"({"type": "Feature", "geometry": {"type": "LineString", "coordinates": )" + coords + R"(}, "properties": )" + props + "}";
}

TEST(RoadGraph, LoadsSegmentsWithTopologyAndMeasuredLengths) {
  auto g = RoadGraph::parse_geojson(graph(line(R"({"id": "a", "from": "n1", "to": "n2", "lanes": 2})") + "," +
                                          line(R"({"id": "b", "from": "n2", "to": "n3", "length_m": 120.5, "oneway": false})") + "," +
                                          line(R"({"id": "c", "from": "n2", "to": "n4", "name": "Spui", "mode": "footway"})")),
                                    "g");
  ASSERT_TRUE(g) << g.error().message;
  ASSERT_EQ(g->segments().size(), 3u);
  // 0.01° of longitude at 52.07° N on the WGS84 ellipsoid.
  EXPECT_NEAR(g->find("a")->length_m, 686.0, 1.0);
  EXPECT_EQ(g->find("a")->lanes, 2);
  EXPECT_DOUBLE_EQ(g->find("b")->length_m, 120.5);
  EXPECT_FALSE(g->find("b")->oneway);
  EXPECT_EQ(g->find("c")->name, "Spui");
  // The mode: road unless the graph says otherwise; written back out with the graph.
  EXPECT_EQ(g->find("a")->mode, SegmentMode::kRoad);
  EXPECT_EQ(g->find("c")->mode, SegmentMode::kFootway);
  EXPECT_STREQ(flow_unit(g->find("c")->mode), "persons/h");
  EXPECT_NE(g->to_geojson().find(R"("mode":"footway")"), std::string::npos);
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
      // Members of the wrong JSON type: refused by name, never an uncaught exception.
      {R"({"type": 7, "features": []})", "not a GeoJSON FeatureCollection"},
      {R"({"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": ["LineString"]}}]})", "features[0].geometry: type must be LineString"},
      {graph(line(R"({"id": "x", "from": "a", "to": "b", "lanes": 4294967297})")), "features[0].properties.lanes: must be an integer from 1 to 16"},
      {graph(line(R"({"id": "x", "from": "a", "to": "b"})", R"([[4.3, 52.0], "x"])")), "coordinates[1]: not a [lon, lat] position"},
      {graph(line(R"({"id": "x", "from": "a", "to": "b", "mode": "tram"})")), "features[0].properties.mode: must be \"road\", \"footway\", \"cycleway\" or \"mixed\", not \"tram\""},
      {graph(line(R"({"id": "x", "from": "a", "to": "b", "mode": 3})")), "features[0].properties.mode: must be"},
      {R"({"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": "LineString", "coordinates": {"a": 1}}, "properties": {"id": "x", "from": "a", "to": "b"}}]})", "at least two positions"},
  };
  for (const auto& c : cases) {
    auto g = RoadGraph::parse_geojson(c.text, "roads.geojson");
    ASSERT_FALSE(g) << c.text;
    EXPECT_NE(g.error().message.find(c.expect), std::string::npos) << g.error().message;
    EXPECT_EQ(g.error().message.rfind("roads.geojson: ", 0), 0u) << g.error().message;
  }
}

const char* kOsm = R"(<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6" generator="livemap test">
 <node id="1" lat="52.0900" lon="4.3000"/>
 <node id="2" lat="52.0900" lon="4.3010"/>
 <node id="3" lat="52.0900" lon="4.3020"/>
 <node id="4" lat="52.0910" lon="4.3010"/>
 <node id="5" lat="52.0890" lon="4.3010"/>
 <way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/><tag k="highway" v="primary"/><tag k="lanes" v="4"/><tag k="name" v="Laan"/></way>
 <way id="11"><nd ref="4"/><nd ref="2"/><nd ref="5"/><tag k="highway" v="residential"/><tag k="oneway" v="yes"/></way>
 <way id="12"><nd ref="3"/><nd ref="99"/><tag k="highway" v="service"/></way>
 <way id="13"><nd ref="1"/><nd ref="5"/><tag k="highway" v="footway"/></way>
</osm>
)";

TEST(RoadGraph, LoadsOpenStreetMapCutAtIntersectionsWithDirectionsAndLanes) {
  test::TempDir dir;
  test::write_file(dir / "city.osm", kOsm);
  OsmLoadReport report;
  auto g = RoadGraph::load(dir / "city.osm", &report);
  ASSERT_TRUE(g) << g.error().message;
  // Way 10 (two-way) is cut at node 2, which way 11 shares: two pieces, both directions.
  // Way 11 is one-way: two pieces forward. Way 12's only other node is missing; the footway
  // is not drivable.
  EXPECT_EQ(g->segments().size(), 6u);
  EXPECT_EQ(report.ways, 3u);
  EXPECT_EQ(report.missing_nodes, 1u);
  const RoadSegment* f = g->find("w10-0f");
  const RoadSegment* r = g->find("w10-0r");
  ASSERT_TRUE(f && r);
  EXPECT_EQ(f->from_node, "n1");
  EXPECT_EQ(f->to_node, "n2");
  EXPECT_EQ(r->from_node, "n2");
  EXPECT_EQ(f->lanes, 2);  // lanes=4 on a two-way road: two each way
  EXPECT_EQ(f->name, "Laan");
  EXPECT_NEAR(f->length_m, 68.5, 0.5);  // 0.001° of longitude at 52.09° N
  ASSERT_TRUE(g->find("w11-1"));
  EXPECT_TRUE(g->find("w11-1")->oneway);
  EXPECT_FALSE(g->find("w11-1r"));
  const GraphSummary s = g->summary();
  EXPECT_EQ(s.crossings, 1u);
  EXPECT_EQ(s.sources, 1u);
  EXPECT_EQ(s.sinks, 1u);
  // Written as the hub's GeoJSON and read back: the same graph.
  auto back = RoadGraph::parse_geojson(g->to_geojson(), "round trip");
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->segments().size(), g->segments().size());
  for (const auto& seg : g->segments()) {
    const RoadSegment* b = back->find(seg.id);
    ASSERT_TRUE(b) << seg.id;
    EXPECT_EQ(b->from_node, seg.from_node);
    EXPECT_EQ(b->lanes, seg.lanes);
    EXPECT_EQ(b->oneway, seg.oneway);
    EXPECT_DOUBLE_EQ(b->length_m, seg.length_m);
    EXPECT_EQ(b->geometry.size(), seg.geometry.size());
  }
}

TEST(RoadGraph, RefusesBrokenOpenStreetMapAndOneWayTraps) {
  test::TempDir dir;
  test::write_file(dir / "bad.osm", "<osm><way id=\"1\"><nd ref=");
  auto bad = RoadGraph::load(dir / "bad.osm");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("not a readable OpenStreetMap file"), std::string::npos) << bad.error().message;
  EXPECT_FALSE(RoadGraph::load(dir / "missing.osm.pbf"));
  // p → q → r → p is a one-way ring that the road a → p enters and nothing leaves.
  auto seg = [](const char* id, const char* from, const char* to) {
    return std::string(R"({"type": "Feature", "properties": {"id": ")") + id + R"(", "from": ")" + from + R"(", "to": ")" + to +
           R"("}, "geometry": {"type": "LineString", "coordinates": [[4.30, 52.09], [4.301, 52.09]]}})";
  };
  test::write_file(dir / "trap.geojson", std::string(R"({"type": "FeatureCollection", "features": [)") + seg("in", "a", "p") + "," +
                                              seg("pq", "p", "q") + "," + seg("qr", "q", "r") + "," + seg("rp", "r", "p") + "]}");
  auto trap = RoadGraph::load(dir / "trap.geojson");
  ASSERT_FALSE(trap);
  EXPECT_NE(trap.error().message.find("enter but never leave"), std::string::npos) << trap.error().message;
  EXPECT_NE(trap.error().message.find("pq"), std::string::npos);
  // With an exit the ring is an ordinary roundabout.
  test::write_file(dir / "ring.geojson", std::string(R"({"type": "FeatureCollection", "features": [)") + seg("in", "a", "p") + "," +
                                              seg("pq", "p", "q") + "," + seg("qr", "q", "r") + "," + seg("rp", "r", "p") + "," +
                                              seg("out", "q", "b") + "]}");
  auto ring = RoadGraph::load(dir / "ring.geojson");
  ASSERT_TRUE(ring) << ring.error().message;
  EXPECT_TRUE(ring->problems().empty());
}

}  // namespace
}  // namespace livemap::hub
