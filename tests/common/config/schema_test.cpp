#include <sstream>
#include <cmath>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "common/config/livemap_config.hpp"
#include "tests/support/support.hpp"
#include "tests/support/tsai_reference.hpp"

namespace livemap::config {
namespace {

using test::TempDir;
using test::write_file;

const char* kMinimalCamera = R"(
id: cam-1
site: {name: test, crs_epsg: 32633, origin: [500000, 4000000, 0]}
source: {uri: /dev/null}
image: {width: 640, height: 480}
intrinsics: {fx: 500, fy: 500, cx: 320, cy: 240}
cam_from_site: {rotation: [1,0,0, 0,1,0, 0,0,1], translation_m: [0, 0, 10]}
)";

TEST(CameraConfig, MinimalFileTakesDefaults) {
  TempDir dir;
  write_file(dir / "cam.yaml", kMinimalCamera);
  auto c = load_camera(dir / "cam.yaml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->id, "cam-1");
  EXPECT_EQ(c->board, "x86-generic");
  EXPECT_EQ(c->source.kind, SourceKind::kFile);
  EXPECT_TRUE(c->source.real_time);
  EXPECT_DOUBLE_EQ(c->health.period_s, 1.0);
  EXPECT_EQ(c->dds.domain_id, 0);
  EXPECT_EQ(c->log_level, "info");
  EXPECT_DOUBLE_EQ(c->distortion.k1, 0.0);
  EXPECT_EQ(c->site.crs_epsg, 32633);
}

// Each bad input, what makes it bad, and the words the error must contain.
struct BadCase {
  const char* why;
  const char* edit;  // an override applied to the minimal file
  const char* expect;
};

class BadCamera : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadCamera, IsRefusedWithFieldAndReason) {
  TempDir dir;
  write_file(dir / "cam.yaml", kMinimalCamera);
  auto c = load_camera(dir / "cam.yaml", {GetParam().edit});
  ASSERT_FALSE(c) << GetParam().why;
  EXPECT_NE(c.error().message.find(GetParam().expect), std::string::npos)
      << GetParam().why << "\nmessage was: " << c.error().message;
  EXPECT_NE(c.error().message.find("cam.yaml"), std::string::npos) << "the error names the file";
}

INSTANTIATE_TEST_SUITE_P(
    Table, BadCamera,
    ::testing::Values(
        BadCase{"unknown key", "colour=blue", "colour: unknown key"},
        BadCase{"id with a space", "id=a b", "id: value \"a b\" has the character ' '"},
        BadCase{"id too long for the wire", "id=abcdefghijklmnopqrstuvwxyz0123456789", "id: is 36 characters long; the limit is 31"},
        BadCase{"focal length negative", "intrinsics.fx=-5", "intrinsics.fx: value -5 is below the minimum 1 px"},
        BadCase{"focal length not a number", "intrinsics.fx=wide", "intrinsics.fx: value \"wide\" is not a number"},
        BadCase{"focal length NaN", "intrinsics.fx=.nan", "intrinsics.fx: value \".nan\" is not a number"},
        BadCase{"width not an integer", "image.width=640.5", "image.width: value \"640.5\" is not an integer"},
        BadCase{"unknown source kind", "source.kind=floppy", "source.kind: value \"floppy\" is not one of: file | url | images | v4l2 | libcamera"},
        BadCase{"origin with two numbers", "site.origin=[1, 2]", "site.origin: must be a list of 3 numbers"},
        BadCase{"EPSG code out of range", "site.crs_epsg=7", "site.crs_epsg: value 7 is below the minimum 1024"},
        BadCase{"mirrored rotation", "cam_from_site.rotation=[1,0,0, 0,1,0, 0,0,-1]", "determinant −1: the frame is mirrored"},
        BadCase{"rotation not orthonormal", "cam_from_site.rotation=[1,0.1,0, 0,1,0, 0,0,1]", "is not orthonormal"},
        BadCase{"missing required intrinsics", "intrinsics=", "intrinsics: is required"},
        BadCase{"missing required field", "intrinsics.cy=", "intrinsics.cy: is required"},
        BadCase{"principal point outside the image", "intrinsics.cx=5000", "principal point (5000, 240) lies outside the 640x480 image"},
        BadCase{"bool that is not", "source.loop=sometimes", "source.loop: must be true or false"},
        BadCase{"segment polygon too short", "segments=[{id: s1, polygon: [[0,0],[1,1]]}]", "segments[0].polygon: must be a list of 3 to 64"},
        BadCase{"duplicate segment ids", "segments=[{id: s1, polygon: [[0,0],[1,0],[1,1]]}, {id: s1, polygon: [[0,0],[1,0],[1,1]]}]", "segments[1].id: duplicates segments[0].id"},
        BadCase{"DSM path that does not exist", "dsm=/nonexistent/dsm.tif", "dsm: file \"/nonexistent/dsm.tif\" does not exist"},
        BadCase{"bad log level", "log_level=chatty", "log_level: value \"chatty\" is not one of"},
        BadCase{"heartbeat too fast", "health.period_s=0.01", "health.period_s: value 0.01 is below the minimum 0.1 s"},
        BadCase{"domain id above DDS's range", "dds.domain_id=300", "dds.domain_id: value 300 is above the maximum 232"},
        BadCase{"illuminator without hysteresis", "appliance.illuminator_off_above=30", "illuminator_off_above: must be above illuminator_on_below"},
        BadCase{"board profile that does not exist", "appliance.board_profile=/nonexistent/board.yaml", "appliance.board_profile: file \"/nonexistent/board.yaml\" does not exist"}));

TEST(CameraConfig, AllErrorsAreReportedAtOnceWithLineNumbers) {
  TempDir dir;
  write_file(dir / "cam.yaml", "id: ok-id\nsite: {name: x, crs_epsg: 2100, origin: [0, 0, 0]}\nsource: {uri: x}\n"
                               "image: {width: 10, height: 480}\nintrinsics: {fx: 0, fy: 500, cx: 1, cy: 1}\n"
                               "cam_from_site: {rotation: [1,0,0,0,1,0,0,0,1], translation_m: [0,0,1]}\nextra: 1\n");
  auto c = load_camera(dir / "cam.yaml");
  ASSERT_FALSE(c);
  const std::string& m = c.error().message;
  EXPECT_NE(m.find("cam.yaml:7:1: extra: unknown key"), std::string::npos) << m;
  EXPECT_NE(m.find("cam.yaml:4:16: image.width: value 10 is below the minimum 16 px"), std::string::npos) << m;
  EXPECT_NE(m.find("cam.yaml:5:18: intrinsics.fx: value 0 is below the minimum 1 px"), std::string::npos) << m;
}

TEST(CameraConfig, DuplicateKeysAreRefusedWithTheirLine) {
  TempDir dir;
  write_file(dir / "cam.yaml", std::string(kMinimalCamera) + "log_level: info\nlog_level: debug\n");
  auto c = load_camera(dir / "cam.yaml");
  ASSERT_FALSE(c) << "yaml-cpp would keep one of them silently";
  EXPECT_NE(c.error().message.find("log_level: appears twice in this mapping"), std::string::npos) << c.error().message;
  write_file(dir / "nested.yaml", std::string(kMinimalCamera) + "health: {period_s: 1, period_s: 2}\n");
  c = load_camera(dir / "nested.yaml");
  ASSERT_FALSE(c);
  EXPECT_NE(c.error().message.find("health.period_s: appears twice"), std::string::npos) << c.error().message;
}

TEST(CameraConfig, SyntaxErrorNamesTheLine) {
  TempDir dir;
  write_file(dir / "cam.yaml", "id: x\nsite: [unclosed\n");
  auto c = load_camera(dir / "cam.yaml");
  ASSERT_FALSE(c);
  EXPECT_NE(c.error().message.find("YAML syntax error"), std::string::npos) << c.error().message;
}

TEST(CameraConfig, MissingFileIsAClearError) {
  auto c = load_camera("/nonexistent/camera.yaml");
  ASSERT_FALSE(c);
  EXPECT_NE(c.error().message.find("cannot open \"/nonexistent/camera.yaml\""), std::string::npos) << c.error().message;
}

TEST(CameraConfig, SiteMayComeFromAnotherFileRelativeToThisOne) {
  TempDir dir;
  std::filesystem::create_directories(dir / "sites");
  std::filesystem::create_directories(dir / "cameras");
  write_file(dir / "sites/s.yaml", "name: shared site\ncrs_epsg: 3007\norigin: [1, 2, 3]\n");
  std::string cam = kMinimalCamera;
  cam.replace(cam.find("site: {"), cam.find('\n', cam.find("site: {")) - cam.find("site: {"), "site: ../sites/s.yaml");
  write_file(dir / "cameras/c.yaml", cam);
  auto c = load_camera(dir / "cameras/c.yaml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->site.name, "shared site");
  EXPECT_EQ(c->site.origin_in_crs, (std::vector<double>{1, 2, 3}));

  write_file(dir / "sites/s.yaml", "name: shared site\ncrs_epsg: 3007\norigin: [1, 2, 3]\nzone: 33\n");
  auto bad = load_camera(dir / "cameras/c.yaml");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("s.yaml:4:1: zone: unknown key"), std::string::npos) << bad.error().message;
}

TEST(Overrides, AreValidatedLikeTheFile) {
  TempDir dir;
  write_file(dir / "cam.yaml", kMinimalCamera);
  auto c = load_camera(dir / "cam.yaml", {"dds.domain_id=17", "source.fps_override=7.5"});
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->dds.domain_id, 17);
  EXPECT_DOUBLE_EQ(c->source.fps_override, 7.5);
  auto bad = load_camera(dir / "cam.yaml", {"no-equals-sign"});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("must look like key.path=value"), std::string::npos);
}

