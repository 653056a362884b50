#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <opencv2/imgcodecs.hpp>

#include "hub/api/api.hpp"
#include "tests/support/records.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub {
namespace {

using nlohmann::json;

const char* kGraph = R"({"type": "FeatureCollection", "features": [
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9425, 51.4388], [-0.9413, 51.4388]]},
   "properties": {"id": "s1", "from": "a", "to": "b", "lanes": 2, "name": "High Street"}},
  {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-0.9413, 51.4388], [-0.9401, 51.4388]]},
   "properties": {"id": "s2", "from": "b", "to": "c", "mode": "footway"}}]})";

SegmentObservation seg(uint64_t seq, const std::string& segment, UtcTime t, double speed) {
  return test::segment_observation("cam-a", seq, segment, t, {.speed_mps = speed, .occupancy = 0.12});
}

struct Api {
  // Features are tested with an anonymous caller that may read objects; access has its own tests.
  explicit Api(http::Scope anonymous = http::Scope::kObjects) : registry({{.id = "cam-a", .name = "A", .position_in_site = {10, 20}}}, std::chrono::seconds(3)) {
    auto s = open_sqlite_store({.path = dir / "hub.sqlite3"}, clock);
    EXPECT_TRUE(s);
    store = std::move(s).value();
    EXPECT_TRUE(store->start());
    auto g = RoadGraph::parse_geojson(kGraph, "test");
    EXPECT_TRUE(g) << g.error().message;
    graph = std::move(g).value();
    auto p = geometry::SiteProjection::create({.name = "t", .crs_epsg = 27700, .origin_in_crs = {473600, 171600, 0}});
    projection.emplace(std::move(p).value());
    ingest.emplace(config::IngestConfig{}, registry, *store, live, graph, *projection, clock);
    std::filesystem::create_directories(dir / "web");
    test::write_file(dir / "web/index.html", "<html>map</html>");
    test::write_file(dir / "secret.txt", "do not serve");
    http::TokenSet tokens;
    EXPECT_TRUE(tokens.add_plain("admin", http::Scope::kAdmin, "0123456789abcdef-token"));
    EXPECT_TRUE(tokens.add_plain("dashboard", http::Scope::kPublic, "public-token-0123456789"));
    EXPECT_TRUE(tokens.add_plain("tracker", http::Scope::kObjects, "objects-token-0123456789"));
    router.set_access(std::make_shared<http::Access>(anonymous, std::move(tokens)));
    // Two districts: the 1 km squares west and east of the site origin.
    std::vector<clouds::District> districts = {
        {"west", "West", {{-1000, 0}, {0, 0}, {0, 1000}, {-1000, 1000}, {-1000, 0}}},
        {"east", "East", {{0, 0}, {1000, 0}, {1000, 1000}, {0, 1000}, {0, 0}}}};
    clouds = std::make_unique<clouds::CloudService>(config::CloudsConfig{.cell_m = 100, .margin_m = 1000}, *store, districts, clock);
    add_api_routes(router,
                   ApiContext{.hub_id = "hub-t", .cameras = registry, .store = *store, .ingest = *ingest, .live = live, .graph = graph,
                              .projection = *projection, .clock = clock, .metrics = metrics, .web_root = dir / "web",
                              .clouds = clouds.get(), .site = {.name = "t", .crs_epsg = 27700, .origin_in_crs = {473600, 171600, 0}},
                              .min_count = 5},
                   stream);
  }
  ~Api() { store->stop(); }
  http::Response get(const std::string& target, std::map<std::string, std::string> headers = {}) {
    http::Request r{.method = "GET", .target = target, .headers = std::move(headers)};
    EXPECT_TRUE(http::parse_target(target, r.path, r.query));
    return router.dispatch(r);
  }
  http::Response post(const std::string& target, const std::string& body, std::map<std::string, std::string> headers = {}) {
    http::Request r{.method = "POST", .target = target, .headers = std::move(headers), .body = body};
    EXPECT_TRUE(http::parse_target(target, r.path, r.query));
    return router.dispatch(r);
  }
  static json body(const http::Response& r) { return json::parse(r.shared_body ? *r.shared_body : r.body); }

  test::TempDir dir;
  FakeClock clock{UtcTime::from_ms(1'800'000'000'000)};
  CameraRegistry registry;
  std::unique_ptr<Store> store;
  // Fused objects are shown at once here (not after confirm_single), so one sample is enough.
  LiveMap live{std::chrono::seconds(3), 2000, Duration::zero(), [] {
    fusion::FusionConfig c;
    c.confirm_single = Duration::zero();
    return c;
  }()};
  void fuse() {
    live.fuse(clock.utc_now(), [this](double x, double y) -> std::optional<std::pair<double, double>> {
      auto ll = projection->to_lonlat({x, y});
      if (!ll) return std::nullopt;
      return std::pair{ll->x(), ll->y()};
    });
  }
  RoadGraph graph;
  std::optional<geometry::SiteProjection> projection;
  std::optional<Ingest> ingest;
  HubMetrics metrics;
  std::shared_ptr<http::Broadcaster> stream = std::make_shared<http::Broadcaster>();
  http::Router router;
  std::unique_ptr<clouds::CloudService> clouds;
};

