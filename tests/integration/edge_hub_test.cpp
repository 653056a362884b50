// The first slice end to end, as separate processes: livemap-edge decodes the PETS video at
// its real rate and publishes EdgeHealth over loopback DDS; livemap-hub stores it in SQLite
// and serves it over HTTP. The camera must appear online with fps > 0, go offline after the
// edge is killed with SIGKILL, and the hub must stop cleanly on SIGTERM.
#include <csignal>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/sqlite/sqlite.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

std::optional<json> camera(uint16_t port, const std::string& id) {
  auto r = test::http_get(port, "/api/v1/cameras");
  if (r.status != 200) return std::nullopt;
  const json body = json::parse(r.body);  // kept alive for the loop
  for (const auto& c : body["cameras"]) {
    if (c["id"] == id) return c;
  }
  return std::nullopt;
}

class EdgeHubTest : public ::testing::Test {
 protected:
  void SetUp() override {
    domain = test::unique_domain_id();
    port = test::free_port();
    db = dir / "hub.sqlite3";
  }
  std::vector<std::string> hub_args() const {
    return {"--config", (test::source_dir() / "config/hub.yaml").string(), "--set", "database.path=" + db.string(),
            "--set", "http.port=" + std::to_string(port), "--set", "dds.domain_id=" + std::to_string(domain),
            "--set", "ingest.offline_after_s=2"};
  }
  std::vector<std::string> edge_args() const {
    return {"--config", (test::source_dir() / "config/cameras/pets-view001.yaml").string(),
            "--set", "source.uri=" + test::shared_data("video/pets2009-s2l1/vtest.avi").string(),
            "--set", "dds.domain_id=" + std::to_string(domain), "--set", "georef.cache_dir=" + (dir / "cache").string(), "--set", "outbox.dir=" + (dir / "outbox").string()};
  }
  bool wait_online(std::chrono::seconds timeout) const {
    return test::eventually([&] {
      auto c = camera(port, "pets-view001");
      return c && (*c)["online"].get<bool>();
    }, timeout);
  }
  std::string logs() const { return "hub log:\n" + test::read_file(dir / "hub.log") + "\nedge log:\n" + test::read_file(dir / "edge.log"); }

  test::TempDir dir;
  int domain = 0;
  uint16_t port = 0;
  std::filesystem::path db;
};

