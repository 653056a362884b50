// Sky cameras end to end, as separate processes: two livemap-edge sky cameras replay the
// WSISEG all-sky stills and publish SkyObservations over loopback DDS; livemap-hub stores
// them in SQLite, interpolates the cloud field between them and serves it (JSON, PNG and
// per district) over HTTP.
#include <csignal>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/sqlite/sqlite.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

TEST(CloudsEndToEnd, TwoSkyCamerasMakeOneServedAndStoredCloudField) {
  test::TempDir dir;
  const int domain = test::unique_domain_id();
  const uint16_t port = test::free_port();
  const auto db = dir.path() / "hub.sqlite3";
  test::Process hub(test::bin_dir() / "livemap-hub",
                    {"--config", (test::source_dir() / "config/hub.yaml").string(), "--set", "database.path=" + db.string(), "--set",
                     "http.port=" + std::to_string(port), "--set", "dds.domain_id=" + std::to_string(domain), "--set",
                     "cameras=[{id: sky-a, role: sky, position: [0, 0]}, {id: sky-b, role: sky, position: [8000, 2000]}]", "--set",
                     "clouds.update_period_s=1", "--set", "clouds.store_period_s=1"},
                    dir.path() / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 15s)) << test::read_file(dir.path() / "hub.log");
  auto edge = [&](const std::string& id, const std::string& position) {
    return std::make_unique<test::Process>(
        test::bin_dir() / "livemap-edge",
        std::vector<std::string>{"--config", (test::source_dir() / "config/cameras/wsiseg-sky.yaml").string(), "--set", "id=" + id, "--set",
                                 "source.uri=" + test::shared_data("sky/wsiseg/images").string(), "--set", "source.fps_override=4",
                                 "--set", "sky.valid_mask=" + test::shared_data("sky/wsiseg/mask_cam.png").string(), "--set",
                                 "sky.analysis_period_s=0.25", "--set", "sky.window_s=10", "--set", "sky.position_in_site=" + position,
                                 "--set", "outbox.dir=" + (dir.path() / "outbox").string(), "--set", "dds.domain_id=" + std::to_string(domain)},
        dir.path() / (id + ".log"));
  };
  auto a = edge("sky-a", "[0, 0]");
  auto b = edge("sky-b", "[8000, 2000]");
  auto logs = [&] {
    return "hub:\n" + test::read_file(dir.path() / "hub.log") + "\nsky-a:\n" + test::read_file(dir.path() / "sky-a.log") + "\nsky-b:\n" +
           test::read_file(dir.path() / "sky-b.log");
  };
  json field;
  ASSERT_TRUE(test::eventually([&] {
    auto r = test::http_get(port, "/api/v1/clouds");
    if (r.status != 200) return false;
    field = json::parse(r.body);
    return field["cameras"] == 2;
  }, 60s)) << logs();
  const int w = field["grid"]["width"], h = field["grid"]["height"];
  EXPECT_EQ(field["samples"], 34) << "17 sector samples from each camera";
  ASSERT_EQ(field["density"].size(), static_cast<std::size_t>(w * h));
  for (const auto& v : field["density"]) {
    ASSERT_GE(v.get<double>(), 0.0);
    ASSERT_LE(v.get<double>(), 1.0);
  }
  // The grid spans both cameras' samples (the outer ring lies tan 58.3° · 1500 m = 2.4 km out)
  // with the 3 km margin.
  EXPECT_LE(field["grid"]["x0_m"].get<double>(), -2000 - 3000);
  EXPECT_GE(field["grid"]["x0_m"].get<double>() + w * 250.0, 8000 + 2000 + 3000);

  auto png = test::http_get(port, "/api/v1/clouds?format=png");
  ASSERT_EQ(png.status, 200);
  const cv::Mat img = cv::imdecode(std::vector<uint8_t>(png.body.begin(), png.body.end()), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(img.cols, w);
  EXPECT_EQ(img.rows, h);
  auto districts = test::http_get(port, "/api/v1/clouds/districts");
  ASSERT_EQ(districts.status, 200);
  EXPECT_EQ(json::parse(districts.body)["features"].size(), 4u);

  // On disk: both cameras' observations, acknowledged, and stored fields.
  ASSERT_TRUE(test::eventually([&] {
    auto conn = sql::Database::open(db, true);
    if (!conn) return false;
    auto cams = conn->query_int("SELECT COUNT(DISTINCT camera_id) FROM sky_observation");
    auto fields = conn->query_int("SELECT COUNT(*) FROM cloud_field WHERE cameras = 2");
    auto acked = conn->query_int("SELECT COUNT(*) FROM camera_ack WHERE acked_seq >= 1");
    return cams && *cams == 2 && fields && *fields >= 1 && acked && *acked == 2;
  }, 20s)) << logs();
  a->signal(SIGTERM);
  b->signal(SIGTERM);
  EXPECT_EQ(a->wait(10s), 0) << logs();
  EXPECT_EQ(b->wait(10s), 0) << logs();
  hub.signal(SIGTERM);
  EXPECT_EQ(hub.wait(10s), 0) << logs();
}

}  // namespace
}  // namespace livemap