TEST(HubConfig, ExampleLoadsAndDuplicateCamerasAreRefused) {
  auto h = load_hub(test::source_dir() / "config/hub.yaml");
  ASSERT_TRUE(h) << h.error().message;
  ASSERT_EQ(h->cameras.size(), 2u);
  EXPECT_EQ(h->cameras[0].id, "pets-view001");
  EXPECT_EQ(h->cameras[1].role, CameraRole::kSky);
  EXPECT_TRUE(h->clouds.districts.is_absolute()) << "resolved against the config file's directory";
  EXPECT_DOUBLE_EQ(h->clouds.cell_m, 250);
  EXPECT_EQ(h->http.port, 8080);
  EXPECT_EQ(h->http.bind_address, "127.0.0.1");
  EXPECT_TRUE(h->dds.config.is_absolute());
  EXPECT_EQ(h->http.cors_allow_origins, "*") << "the API's data is public by default; tokens guard the rest";
  EXPECT_TRUE(load_hub(test::source_dir() / "config/hub.yaml", {"http.cors_allow_origins=https://a.example http://b.example:8000"}));
  for (const std::string bad : {"https://a.example/", "ftp://a.example", "a.example", "https://"}) {
    auto c = load_hub(test::source_dir() / "config/hub.yaml", {"http.cors_allow_origins=" + bad});
    ASSERT_FALSE(c) << bad;
    EXPECT_NE(c.error().message.find("http.cors_allow_origins"), std::string::npos) << c.error().message;
  }
  auto dup = load_hub(test::source_dir() / "config/hub.yaml", {"cameras=[{id: a}, {id: a}]"});
  ASSERT_FALSE(dup);
  EXPECT_NE(dup.error().message.find("cameras[1].id: duplicates cameras[0].id \"a\""), std::string::npos);
  // Chosen count views: one camera per segment, and a camera the hub accepts.
  auto views = load_hub(test::source_dir() / "config/hub.yaml", {"cameras=[{id: a}, {id: b}]", "fusion.count_views=[{segment: s1, camera: b}]"});
  ASSERT_TRUE(views) << views.error().message;
  ASSERT_EQ(views->fusion.count_views.size(), 1u);
  EXPECT_EQ(views->fusion.count_views[0].camera, "b");
  auto twice = load_hub(test::source_dir() / "config/hub.yaml",
                        {"cameras=[{id: a}, {id: b}]", "fusion.count_views=[{segment: s1, camera: a}, {segment: s1, camera: b}]"});
  ASSERT_FALSE(twice);
  EXPECT_NE(twice.error().message.find("count_views[1].segment: duplicates count_views[0].segment \"s1\""), std::string::npos)
      << twice.error().message;
  auto stranger = load_hub(test::source_dir() / "config/hub.yaml", {"cameras=[{id: a}]", "fusion.count_views=[{segment: s1, camera: z}]"});
  ASSERT_FALSE(stranger);
  EXPECT_NE(stranger.error().message.find("fusion.count_views[0].camera: \"z\" is not in cameras"), std::string::npos)
      << stranger.error().message;
}