TEST_F(EdgeHubTest, CameraAppearsWithFpsThenGoesOfflineWhenTheEdgeIsKilled) {
  test::Process hub(test::bin_dir() / "livemap-hub", hub_args(), dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 15s)) << logs();

  auto before = camera(port, "pets-view001");
  ASSERT_TRUE(before) << "the registered camera is listed before it ever speaks";
  EXPECT_FALSE((*before)["online"].get<bool>());
  EXPECT_TRUE((*before)["fps"].is_null());

  test::Process edge(test::bin_dir() / "livemap-edge", edge_args(), dir / "edge.log");
  json seen;
  ASSERT_TRUE(test::eventually([&] {
    auto c = camera(port, "pets-view001");
    if (!c || !(*c)["online"].get<bool>() || (*c)["fps"].is_null() || (*c)["fps"].get<double>() <= 0) return false;
    seen = *c;
    return true;
  }, 20s)) << logs();
  // Decoded at the configured real rate of ~7 fps, not as fast as possible.
  ASSERT_TRUE(test::eventually([&] {
    auto c = camera(port, "pets-view001");
    return c && (*c)["frames_total"].get<uint64_t>() >= 14;
  }, 10s));
  seen = *camera(port, "pets-view001");
  EXPECT_NEAR(seen["fps"].get<double>(), 7.0, 1.5) << seen.dump();
  EXPECT_EQ(seen["state"], "running");
  EXPECT_EQ(seen["board"], "x86-generic");
  EXPECT_FALSE(seen["last_heartbeat"].is_null());
  // The edge built its georeferencing table at start and cached it.
  EXPECT_NE(test::read_file(dir / "edge.log").find("georeferencing table 768x576 built"), std::string::npos) << logs();
  EXPECT_FALSE(std::filesystem::is_empty(dir / "cache"));
  // ... and told the hub its geometry: pose, field of view and the ground it covers.
  const json geo = seen["geometry"];
  ASSERT_TRUE(geo.is_object()) << seen.dump();
  ASSERT_TRUE(geo["pose"].is_object()) << geo.dump();
  EXPECT_GT(geo["pose"]["position_site_m"][2].get<double>(), 2) << "the PETS camera stands above the square";
  EXPECT_LT(geo["pose"]["pitch_deg"].get<double>(), 0) << "looking down";
  EXPECT_GT(geo["hfov_deg"].get<double>(), 20);
  EXPECT_LT(geo["hfov_deg"].get<double>(), 120);
  EXPECT_EQ(geo["image_px"], json::array({768, 576}));
  EXPECT_NEAR(geo["fps"].get<double>(), 7.0, 0.5);
  ASSERT_EQ(geo["coverage"]["type"], "Polygon") << geo.dump();
  EXPECT_GE(geo["coverage"]["coordinates"][0].size(), 4u);
  EXPECT_GT(geo["coverage_area_m2"].get<double>(), 100) << "the square PETS shows is tens of metres across";

  edge.signal(SIGKILL);
  ASSERT_TRUE(edge.wait(5s));
  ASSERT_TRUE(test::eventually([&] {
    auto c = camera(port, "pets-view001");
    return c && !(*c)["online"].get<bool>();
  }, 10s)) << "the camera must go offline once its heartbeats stop\n" << logs();

  hub.signal(SIGTERM);
  auto rc = hub.wait(10s);
  ASSERT_TRUE(rc) << "hub did not stop on SIGTERM\n" << logs();
  EXPECT_EQ(*rc, 0) << logs();

  // What the hub accepted is on disk.
  auto database = sql::Database::open(db, true);
  ASSERT_TRUE(database) << database.error().message;
  const int64_t rows = *database->query_int("SELECT COUNT(*) FROM edge_health WHERE camera_id = 'pets-view001'");
  EXPECT_GE(rows, 2);
  EXPECT_GT(*database->query_int("SELECT MAX(frames_total) FROM edge_health"), 10);
  EXPECT_EQ(*database->query_text("SELECT state FROM camera_status WHERE camera_id = 'pets-view001'"), "running");
  EXPECT_EQ(*database->query_text("PRAGMA integrity_check"), "ok");
}

TEST_F(EdgeHubTest, EdgeStoppedWithSigtermSaysSoAndExitsZero) {
  test::Process hub(test::bin_dir() / "livemap-hub", hub_args(), dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 15s)) << logs();
  test::Process edge(test::bin_dir() / "livemap-edge", edge_args(), dir / "edge.log");
  ASSERT_TRUE(wait_online(20s)) << logs();
  edge.signal(SIGTERM);
  auto rc = edge.wait(10s);
  ASSERT_TRUE(rc) << logs();
  EXPECT_EQ(*rc, 0) << logs();
  // Its last heartbeat says "stopping", so it is offline at once rather than after the timeout.
  ASSERT_TRUE(test::eventually([&] {
    auto c = camera(port, "pets-view001");
    return c && (*c)["state"] == "stopping" && !(*c)["online"].get<bool>();
  }, 5s)) << logs();
}

TEST_F(EdgeHubTest, HubRestartRestoresTheLastKnownStatus) {
  {
    test::Process hub(test::bin_dir() / "livemap-hub", hub_args(), dir / "hub.log");
    ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 15s)) << logs();
    test::Process edge(test::bin_dir() / "livemap-edge", edge_args(), dir / "edge.log");
    ASSERT_TRUE(wait_online(20s)) << logs();
    edge.signal(SIGKILL);
    edge.wait(5s);
    hub.signal(SIGTERM);
    ASSERT_TRUE(hub.wait(10s));
  }
  test::Process hub(test::bin_dir() / "livemap-hub", hub_args(), dir / "hub2.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 15s)) << logs();
  auto c = camera(port, "pets-view001");
  ASSERT_TRUE(c);
  EXPECT_FALSE((*c)["online"].get<bool>());
  EXPECT_EQ((*c)["state"], "running") << "last known state, restored from camera_status";
  EXPECT_FALSE((*c)["last_heartbeat"].is_null());
  EXPECT_EQ((*c)["geometry"]["coverage"]["type"], "Polygon") << "geometry restored from camera_info: " << c->dump();
}