// A sky camera whose west half is overcast and east half clear.
SkyObservation half_overcast(UtcTime t) {
  SkyObservation o;
  o.camera_id = "sky-a";
  o.seq = 1;
  o.window_start = t - std::chrono::seconds(60);
  o.window = std::chrono::seconds(60);
  o.cloud_base_m = 1500;
  for (int x = -1500; x <= 1500; x += 500) {
    for (int y = -500; y <= 1500; y += 500) o.samples.push_back({{double(x), double(y)}, x < 0 ? 0.9 : 0.1});
  }
  return o;
}

TEST(Api, CloudsServeTheFieldAsJsonAndPngAndCoverPerDistrict) {
  Api api;
  EXPECT_EQ(api.get("/api/v1/clouds").status, 404) << "no sky camera has reported";
  EXPECT_EQ(api.get("/api/v1/clouds/districts").status, 404);
  api.clouds->on_sky(half_overcast(api.clock.utc_now()));
  ASSERT_TRUE(api.clouds->update(api.clock.utc_now()));
  auto r = api.get("/api/v1/clouds");
  ASSERT_EQ(r.status, 200) << r.body;
  const json j = Api::body(r);
  const json& g = j["grid"];
  const int w = g["width"], h = g["height"];
  EXPECT_EQ(j["density"].size(), static_cast<std::size_t>(w * h));
  EXPECT_EQ(j["sd"].size(), static_cast<std::size_t>(w * h));
  EXPECT_EQ(g["crs_epsg"], 27700);
  EXPECT_EQ(j["cameras"], 1);
  ASSERT_EQ(g["bbox_wgs84"].size(), 4u);
  EXPECT_LT(g["bbox_wgs84"][0].get<double>(), -0.9425);  // around the site origin (-0.9425, 51.4386)
  EXPECT_GT(g["bbox_wgs84"][2].get<double>(), -0.9425);
  // Row 0 is north: on the middle row the west end is cloudier than the east end.
  const int mid = h / 2;
  EXPECT_GT(j["density"][mid * w + 2].get<double>(), 0.7);
  EXPECT_LT(j["density"][mid * w + w - 3].get<double>(), 0.3);

  auto png = api.get("/api/v1/clouds?format=png");
  ASSERT_EQ(png.status, 200);
  EXPECT_EQ(png.content_type, "image/png");
  const std::vector<uint8_t> bytes(png.body.begin(), png.body.end());
  const cv::Mat img = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(img.type(), CV_8UC4);
  EXPECT_EQ(img.cols, w);
  EXPECT_EQ(img.rows, h);
  EXPECT_GT(img.at<cv::Vec4b>(mid, 2)[3], img.at<cv::Vec4b>(mid, w - 3)[3]) << "opacity follows density";
  EXPECT_EQ(api.get("/api/v1/clouds?format=png&layer=sd").status, 200);
  EXPECT_EQ(api.get("/api/v1/clouds?format=gif").status, 400);
  EXPECT_EQ(api.get("/api/v1/clouds?layer=rain").status, 400);
  EXPECT_EQ(api.get("/api/v1/clouds?colour=1").status, 400);
  EXPECT_EQ(api.get("/api/v1/clouds?at=yesterday").status, 400);

  auto d = api.get("/api/v1/clouds/districts");
  ASSERT_EQ(d.status, 200);
  EXPECT_EQ(d.content_type, "application/geo+json") << "a FeatureCollection, as the other GeoJSON routes";
  const json fc = Api::body(d);
  ASSERT_EQ(fc["features"].size(), 2u);
  EXPECT_EQ(fc["features"][0]["id"], "west");
  // Both districts touch the step at x = 0, which the smoothing spreads a little.
  EXPECT_GT(fc["features"][0]["properties"]["cloud_cover"].get<double>(), 0.6);
  EXPECT_LT(fc["features"][1]["properties"]["cloud_cover"].get<double>(), 0.4);
  EXPECT_EQ(fc["features"][0]["properties"]["cells"], 100);

  // The first update was stored: it is served for a time after it, not before.
  ASSERT_TRUE(api.store->flush());
  EXPECT_EQ(api.get("/api/v1/clouds?at=" + std::to_string(api.clock.utc_now().ms() + 1000)).status, 200);
  EXPECT_EQ(api.get("/api/v1/clouds?at=" + std::to_string(api.clock.utc_now().ms() - 1000)).status, 404);
}