TEST(CameraConfig, SkyCameraNeedsItsCircleOrMaskAndAPosition) {
  const auto file = test::source_dir() / "config/cameras/wsiseg-sky.yaml";
  auto c = load_camera(file);
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->role, CameraRole::kSky);
  EXPECT_EQ(c->source.kind, SourceKind::kImages);
  EXPECT_EQ(c->sky.centre_px.size(), 2u);
  EXPECT_DOUBLE_EQ(c->sky.cloud_base_m, 1500);
  EXPECT_EQ(c->intrinsics.fx, 0) << "a fisheye sky camera needs no pinhole intrinsics";
  const std::pair<std::vector<std::string>, std::string> bad[] = {
      {{"sky.projection=calibrated"}, "intrinsics: is required"},
      {{"sky.model=/no/such/model.yml"}, "sky.model"},
      {{"sky.cloud_base_m=10"}, "sky.cloud_base_m"},
  };
  for (const auto& [overrides, expect] : bad) {
    auto r = load_camera(file, overrides);
    ASSERT_FALSE(r) << overrides.front();
    EXPECT_NE(r.error().message.find(expect), std::string::npos) << r.error().message;
  }
  // The same camera with keys left out.
  test::TempDir dir;
  auto without = [&](std::initializer_list<const char*> keys) {
    std::istringstream in(test::read_file(file));
    std::string out, line;
    while (std::getline(in, line)) {
      bool drop = false;
      for (const char* k : keys) drop |= line.find(std::string(k) + ":") != std::string::npos;
      if (line.rfind("site:", 0) == 0) line = "site: " + (test::source_dir() / "config/sites/pets2009.yaml").string();
      if (line.find("config: ../dds") != std::string::npos) line = "  config: " + (test::source_dir() / "config/dds/loopback.xml").string();
      if (!drop) out += line + "\n";
    }
    test::write_file(dir.path() / "sky.yaml", out);
    return load_camera(dir.path() / "sky.yaml");
  };
  ASSERT_TRUE(without({})) << "the rewritten copy itself loads";
  const std::pair<std::initializer_list<const char*>, std::string> missing[] = {
      {{"centre_px", "radius_px"}, "sky.valid_mask: is required for a fisheye sky camera"},
      {{"radius_px"}, "give centre_px and radius_px together"},
      {{"position_in_site"}, "sky.position_in_site: is required"},
  };
  for (const auto& [keys, expect] : missing) {
    auto r = without(keys);
    ASSERT_FALSE(r) << expect;
    EXPECT_NE(r.error().message.find(expect), std::string::npos) << r.error().message;
  }
  // A street camera still needs its intrinsics.
  auto street = load_camera(test::source_dir() / "config/cameras/pets-view001.yaml", {"intrinsics.fx=0"});
  EXPECT_FALSE(street);
}

