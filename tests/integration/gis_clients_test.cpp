// The hub's GeoJSON routes as GIS users meet them: GDAL's ogrinfo reads /api/v1/segments
// through /vsicurl/ (which QGIS and ogr2ogr go through: it sends HEAD first and trusts its
// Content-Length) and over plain HTTP, and curl sees HEAD answer with GET's length and a
// browser's cross-origin request and preflight answered with CORS headers; promtool lints
// /metrics as Prometheus' own tooling would; QGIS (PyQGIS, headless) loads the segments as a
// vector layer.
#include <algorithm>
#include <cstdio>
#include <regex>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support/support.hpp"

namespace livemap {
namespace {

using namespace std::chrono_literals;

// A shell command's output (stdout and stderr), with its exit status.
std::pair<int, std::string> shell(const std::string& command) {
  std::string out;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (!p) return {-1, "popen failed"};
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  const int status = ::pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

class GisClients : public ::testing::Test {
 protected:
  void SetUp() override {
    port = test::free_port();
    test::write_file(dir / "hub.yaml",
                     "id: hub-gis\nsite: {name: pets, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
                     "http: {bind_address: 127.0.0.1, port: " + std::to_string(port) + ", cors_allow_origins: 'https://dash.example'}\n"
                     "database: {path: " + (dir / "hub.sqlite3").string() + "}\ncameras: [{id: pets-view001}]\n"
                     "road_graph: " + (test::source_dir() / "config/sites/pets2009-roads.geojson").string() + "\n"
                     "dds: {domain_id: " + std::to_string(test::unique_domain_id()) + "}\nlog_level: info\n");
    hub.emplace(test::bin_dir() / "livemap-hub", std::vector<std::string>{"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
    ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s)) << test::read_file(dir / "hub.log");
    const auto segments = test::http_get(port, "/api/v1/segments");
    ASSERT_EQ(segments.status, 200);
    features = nlohmann::json::parse(segments.body)["features"].size();
    ASSERT_GT(features, 0u);
  }
  std::string url(const std::string& path) const { return "http://127.0.0.1:" + std::to_string(port) + path; }

  test::TempDir dir;
  uint16_t port = 0;
  std::optional<test::Process> hub;
  std::size_t features = 0;
};

TEST_F(GisClients, OgrinfoReadsTheSegmentsThroughVsicurlAndPlainHttp) {
  for (const std::string& source : {"/vsicurl/" + url("/api/v1/segments"), url("/api/v1/segments")}) {
    // No caching between the runs, so each one asks the hub.
    const auto [rc, out] = shell("GDAL_HTTP_TIMEOUT=20 CPL_VSIL_CURL_NON_CACHED=" + url("/") + " timeout 60 ogrinfo -ro -al -so '" + source + "'");
    ASSERT_EQ(rc, 0) << source << "\n" << out;
    std::smatch m;
    ASSERT_TRUE(std::regex_search(out, m, std::regex("Feature Count: (\\d+)"))) << out;
    EXPECT_EQ(std::stoul(m[1]), features) << source;
    EXPECT_NE(out.find("Geometry: Line String"), std::string::npos) << out;
    EXPECT_NE(out.find("length_m: Real"), std::string::npos) << "the segments' properties are fields: " << out;
  }
}

TEST_F(GisClients, CurlSeesHeadWithGetsLengthAndCorsForAnAllowedOrigin) {
  const auto [rc_get, get] = shell("curl -s -D - -o /dev/null " + url("/api/v1/segments"));
  const auto [rc_head, head] = shell("curl -s -I " + url("/api/v1/segments"));
  ASSERT_EQ(rc_get, 0) << get;
  ASSERT_EQ(rc_head, 0) << head;
  const std::regex length("[Cc]ontent-[Ll]ength: (\\d+)");
  std::smatch a, b;
  ASSERT_TRUE(std::regex_search(get, a, length)) << get;
  ASSERT_TRUE(std::regex_search(head, b, length)) << head;
  EXPECT_EQ(a[1], b[1]);
  EXPECT_GT(std::stoul(b[1]), 100u);
  EXPECT_NE(head.find("application/geo+json"), std::string::npos) << head;

  const auto [rc_cors, cors] = shell("curl -s -D - -o /dev/null -H 'Origin: https://dash.example' " + url("/api/v1/segments"));
  EXPECT_NE(cors.find("Access-Control-Allow-Origin: https://dash.example"), std::string::npos) << cors;
  const auto [rc_pre, pre] = shell("curl -s -D - -o /dev/null -X OPTIONS -H 'Origin: https://dash.example' "
                                   "-H 'Access-Control-Request-Method: GET' -H 'Access-Control-Request-Headers: authorization' " +
                                   url("/api/v1/segments"));
  EXPECT_EQ(pre.rfind("HTTP/1.1 204", 0), 0u) << pre;
  EXPECT_NE(pre.find("Access-Control-Allow-Methods: GET, HEAD, OPTIONS"), std::string::npos) << pre;
  EXPECT_NE(pre.find("Access-Control-Allow-Headers: Authorization"), std::string::npos) << pre;
  const auto [rc_other, other] = shell("curl -s -D - -o /dev/null -H 'Origin: https://elsewhere.example' " + url("/api/v1/segments"));
  EXPECT_EQ(other.find("Access-Control-Allow-Origin"), std::string::npos) << other;
}

TEST_F(GisClients, QgisLoadsTheSegmentsAsAVectorLayerOverHttpAndVsicurl) {
  const auto hub_fc = nlohmann::json::parse(test::http_get(port, "/api/v1/segments").body);
  for (const std::string& source : {url("/api/v1/segments"), "/vsicurl/" + url("/api/v1/segments")}) {
    const auto [rc, out] = shell("QT_QPA_PLATFORM=offscreen XDG_RUNTIME_DIR=" + dir.path().string() + " CPL_VSIL_CURL_NON_CACHED=" + url("/") +
                                 " timeout 120 /usr/bin/python3 " + (test::source_dir() / "tests/integration/qgis_read_layer.py").string() +
                                 " '" + source + "'");
    ASSERT_EQ(rc, 0) << out;
    const auto line = out.substr(out.rfind("{\"valid\""));  // after QGIS' own messages
    const auto layer = nlohmann::json::parse(line.substr(0, line.find('\n')));
    ASSERT_TRUE(layer["valid"].get<bool>()) << source << "\n" << out;
    EXPECT_EQ(layer["count"].get<std::size_t>(), features) << source;
    EXPECT_EQ(layer["geometry"], "LineString");
    for (const char* field : {"id", "name", "mode", "flow_unit", "status", "length_m"}) {
      EXPECT_NE(std::find(layer["fields"].begin(), layer["fields"].end(), field), layer["fields"].end()) << field << " " << layer["fields"];
    }
    ASSERT_EQ(layer["features"].size(), features);
    for (std::size_t i = 0; i < features; ++i) {
      const auto& f = hub_fc["features"][i];
      EXPECT_EQ(layer["features"][i]["id"], f["id"]);
      EXPECT_EQ(layer["features"][i]["mode"], f["properties"]["mode"]);
      EXPECT_EQ(layer["features"][i]["vertices"].get<std::size_t>(), f["geometry"]["coordinates"].size());
    }
  }
}

TEST_F(GisClients, PromtoolFindsNothingToLintInTheMetrics) {
  // After some requests, so the latency histograms have samples.
  for (const char* path : {"/api/v1/segments", "/api/v1/cameras", "/nope"}) (void)test::http_get(port, path);
  const auto [rc, out] = shell("curl -sf " + url("/metrics") + " | promtool check metrics");
  EXPECT_EQ(rc, 0) << out;
  EXPECT_EQ(out, "") << "promtool's lint findings";
  const auto [rc_count, count] = shell("curl -sf " + url("/metrics") + " | grep -c '^# TYPE livemap_'");
  EXPECT_GT(std::stoi(count), 20) << count;
}

}  // namespace
}  // namespace livemap