TEST(Api, SegmentsAreGeoJsonWithTheirLiveStateAndFollowUpdates) {
  Api api;
  auto r = api.get("/api/v1/segments");
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(r.content_type, "application/geo+json");
  json fc = Api::body(r);
  EXPECT_EQ(fc["type"], "FeatureCollection");
  ASSERT_EQ(fc["features"].size(), 2u);
  EXPECT_EQ(fc["features"][0]["properties"]["status"], "unobserved");
  EXPECT_EQ(fc["features"][0]["geometry"]["coordinates"][0][0], -0.9425) << "RFC 7946: [lon, lat]";

  api.ingest->on_record(seg(1, "s1", api.clock.utc_now(), 12.5));
  api.clock.advance(std::chrono::milliseconds(150));  // the cached collection is rebuilt at most every 100 ms
  fc = Api::body(api.get("/api/v1/segments"));
  const json& p = fc["features"][0]["properties"];
  EXPECT_EQ(p["status"], "observed");
  EXPECT_DOUBLE_EQ(p["speed_kmh"].get<double>(), 45.0);
  EXPECT_DOUBLE_EQ(p["flow_vph"].get<double>(), 600.0);
  EXPECT_EQ(p["cameras"], json::array({"cam-a"}));
  EXPECT_EQ(p["length_m"], 83.4) << "measured on the ellipsoid and rounded to 0.1 m";
  EXPECT_EQ(fc["features"][1]["properties"]["status"], "unobserved");
  // Counts follow the mode: a road in vehicles, a footway in persons; the flow split by class.
  EXPECT_EQ(p["mode"], "road");
  EXPECT_EQ(p["flow_unit"], "veh/h");
  EXPECT_EQ(p["flow_by_class"], json({{"car", 600.0}})) << p.dump();
  EXPECT_EQ(fc["features"][1]["properties"]["mode"], "footway");
  EXPECT_EQ(fc["features"][1]["properties"]["flow_unit"], "persons/h");

  // The same document gzipped for clients that accept it.
  auto gz = api.get("/api/v1/segments", {{"accept-encoding", "gzip, deflate"}});
  ASSERT_TRUE(gz.shared_body);
  EXPECT_EQ(static_cast<unsigned char>((*gz.shared_body)[0]), 0x1f);
  EXPECT_EQ(static_cast<unsigned char>((*gz.shared_body)[1]), 0x8b);
  EXPECT_LT(gz.shared_body->size(), r.shared_body->size() + 1000);

  EXPECT_EQ(api.get("/api/v1/segments?bbox=1").status, 400);
  EXPECT_EQ(api.get("/api/v1/segments/s1").status, 200);
  EXPECT_EQ(api.get("/api/v1/segments/nope").status, 404);
}