TEST(Reference, CommittedCopyMatchesTheSchema) {
  const std::string committed = test::read_file(test::source_dir() / "config/REFERENCE.md");
  EXPECT_EQ(committed, reference()) << "config/REFERENCE.md is stale: regenerate with "
                                       "build/bin/livemap-config reference > config/REFERENCE.md";
  EXPECT_NE(committed.find("| `fx` | number | px | **required** | [1, 1000000] |"), std::string::npos);
}

Eigen::Vector2d config_project(const CameraConfig& c, const Eigen::Vector3d& p_site_m) {
  Eigen::Matrix3d R;
  for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = c.cam_from_site.rotation[static_cast<std::size_t>(i)];
  const Eigen::Vector3d t(c.cam_from_site.translation_m[0], c.cam_from_site.translation_m[1], c.cam_from_site.translation_m[2]);
  const Eigen::Vector3d pc = R * p_site_m + t;
  const double x = pc.x() / pc.z(), y = pc.y() / pc.z(), r2 = x * x + y * y;
  const auto& d = c.distortion;
  const double radial = 1 + d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
  const double xd = x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x);
  const double yd = y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y;
  return {c.intrinsics.fx * xd + c.intrinsics.skew * yd + c.intrinsics.cx, c.intrinsics.fy * yd + c.intrinsics.cy};
}