// The demo path: the real video through background model, motion detector, tracker and
// segment meter; people reach the live map as objects in metres and the segments the camera
// sees get windows in SQLite (5 s windows here instead of 60 s).
TEST_F(EdgeHubTest, PeopleInTheVideoReachTheMapAndTheSegmentsGetWindows) {
  test::Process hub(test::bin_dir() / "livemap-hub", hub_args(), dir / "hub.log");
  auto args = edge_args();
  for (const char* o : {"measure.window_s=5", "measure.object_state_hz=5"}) {
    args.push_back("--set");
    args.push_back(o);
  }
  test::Process edge(test::bin_dir() / "livemap-edge", args, dir / "edge.log");
  ASSERT_TRUE(wait_online(30s)) << logs();
  int people = 0;
  double max_speed = 0;
  ASSERT_TRUE(test::eventually([&] {
    auto r = test::http_get(port, "/api/v1/objects");
    if (r.status != 200) return false;
    const json body = json::parse(r.body);
    people = 0;
    for (const auto& f : body["features"]) {
      if (f["properties"]["cameras"] != json::array({"pets-view001"})) continue;
      if (f["properties"]["class"] == "person") ++people;
      max_speed = std::max(max_speed, f["properties"]["speed_mps"].get<double>());
      const double h = f["properties"]["height_m"].get<double>();
      EXPECT_TRUE(h == 0 || (h > 0.3 && h < 3.0)) << f.dump();
    }
    return people >= 3;
  }, 30s)) << "people on the map: " << people << "\n" << logs();
  EXPECT_LT(max_speed, 4.0) << "walkers, not cars";
  auto database = sql::Database::open(db, true);
  ASSERT_TRUE(database);
  ASSERT_TRUE(test::eventually([&] {
    auto n = database->query_int("SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'pets-view001' AND segment_id IN "
                                 "('campus-road-west', 'campus-road-east') AND count > 0");
    return n && *n >= 2;
  }, 40s)) << logs();
  // Walking speeds, in cm/s to read them as an integer.
  auto speed = database->query_int("SELECT CAST(AVG(speed_mean_mps) * 100 AS INTEGER) FROM segment_observation WHERE camera_id = 'pets-view001' AND count > 0");
  ASSERT_TRUE(speed);
  EXPECT_GT(*speed, 40);
  EXPECT_LT(*speed, 200);
}

TEST_F(EdgeHubTest, BadConfigsAreRefusedWithTheReason) {
  test::Process bad_hub(test::bin_dir() / "livemap-hub",
                        {"--config", (test::source_dir() / "config/hub.yaml").string(), "--set", "http.port=99999"},
                        dir / "bad-hub.log");
  auto rc = bad_hub.wait(10s);
  ASSERT_TRUE(rc);
  EXPECT_EQ(*rc, 2);
  EXPECT_NE(test::read_file(dir / "bad-hub.log").find("http.port: value 99999 is above the maximum 65535"), std::string::npos)
      << test::read_file(dir / "bad-hub.log");

  test::write_file(dir / "not-a-db.sqlite3", "definitely not sqlite");
  std::vector<std::string> args = hub_args();
  args.push_back("--set");
  args.push_back("database.path=" + (dir / "not-a-db.sqlite3").string());
  test::Process corrupt(test::bin_dir() / "livemap-hub", args, dir / "corrupt.log");
  auto rc2 = corrupt.wait(10s);
  ASSERT_TRUE(rc2);
  EXPECT_EQ(*rc2, 1);
  EXPECT_NE(test::read_file(dir / "corrupt.log").find("not-a-db.sqlite3"), std::string::npos) << test::read_file(dir / "corrupt.log");
  EXPECT_EQ(test::read_file(dir / "not-a-db.sqlite3"), "definitely not sqlite") << "the hub must not overwrite it";

  // A chosen count view on a segment the road graph does not have.
  std::vector<std::string> views = hub_args();
  views.insert(views.end(), {"--set", "fusion.count_views=[{segment: no-such-segment, camera: pets-view001}]"});
  test::Process no_segment(test::bin_dir() / "livemap-hub", views, dir / "no-segment.log");
  auto rc3 = no_segment.wait(10s);
  ASSERT_TRUE(rc3);
  EXPECT_NE(*rc3, 0);
  EXPECT_NE(test::read_file(dir / "no-segment.log").find("fusion.count_views[0].segment: \"no-such-segment\" is not a segment of the road graph"),
            std::string::npos)
      << test::read_file(dir / "no-segment.log");
}

}  // namespace
}  // namespace livemap