TEST(Api, HistoryComesFromRawRowsOrRollupsAndBadParametersAre400) {
  Api api;
  const UtcTime t0 = UtcTime::from_ms(api.clock.utc_now().ms() - api.clock.utc_now().ms() % 900'000 - 3'600'000);
  for (int i = 0; i < 30; ++i) api.ingest->on_record(seg(static_cast<uint64_t>(i + 1), "s1", t0 + std::chrono::minutes(i), 10 + i % 3));
  ASSERT_TRUE(api.store->flush());
  const std::string range = "from=" + std::to_string(t0.ms()) + "&to=" + std::to_string((t0 + std::chrono::minutes(30)).ms());
  json raw = Api::body(api.get("/api/v1/segments/s1/history?" + range + "&step=raw"));
  EXPECT_EQ(raw["source"], "raw");
  EXPECT_EQ(raw["points"].size(), 30u);
  json m15 = Api::body(api.get("/api/v1/segments/s1/history?" + range + "&step=900"));
  EXPECT_EQ(m15["source"], "15m");
  ASSERT_EQ(m15["points"].size(), 2u);
  EXPECT_EQ(m15["points"][0]["observations"], 15);
  json m5 = Api::body(api.get("/api/v1/segments/s1/history?" + range + "&step=300"));
  EXPECT_EQ(m5["source"], "1m");
  EXPECT_EQ(m5["points"].size(), 6u);
  EXPECT_EQ(m5["points"][0]["t"], t0.iso8601());
  // RFC 3339 works as well as epoch ms.
  json iso = Api::body(api.get("/api/v1/segments/s1/history?from=" + t0.iso8601() + "&to=" + (t0 + std::chrono::minutes(30)).iso8601() + "&step=raw"));
  EXPECT_EQ(iso["points"].size(), 30u);

  for (const char* bad : {"from=yesterday", "step=59", "step=61", "step=-60", "from=2030-01-01T00:00:00Z&to=2029-01-01T00:00:00Z",
                          "from=0&to=1799999999999&step=60", "frm=0", "step=raw&from=0&to=1799999999999"}) {
    auto r = api.get(std::string("/api/v1/segments/s1/history?") + bad);
    EXPECT_EQ(r.status, 400) << bad << ": " << r.body;
    EXPECT_TRUE(json::parse(r.body).contains("error")) << bad;
  }
  EXPECT_EQ(api.get("/api/v1/segments/unknown/history").status, 404);
}

TEST(Api, ObjectsByBboxWithLimits) {
  Api api;
  api.ingest->on_record(ObjectState{.camera_id = "cam-a", .track_id = 0xabcdef0123456789ULL, .t_capture = api.clock.utc_now(),
                                    .object_class = ObjectClass::kCar, .position_in_site_m = {10, 20, 0}, .confidence = 0.8,
                                    .position_sd = ErrorEllipse{0.8, 0.2, 90}});
  api.fuse();
  json all = Api::body(api.get("/api/v1/objects"));
  ASSERT_EQ(all["features"].size(), 1u);
  const json& f = all["features"][0];
  ASSERT_TRUE(f["id"].is_string());
  EXPECT_EQ(f["id"].get<std::string>().size(), 16u) << "64-bit fused ids as hex strings (JSON numbers lose bits)";
  EXPECT_NE(f["id"], "abcdef0123456789") << "the fused id is not the camera's track id";
  EXPECT_EQ(f["properties"]["cameras"], json::array({"cam-a"}));
  EXPECT_FALSE(f["properties"].contains("track")) << "no camera track id leaves the hub";
  // The camera's 0.8 x 0.2 m ellipse, scaled by fusion.covariance_scale (3) and its 5 cm floor.
  EXPECT_NEAR(f["properties"]["position_sd_m"]["major"].get<double>(), std::sqrt(3 * 0.64 + 0.0025), 0.01);
  EXPECT_NEAR(f["properties"]["position_sd_m"]["bearing_deg"].get<double>(), 90.0, 0.5);
  EXPECT_EQ(all["features"][0]["properties"]["class"], "car");
  EXPECT_TRUE(all["features"][0]["properties"]["segment"].is_null()) << "off every segment: null, not \"\"";
  EXPECT_EQ(Api::body(api.get("/api/v1/objects?bbox=-0.95,51.43,-0.93,51.45"))["features"].size(), 1u);
  EXPECT_EQ(Api::body(api.get("/api/v1/objects?bbox=0,0,0.1,0.1"))["features"].size(), 0u);
  EXPECT_EQ(api.get("/api/v1/objects?bbox=-10,40,10,60").status, 400) << "too large an area";
  EXPECT_EQ(api.get("/api/v1/objects?bbox=1,2,3").status, 400);
  EXPECT_EQ(api.get("/api/v1/objects?bbox=3,2,1,4").status, 400);
  EXPECT_EQ(api.get("/api/v1/objects?bbox=a,b,c,d").status, 400);
  EXPECT_EQ(api.get("/api/v1/objects?limit=99999999").status, 400);
}

TEST(Api, NgsiLdTrafficFlowObserved) {
  Api api;
  api.ingest->on_record(seg(1, "s1", api.clock.utc_now(), 12.5));
  auto r = api.get("/ngsi-ld/v1/entities?type=TrafficFlowObserved", {{"accept", "application/ld+json"}});
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(r.content_type, "application/ld+json");
  json e = json::parse(r.body).at(0);
  EXPECT_EQ(e["id"], "urn:ngsi-ld:TrafficFlowObserved:s1");
  EXPECT_EQ(e["type"], "TrafficFlowObserved");
  EXPECT_DOUBLE_EQ(e["averageVehicleSpeed"]["value"].get<double>(), 45.0);
  EXPECT_EQ(e["intensity"]["value"], 10);
  EXPECT_EQ(e["location"]["type"], "GeoProperty");
  EXPECT_EQ(e["refRoadSegment"]["object"], "urn:ngsi-ld:RoadSegment:s1");
  EXPECT_TRUE(e.contains("@context"));
  EXPECT_EQ(e["dateObserved"]["value"]["@type"], "DateTime");
  EXPECT_EQ(e["source"]["value"], "observed");
  // Errors are ProblemDetails with NGSI-LD error types.
  auto none = api.get("/ngsi-ld/v1/entities");
  EXPECT_EQ(none.status, 400);
  EXPECT_EQ(none.content_type, "application/problem+json");
  EXPECT_EQ(json::parse(none.body)["type"], "https://uri.etsi.org/ngsi-ld/errors/BadRequestData");
  // A type this provider does not hold: an empty result, not an error.
  auto other = api.get("/ngsi-ld/v1/entities?type=Vehicle");
  EXPECT_EQ(other.status, 200);
  EXPECT_EQ(other.body, "[]");
  EXPECT_EQ(api.get("/ngsi-ld/v1/entities?type=TrafficFlowObserved&limit=5000").status, 403);
  EXPECT_EQ(api.get("/ngsi-ld/v1/entities?type=TrafficFlowObserved", {{"accept", "text/html"}}).status, 406);

  // One entity by id; an unknown one is ResourceNotFound.
  auto one = api.get("/ngsi-ld/v1/entities/urn:ngsi-ld:TrafficFlowObserved:s1?options=keyValues&attrs=intensity,location");
  ASSERT_EQ(one.status, 200) << one.body;
  const json kv = json::parse(one.body);
  EXPECT_EQ(kv["intensity"], 10);
  EXPECT_EQ(kv["location"]["type"], "LineString");
  EXPECT_FALSE(kv.contains("averageVehicleSpeed"));
  auto missing = api.get("/ngsi-ld/v1/entities/urn:ngsi-ld:TrafficFlowObserved:nope");
  EXPECT_EQ(missing.status, 404);
  EXPECT_EQ(json::parse(missing.body)["type"], "https://uri.etsi.org/ngsi-ld/errors/ResourceNotFound");
  EXPECT_EQ(api.get("/ngsi-ld/v1/entities/s1").status, 400);  // not a URI

  // q, count and a geo-query over HTTP; the GeoJSON representation.
  api.ingest->on_record(seg(2, "s2", api.clock.utc_now(), 3.0));
  auto slow = api.get("/ngsi-ld/v1/entities?type=TrafficFlowObserved&q=averageVehicleSpeed%3C20&count=true");
  ASSERT_EQ(slow.status, 200) << slow.body;
  ASSERT_EQ(json::parse(slow.body).size(), 1u);
  EXPECT_EQ(json::parse(slow.body)[0]["id"], "urn:ngsi-ld:TrafficFlowObserved:s2");
  bool counted = false;
  for (const auto& [k, v] : slow.headers) counted = counted || (k == "NGSILD-Results-Count" && v == "1");
  EXPECT_TRUE(counted);
  auto near = api.get("/ngsi-ld/v1/entities?type=TrafficFlowObserved&georel=near%3BmaxDistance%3D%3D30&geometry=Point&coordinates=%5B-0.9425,51.4389%5D");
  ASSERT_EQ(near.status, 200) << near.body;
  ASSERT_EQ(json::parse(near.body).size(), 1u);
  EXPECT_EQ(json::parse(near.body)[0]["id"], "urn:ngsi-ld:TrafficFlowObserved:s1");
  auto geo = api.get("/ngsi-ld/v1/entities?type=TrafficFlowObserved&limit=1&offset=1", {{"accept", "application/geo+json"}});
  ASSERT_EQ(geo.status, 200);
  EXPECT_EQ(geo.content_type, "application/geo+json");
  const json fc = json::parse(geo.body);
  EXPECT_EQ(fc["type"], "FeatureCollection");
  ASSERT_EQ(fc["features"].size(), 1u);
  EXPECT_EQ(fc["features"][0]["geometry"]["type"], "LineString");
  EXPECT_EQ(fc["features"][0]["properties"]["type"], "TrafficFlowObserved");
}

TEST(Api, AdminRoutesNeedTheBearerToken) {
  Api api;
  EXPECT_EQ(api.post("/api/v1/admin/log-level", R"({"level":"debug"})").status, 401);
  EXPECT_EQ(api.post("/api/v1/admin/log-level", R"({"level":"debug"})", {{"authorization", "Bearer wrong"}}).status, 401);
  EXPECT_EQ(api.post("/api/v1/admin/log-level", R"({"level":"debug"})", {{"authorization", "Bearer objects-token-0123456789"}}).status, 403);
  EXPECT_EQ(api.post("/api/v1/admin/log-level", R"({"level":"loud"})", {{"authorization", "Bearer 0123456789abcdef-token"}}).status, 400);
  EXPECT_EQ(api.post("/api/v1/admin/log-level", R"({"level":"info"})", {{"authorization", "Bearer 0123456789abcdef-token"}}).status, 200);
  EXPECT_EQ(api.get("/api/v1/admin/database").status, 401);
  EXPECT_EQ(api.get("/api/v1/admin/database", {{"authorization", "Bearer 0123456789abcdef-token"}}).status, 200);
}

TEST(Api, MetricsAndStaticFiles) {
  Api api;
  api.ingest->on_record(seg(1, "s1", api.clock.utc_now(), 12.5));
  api.ingest->on_record(seg(2, "nowhere", api.clock.utc_now(), 12.5));
  api.metrics.observe_request("GET", "/api/v1/segments", 200, 0.002);
  auto m = api.get("/metrics");
  EXPECT_NE(m.content_type.find("text/plain"), std::string::npos);
  EXPECT_NE(m.body.find("livemap_ingest_records_total{record=\"SegmentObservation\"} 1"), std::string::npos) << m.body;
  EXPECT_NE(m.body.find("livemap_ingest_rejected_total{reason=\"unknown_segment\"} 1"), std::string::npos);
  EXPECT_NE(m.body.find("livemap_http_request_duration_seconds_bucket"), std::string::npos);
  EXPECT_NE(m.body.find("livemap_store_commit_latency_seconds_bucket"), std::string::npos);
  EXPECT_NE(m.body.find("livemap_store_fault 0"), std::string::npos);

  // Invented methods share one label: 5 000 of them add one series, not 5 000.
  const std::size_t before = api.get("/metrics").body.size();
  for (int i = 0; i < 5000; ++i) api.metrics.observe_request("X" + std::to_string(i) + std::string(200, 'M'), "", 405, 0.001);
  const std::string after = api.get("/metrics").body;
  EXPECT_LT(after.size(), before + 4000) << "the method label is bounded";
  EXPECT_NE(after.find("method=\"other\""), std::string::npos);
  EXPECT_EQ(after.find("MMMM"), std::string::npos);

  auto index = api.get("/");
  EXPECT_EQ(index.status, 200);
  EXPECT_EQ(index.body, "<html>map</html>");
  EXPECT_EQ(index.content_type, "text/html; charset=utf-8");
  EXPECT_EQ(api.get("/static/../secret.txt").status, 404);
  EXPECT_EQ(api.get("/static/%2e%2e/secret.txt").status, 404);
  EXPECT_EQ(api.get("/static/missing.js").status, 404);
}

TEST(Api, CamerasCarryPositionAndState) {
  Api api;
  json cams = Api::body(api.get("/api/v1/cameras"))["cameras"];
  ASSERT_EQ(cams.size(), 1u);
  EXPECT_EQ(cams[0]["online"], false);
  EXPECT_NEAR(cams[0]["position"][0].get<double>(), -0.942357172, 1e-6);
  EXPECT_TRUE(cams[0]["clock"]["offset_s"].is_null()) << "no heartbeat yet";
  EXPECT_EQ(cams[0]["clock"]["fault"], false);
  EXPECT_EQ(api.get("/api/v1/cameras?x=1").status, 400);
}

TEST(Api, ACamerasGeometryIsServedWithItsCoverageAsAGeoJsonPolygon) {
  Api api;
  EXPECT_TRUE(Api::body(api.get("/api/v1/cameras"))["cameras"][0]["geometry"].is_null()) << "no CameraInfo yet";
  const UtcTime t = api.clock.utc_now();
  api.ingest->on_record(CameraInfo{.camera_id = "cam-a", .t_sent = t,
                                   .pose = CameraPose{.position_in_site_m = {10, 20, 6}, .yaw_deg = 180, .pitch_deg = -30},
                                   .hfov_deg = 70, .vfov_deg = 42, .width_px = 1280, .height_px = 720, .fps = 5,
                                   .geometry_hash = 0xabc, .coverage_area_m2 = 200,
                                   .coverage_in_site_m = {{0, 0}, {20, 0}, {20, 10}, {0, 10}}});
  const json g = Api::body(api.get("/api/v1/cameras/cam-a"))["geometry"];
  ASSERT_TRUE(g.is_object()) << g.dump();
  EXPECT_EQ(g["pose"]["yaw_deg"], 180);
  EXPECT_NEAR(g["pose"]["position"][0].get<double>(), -0.942357172, 1e-6) << "site (10, 20) in WGS84";
  EXPECT_EQ(g["image_px"], json::array({1280, 720}));
  EXPECT_EQ(g["geometry_hash"], "0000000000000abc");
  EXPECT_EQ(g["coverage"]["type"], "Polygon");
  const json ring = g["coverage"]["coordinates"][0];
  ASSERT_EQ(ring.size(), 5u) << "four corners and the closing point";
  EXPECT_EQ(ring[0], ring[4]);
  EXPECT_LT(ring[0][0].get<double>(), ring[1][0].get<double>()) << "site x grows east";
  EXPECT_EQ(g["coverage_site_m"].size(), 4u);
  // Fusion's view of the camera: a sample 100 m outside its coverage is refused and counted.
  api.ingest->on_record(ObjectState{.camera_id = "cam-a", .track_id = 1, .t_capture = t, .position_in_site_m = {120, 5, 0}, .confidence = 0.5});
  const json fusion = Api::body(api.get("/api/v1/cameras"))["cameras"][0]["fusion"];
  ASSERT_TRUE(fusion.is_object()) << fusion.dump();
  EXPECT_EQ(fusion["refused_outside_coverage"], 1);
  EXPECT_EQ(fusion["reassociated"], 0) << "no track of it was found again after a gap";
  EXPECT_TRUE(fusion["coverage_recall"].is_null()) << "no second camera vouches for anything yet";
}

TEST(ParseTime, Rfc3339AndEpochMs) {
  EXPECT_EQ(parse_time("2026-12-13T20:00:00Z")->ms(), 1797192000000);
  EXPECT_EQ(parse_time("2026-12-13T20:00:00.250Z")->ms(), 1797192000250);
  EXPECT_EQ(parse_time("2026-12-13T21:00:00+01:00")->ms(), 1797192000000);
  EXPECT_EQ(parse_time("1797192000000")->ms(), 1797192000000);
  for (const char* bad : {"", "2026-13-01T00:00:00Z", "2026-12-13 20:00:00", "2026-12-13T20:00:00", "tomorrow", "99999999999999999999"}) {
    EXPECT_FALSE(parse_time(bad)) << bad;
  }
}

TEST(StreamMessage, CarriesSegmentsObjectsAndExpiries) {
  LiveChanges c;
  SegmentState s;
  s.segment_id = "s1";
  s.speed_mps = 10;
  c.segments.push_back(s);
  c.objects_gone.push_back(255);
  json m = json::parse(stream_message(c, UtcTime::from_ms(1'800'000'000'000)));
  EXPECT_EQ(m["type"], "update");
  EXPECT_EQ(m["segments"][0]["id"], "s1");
  EXPECT_DOUBLE_EQ(m["segments"][0]["speed_kmh"].get<double>(), 36.0);
  EXPECT_EQ(m["objects_gone"][0], "00000000000000ff") << "fused ids, which carry no camera";
  EXPECT_TRUE(m["objects"].is_array() && m["objects"].empty());
}

TEST(StreamMessage, ObjectsAreTheFeaturesOfTheObjectsRouteWithTheirTextEscaped) {
  Api api;
  api.ingest->on_record(ObjectState{.camera_id = "cam-a", .track_id = 5, .t_capture = api.clock.utc_now(),
                                    .object_class = ObjectClass::kPerson, .position_in_site_m = {10, 20, 0},
                                    .velocity_in_site_mps = {0.3, 0.4}, .length_m = 0.5, .width_m = 0.4, .height_m = 1.75,
                                    .confidence = 0.9, .position_sd = ErrorEllipse{0.8, 0.2, 90}});
  api.fuse();
  const json route = Api::body(api.get("/api/v1/objects"));
  ASSERT_EQ(route["features"].size(), 1u);
  LiveChanges c;
  c.objects = api.live.fused_objects();
  ASSERT_EQ(c.objects.size(), 1u);
  json m = json::parse(stream_message(c, api.clock.utc_now()));
  ASSERT_EQ(m["objects"].size(), 1u);
  EXPECT_EQ(m["objects"][0], route["features"][0]) << "one writer for both";
  const json& p = m["objects"][0]["properties"];
  EXPECT_EQ(p["class"], "person");
  EXPECT_NEAR(p["speed_mps"].get<double>(), 0.5, 1e-9);
  EXPECT_NEAR(p["height_m"].get<double>(), 1.75, 1e-9);
  EXPECT_EQ(p["cameras"], json::array({"cam-a"}));
  EXPECT_NEAR(m["objects"][0]["geometry"]["coordinates"][0].get<double>(), -0.942357172, 1e-7);
  // A segment id with a quote, a backslash and a control character stays one JSON string.
  c.objects[0].object.segment_id = "a\"b\\c\n\x01";
  c.objects[0].object.cameras = {"cam \"x\""};
  m = json::parse(stream_message(c, api.clock.utc_now()));
  EXPECT_EQ(m["objects"][0]["properties"]["segment"], "a\"b\\c\n\x01");
  EXPECT_EQ(m["objects"][0]["properties"]["cameras"][0], "cam \"x\"");
}


// Every route × every kind of caller. The table names the scope each route needs; a route the
// hub serves that the table does not name fails the test, so a new route cannot go out
// without a decision about who reads it.
TEST(Api, EveryRouteAnswersEachScopeAsItsTableSays) {
  Api api(http::Scope::kPublic);
  const std::map<std::string, http::Scope> need = {
      {"GET /healthz", http::Scope::kOpen},
      {"GET /", http::Scope::kOpen},
      {"GET /static/{*path}", http::Scope::kOpen},
      {"GET /metrics", http::Scope::kPublic},
      {"GET /api/v1/cameras", http::Scope::kPublic},
      {"GET /api/v1/cameras/{id}", http::Scope::kPublic},
      {"GET /api/v1/segments", http::Scope::kPublic},
      {"GET /api/v1/segments/{id}", http::Scope::kPublic},
      {"GET /api/v1/segments/{id}/history", http::Scope::kPublic},
      {"GET /api/v1/traffic", http::Scope::kPublic},
      {"GET /api/v1/clouds", http::Scope::kPublic},
      {"GET /api/v1/clouds/districts", http::Scope::kPublic},
      {"GET /api/v1/scene", http::Scope::kPublic},
      {"GET /api/v1/scene/terrain/{level}/{col}/{row}", http::Scope::kPublic},
      {"GET /api/v1/scene/relief/{z}/{x}/{y}", http::Scope::kPublic},
      {"GET /api/v1/scene/truth", http::Scope::kPublic},
      {"GET /api/v1/federation", http::Scope::kPublic},
      {"GET /ngsi-ld/v1/entities", http::Scope::kPublic},
      {"GET /ngsi-ld/v1/entities/{id}", http::Scope::kPublic},
      {"GET /ngsi-ld/v1/types", http::Scope::kPublic},
      {"GET /api/v1/objects", http::Scope::kObjects},
      {"GET /api/v1/movable-events", http::Scope::kObjects},
      {"GET /api/v1/stream", http::Scope::kObjects},
      {"POST /api/v1/admin/log-level", http::Scope::kAdmin},
      {"GET /api/v1/admin/database", http::Scope::kAdmin},
  };
  struct CallerCase {
    const char* what;
    std::optional<std::string> authorization;
    http::Scope scope;   // what it may read
    int denied_status;   // when it may not
  };
  const std::vector<CallerCase> callers = {
      {"no token", std::nullopt, http::Scope::kPublic, 401},
      {"unknown token", "Bearer not-a-token-of-this-hub", http::Scope::kOpen, 401},
      {"Basic credentials", "Basic dXNlcjpwYXNz", http::Scope::kOpen, 401},
      {"public token", "Bearer public-token-0123456789", http::Scope::kPublic, 403},
      {"objects token", "Bearer objects-token-0123456789", http::Scope::kObjects, 403},
      {"admin token", "Bearer 0123456789abcdef-token", http::Scope::kAdmin, 403},
  };
  std::size_t routes = 0;
  for (const auto& route : api.router.routes()) {
    const std::string key = route.method + " " + route.pattern;
    auto it = need.find(key);
    ASSERT_NE(it, need.end()) << key << " is served but has no row in this table";
    EXPECT_EQ(route.scope, it->second) << key;
    ++routes;
    std::string path = route.pattern;
    for (auto [from, to] : {std::pair{"{id}", "s1"}, std::pair{"{*path}", "app.js"}}) {
      if (auto p = path.find(from); p != std::string::npos) path.replace(p, std::string(from).size(), to);
    }
    for (const auto& c : callers) {
      http::Request r{.method = route.method, .target = path, .path = path};
      if (c.authorization) r.headers["authorization"] = *c.authorization;
      if (route.method == "POST") r.body = R"({"level":"info"})";
      // An unknown or malformed credential is refused wherever data is served, even data an
      // anonymous caller may read (RFC 6750 §3.1); the open routes hold none.
      const bool bad = c.scope == http::Scope::kOpen && c.authorization;
      const bool allowed = it->second == http::Scope::kOpen || (!bad && it->second <= c.scope);
      int status = 0;
      if (route.stream) {
        auto denied = api.router.authorize_stream(r);
        status = denied ? denied->status : 200;
      } else {
        status = api.router.dispatch(r).status;
      }
      if (allowed) {
        EXPECT_NE(status, 401) << key << " with " << c.what;
        EXPECT_NE(status, 403) << key << " with " << c.what;
      } else {
        EXPECT_EQ(status, c.denied_status) << key << " with " << c.what;
      }
    }
  }
  EXPECT_EQ(routes, need.size()) << "a row of the table names a route the hub does not serve";
}

TEST(Api, TheAccessTokenQueryParameterServesClientsThatCannotSetHeaders) {
  Api api(http::Scope::kOpen);
  EXPECT_EQ(api.get("/api/v1/segments").status, 401) << "anonymous_scope open: aggregates need a token too";
  EXPECT_EQ(api.get("/healthz").status, 200);
  EXPECT_EQ(api.get("/api/v1/objects?access_token=objects-token-0123456789").status, 200);
  EXPECT_EQ(api.get("/api/v1/objects?access_token=public-token-0123456789").status, 403);
  http::Request stream{.method = "GET", .target = "/api/v1/stream?access_token=objects-token-0123456789"};
  ASSERT_TRUE(http::parse_target(stream.target, stream.path, stream.query));
  EXPECT_FALSE(api.router.authorize_stream(stream)) << "an EventSource passes its token in the query";
  EXPECT_EQ(stream.caller.name, "tracker");
}


// The aggregation floor: a public caller sees a window of 1..k-1 objects as "fewer than k";
// readers of objects, and the database, keep the exact figures.
TEST(Api, WindowsBelowTheFloorShowAsFewerThanKOnPublicRoutes) {
  Api api(http::Scope::kPublic);
  const UtcTime t = api.clock.utc_now();
  api.ingest->on_record(test::segment_observation("cam-a", 1, "s1", t, {.flow_vph = 120, .speed_mps = 1.4, .count = 2}));
  const http::Response pub = api.get("/api/v1/segments/s1");
  ASSERT_EQ(pub.status, 200) << pub.body;
  const json p = Api::body(pub)["properties"];
  EXPECT_TRUE(p["count"].is_null()) << p.dump();
  EXPECT_EQ(p["count_below"], 5);
  EXPECT_TRUE(p["speed_mps"].is_null());
  EXPECT_TRUE(p["flow_vph"].is_null());
  EXPECT_TRUE(p["occupancy"].is_null());
  EXPECT_TRUE(p["flow_by_class"].is_null()) << "a class split would give the count back";
  EXPECT_EQ(p["status"], "observed");
  const std::string list = *api.get("/api/v1/segments").shared_body;
  EXPECT_NE(list.find("\"count_below\":5"), std::string::npos);
  EXPECT_EQ(list.find("\"speed_mps\":1.4"), std::string::npos) << "the cached list is floored too";
  const json ngsi = Api::body(api.get("/ngsi-ld/v1/entities?type=TrafficFlowObserved"));
  ASSERT_EQ(ngsi.size(), 1u);
  EXPECT_FALSE(ngsi[0].contains("intensity"));
  EXPECT_FALSE(ngsi[0].contains("averageVehicleSpeed"));
  EXPECT_EQ(ngsi[0]["intensityBelow"]["value"], 5);
  // An objects reader and an admin get the exact window.
  for (const char* token : {"Bearer objects-token-0123456789", "Bearer 0123456789abcdef-token"}) {
    const json exact = Api::body(api.get("/api/v1/segments/s1", {{"authorization", token}}))["properties"];
    EXPECT_EQ(exact["count"], 2) << token;
    EXPECT_DOUBLE_EQ(exact["speed_mps"].get<double>(), 1.4);
    const std::string exact_list = *api.get("/api/v1/segments", {{"authorization", token}}).shared_body;
    EXPECT_NE(exact_list.find("\"speed_mps\":1.4"), std::string::npos);
  }
  // At k and above, and an empty street, are shown as they are.
  api.ingest->on_record(test::segment_observation("cam-a", 2, "s1", t + std::chrono::seconds(60), {.speed_mps = 9, .count = 5}));
  EXPECT_EQ(Api::body(api.get("/api/v1/segments/s1"))["properties"]["count"], 5);
  api.ingest->on_record(test::segment_observation("cam-a", 3, "s1", t + std::chrono::seconds(120), {.speed_mps = 0, .count = 0}));
  EXPECT_EQ(Api::body(api.get("/api/v1/segments/s1"))["properties"]["count"], 0);
}

}  // namespace
}  // namespace livemap::hub

namespace livemap::hub {
namespace {

TEST(Federation, TheRouteIsRefusedByNameOnAHubOnItsOwnAndAStaleSegmentSaysSo) {
  Api api(http::Scope::kPublic);
  const auto r = api.get("/api/v1/federation");
  EXPECT_EQ(r.status, 404);
  EXPECT_NE(r.body.find("not federated"), std::string::npos) << r.body;
  infer::SegmentEstimate e{.flow_vph = 420, .flow_sd_vph = 80, .speed_mps = 9, .speed_sd_mps = 1};
  EXPECT_FALSE(traffic_json(e, UtcTime::from_ms(1)).contains("stale"));
  e.stale = true;
  const auto j = traffic_json(e, UtcTime::from_ms(1));
  EXPECT_EQ(j.value("stale", false), true) << j.dump();
  EXPECT_EQ(j["source"], "inferred");
}

}  // namespace
}  // namespace livemap::hub