TEST(PetsExample, TranscriptionReproducesTheTsaiCalibration) {
  auto c = load_camera(test::source_dir() / "config/cameras/pets-view001.yaml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->image.width, 768);
  int checked = 0;
  double worst = 0;
  // A grid of ground points; keep those that land inside the image.
  for (double x = -20; x <= 30; x += 2.5) {
    for (double y = -20; y <= 30; y += 2.5) {
      const Eigen::Vector3d p(x, y, 0);
      const Eigen::Vector2d ref = test::tsai_project(test::kPetsView001, p);
      if (ref.x() < 0 || ref.x() >= 768 || ref.y() < 0 || ref.y() >= 576) continue;
      worst = std::max(worst, (config_project(*c, p) - ref).norm());
      ++checked;
    }
  }
  ASSERT_GT(checked, 30) << "too few ground points inside the image to judge";
  EXPECT_LT(worst, 0.1) << "pixels between the Tsai model and the config's pinhole + Brown-Conrady form";
}

}  // namespace
}  // namespace livemap::config

namespace livemap::config {
namespace {

// Every board folder holds a profile that the schema accepts, named as its folder.
TEST(BoardProfiles, EveryProfileLoads) {
  const auto boards = test::source_dir() / "boards";
  int profiles = 0;
  for (const auto& entry : std::filesystem::directory_iterator(boards)) {
    if (!entry.is_directory() || entry.path().filename() == "common") continue;
    const auto file = entry.path() / "profile.yaml";
    ASSERT_TRUE(std::filesystem::exists(file)) << entry.path() << " has no profile.yaml";
    auto b = load_board(file);
    ASSERT_TRUE(b) << b.error().message;
    EXPECT_EQ(b->name, entry.path().filename().string());
    EXPECT_FALSE(b->thermal_zone.empty());
    ++profiles;
  }
  EXPECT_EQ(profiles, 4) << "rpi4, rpi5, jetson-orin-nano, x86-generic";
  auto pi = load_board(boards / "rpi4/profile.yaml");
  ASSERT_TRUE(pi);
  EXPECT_EQ(pi->capture, SourceKind::kLibcamera);
  EXPECT_EQ(pi->tamper_switch.line, "GPIO27");
  EXPECT_FALSE(pi->tamper_switch.active_low) << "open door = high through the pull-up = tamper";
  auto x86 = load_board(boards / "x86-generic/profile.yaml");
  ASSERT_TRUE(x86);
  EXPECT_TRUE(x86->status_led.chip.empty()) << "no GPIO on a generic PC";
}

TEST(BoardProfiles, BrokenProfilesAreRefusedNamingTheField) {
  test::TempDir dir;
  std::filesystem::create_directories(dir.path() / "rpi4");
  const auto file = dir.path() / "rpi4/profile.yaml";
  test::write_file(file, "name: rpi4\nstatus_led: {chip: gpiochip0}\n");
  auto b = load_board(file);
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().message.find("status_led.line"), std::string::npos) << b.error().message;
  test::write_file(file, "name: rpi5\n");
  b = load_board(file);
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().message.find("folder"), std::string::npos) << b.error().message;
  test::write_file(file, "name: rpi4\nthermal_zone: /etc/passwd\n");
  b = load_board(file);
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().message.find("thermal_zone"), std::string::npos) << b.error().message;
}

}  // namespace
}  // namespace livemap::config
