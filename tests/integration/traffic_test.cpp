// Traffic inference live, as separate processes over loopback DDS: a simulated edge
// (livemap-bench edge-sim: real outbox and DDS link) measures seg-0 and seg-1 of a small road
// graph; livemap-hub infers every segment, serves them at /api/v1/traffic and in the segments
// GeoJSON, and writes them to segment_state in SQLite.
#include <csignal>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/sqlite/sqlite.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

// seg-0 → seg-1 → seg-2 → (split) seg-3 | seg-4; seg-5 merges into seg-6 with seg-4.
const char* kGraph = R"({"type": "FeatureCollection", "features": [
 {"type": "Feature", "properties": {"id": "seg-0", "from": "a", "to": "b", "lanes": 2}, "geometry": {"type": "LineString", "coordinates": [[-0.94, 51.44], [-0.939, 51.44]]}},
 {"type": "Feature", "properties": {"id": "seg-1", "from": "b", "to": "c", "lanes": 2}, "geometry": {"type": "LineString", "coordinates": [[-0.939, 51.44], [-0.938, 51.44]]}},
 {"type": "Feature", "properties": {"id": "seg-2", "from": "c", "to": "d", "lanes": 2}, "geometry": {"type": "LineString", "coordinates": [[-0.938, 51.44], [-0.937, 51.44]]}},
 {"type": "Feature", "properties": {"id": "seg-3", "from": "d", "to": "e", "lanes": 1}, "geometry": {"type": "LineString", "coordinates": [[-0.937, 51.44], [-0.936, 51.441]]}},
 {"type": "Feature", "properties": {"id": "seg-4", "from": "d", "to": "f", "lanes": 1}, "geometry": {"type": "LineString", "coordinates": [[-0.937, 51.44], [-0.936, 51.439]]}},
 {"type": "Feature", "properties": {"id": "seg-5", "from": "g", "to": "f", "lanes": 1}, "geometry": {"type": "LineString", "coordinates": [[-0.937, 51.438], [-0.936, 51.439]]}},
 {"type": "Feature", "properties": {"id": "seg-6", "from": "f", "to": "h", "lanes": 1}, "geometry": {"type": "LineString", "coordinates": [[-0.936, 51.439], [-0.935, 51.439]]}}
]})";

TEST(TrafficLive, HubInfersUnobservedSegmentsFromASimulatedEdgeAndStoresThem) {
  test::TempDir dir;
  const int domain = test::unique_domain_id();
  const uint16_t port = test::free_port();
  test::write_file(dir / "roads.geojson", kGraph);
  test::write_file(dir / "hub.yaml",
                   "id: hub-traffic\nsite: {name: test, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
                   "http: {bind_address: 127.0.0.1, port: " + std::to_string(port) + "}\n"
                   "database: {path: " + (dir / "hub.sqlite3").string() + "}\n"
                   "cameras:\n  - {id: sim-cam}\n"
                   "road_graph: " + (dir / "roads.geojson").string() + "\n"
                   "traffic: {update_period_s: 1, store_period_s: 1}\n"
                   "ingest: {max_clock_skew_s: 300}\ndds: {domain_id: " + std::to_string(domain) + "}\nlog_level: info\n");
  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s)) << test::read_file(dir / "hub.log");
  // Before any camera reports, every segment is inferred from the prior alone.
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/api/v1/traffic").status == 200; }, 20s));
  test::Process edge(test::bin_dir() / "livemap-bench",
                     {"edge-sim", "--camera", "sim-cam", "--domain", std::to_string(domain), "--outbox-dir", (dir / "outbox").string(),
                      "--rate", "4", "--segments", "2", "--seconds", "0"},
                     dir / "edge.log");
  json body;
  ASSERT_TRUE(test::eventually([&] {
    auto r = test::http_get(port, "/api/v1/traffic");
    if (r.status != 200) return false;
    body = json::parse(r.body);
    if (body["observed"].get<int>() != 2) return false;
    // A window of one car in 10 s (360 veh/h, one in eight of edge-sim's) is too close to the
    // prior to tell what pulls where: the next window is taken.
    for (const auto& s : body["segments"]) {
      if (s["id"] == "seg-1") return s["flow_vph"].get<double>() >= 720.0;
    }
    return false;
  }, 30s)) << test::read_file(dir / "hub.log") << test::read_file(dir / "edge.log");
  std::map<std::string, json> by_id;
  for (const auto& s : body["segments"]) by_id[s["id"].get<std::string>()] = s;
  ASSERT_EQ(by_id.size(), 7u);
  EXPECT_EQ(by_id["seg-0"]["source"], "observed");
  EXPECT_EQ(by_id["seg-1"]["source"], "observed");
  for (const char* id : {"seg-2", "seg-3", "seg-4", "seg-5", "seg-6"}) EXPECT_EQ(by_id[id]["source"], "inferred") << id;
  // seg-2 continues seg-1 straight on: the camera's flow draws it from the prior (300 veh/h,
  // no history) towards seg-1's (the model's split at d and the priors of the segments after
  // it pull the other way); seg-6 also takes seg-5, which no camera sees, so it is the least
  // certain.
  const double f1 = by_id["seg-1"]["flow_vph"].get<double>(), f2 = by_id["seg-2"]["flow_vph"].get<double>();
  EXPECT_GE(f1, 720.0);  // 2..8 cars in 10 s
  EXPECT_LT(std::fabs(f2 - f1), std::fabs(300.0 - f1)) << body.dump();
  EXPECT_GT(f2, 300.0) << body.dump();
  EXPECT_GT(by_id["seg-6"]["flow_sd_vph"].get<double>(), by_id["seg-2"]["flow_sd_vph"].get<double>());
  EXPECT_EQ(body["solver"], "exact");

  // The segments GeoJSON carries the same state.
  auto geo = test::http_get(port, "/api/v1/segments");
  ASSERT_EQ(geo.status, 200);
  const json fc = json::parse(geo.body);
  int inferred = 0;
  for (const auto& f : fc["features"]) {
    if (f["properties"].contains("traffic") && f["properties"]["traffic"]["source"] == "inferred") ++inferred;
  }
  EXPECT_EQ(inferred, 5);
  EXPECT_EQ(test::http_get(port, "/api/v1/traffic?when=now").status, 400);
  EXPECT_EQ(test::http_get(port, "/api/v1/traffic?at=yesterday").status, 400);

  edge.signal(SIGTERM);
  (void)edge.wait(10s);
  hub.signal(SIGTERM);
  const auto rc = hub.wait(20s);
  ASSERT_TRUE(rc) << "hub did not stop on SIGTERM";
  EXPECT_EQ(*rc, 0) << test::read_file(dir / "hub.log");
  auto db = sql::Database::open(dir / "hub.sqlite3", true);
  ASSERT_TRUE(db) << db.error().message;
  EXPECT_GE(*db->query_int("SELECT COUNT(*) FROM segment_state WHERE observed = 1"), 2);
  EXPECT_GE(*db->query_int("SELECT COUNT(*) FROM segment_state WHERE observed = 0 AND segment_id = 'seg-6'"), 1);
}

}  // namespace
}  // namespace livemap
