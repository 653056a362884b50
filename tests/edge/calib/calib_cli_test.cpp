// livemap-calib as a person runs it: real files in, the documented JSON and errors out.
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "common/geometry/dsm.hpp"
#include "edge/calib/calib.hpp"
#include "tests/support/athens_camera.hpp"
#include "tests/support/support.hpp"

namespace livemap::calib {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;
using test::CliRun;

test::CliRun calib(const std::vector<std::string>& args, const test::TempDir& dir) { return test::run_cli("livemap-calib", args, dir); }

json last_json_line(const std::string& out) {
  const auto start = out.rfind("\n{");
  return json::parse(start == std::string::npos ? out : out.substr(start + 1));
}

// Survey points of the PETS camera written as a person would: CSV, a header, one point per row.
void write_pets_survey(const std::filesystem::path& csv, bool north_first) {
  auto cam = import_tsai_xml(test::shared_data("video/pets2009-s2l1/View_001.xml"));
  std::ofstream out(csv);
  out << "name,u,v,x,y,z\n";
  const Eigen::Vector2d px[5] = {{77, 259}, {691, 259}, {77, 518}, {691, 518}, {384, 374}};
  for (int i = 0; i < 5; ++i) {
    const geo::Ray r = cam->ray_through(px[i]);
    Eigen::Vector3d p = r.at(-r.origin.z() / r.direction.z());
    if (i == 4) p.z() += 3;
    const auto uv = *cam->project(p);
    if (north_first) std::swap(p.x(), p.y());
    out << "P" << i + 1 << "," << uv.x() << "," << uv.y() << "," << p.x() << "," << p.y() << "," << p.z() << "\n";
  }
}

const char* kPetsIntrinsics[] = {"--fx", "1185.0013005118", "--fy", "1194.6060867527", "--cx", "324.22149053", "--cy", "282.56650051",
                                 "--dist", "-0.1577201186,0.0746269074,0,0,-0.0470806588"};

TEST(CalibCli, ExtrinsicsJsonHasTheCentreAndRms) {
  test::TempDir dir;
  write_pets_survey(dir / "survey.csv", false);
  std::vector<std::string> args{"extrinsics", "--gcps", (dir / "survey.csv").string(), "--json"};
  args.insert(args.end(), std::begin(kPetsIntrinsics), std::end(kPetsIntrinsics));
  const CliRun r = calib(args, dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  const json j = last_json_line(r.out);
  ASSERT_EQ(j["camera_centre"].size(), 3u);
  EXPECT_NEAR(j["camera_centre"][0].get<double>(), -28.940, 0.01);
  EXPECT_NEAR(j["camera_centre"][1].get<double>(), -19.529, 0.01);
  EXPECT_NEAR(j["camera_centre"][2].get<double>(), 7.066, 0.01);
  EXPECT_LT(j["rms_px"].get<double>(), 0.01);
  EXPECT_EQ(j["residuals_px"].size(), 5u);

  // A north-first survey: read with --axes neu, the centre comes back in north-east order.
  write_pets_survey(dir / "neu.csv", true);
  args[2] = (dir / "neu.csv").string();
  args.push_back("--axes");
  args.push_back("neu");
  const CliRun neu = calib(args, dir);
  ASSERT_EQ(neu.rc, 0) << neu.out;
  EXPECT_NEAR(last_json_line(neu.out)["camera_centre"][0].get<double>(), -19.529, 0.01);
  // ... and without it, the mirror is named rather than a bad pose returned.
  args.resize(args.size() - 2);
  const CliRun mirrored = calib(args, dir);
  EXPECT_EQ(mirrored.rc, 1);
  EXPECT_NE(mirrored.out.find("fit only mirrored"), std::string::npos) << mirrored.out;
}

TEST(CalibCli, BadSurveysAreRefusedWithTheReason) {
  test::TempDir dir;
  struct Case {
    const char* why;
    const char* csv;
    const char* expect;
  };
  const Case cases[] = {
      {"three points", "a,1,1,0,0,0\nb,2,2,1,0,0\nc,3,3,0,1,0\n", "at least 4 are needed"},
      {"duplicate names", "a,1,1,0,0,0\nb,2,2,1,0,0\nc,3,3,0,1,0\na,4,4,1,1,0\n", "\"a\" appears twice"},
      {"collinear", "a,1,1,0,0,0\nb,2,2,1,0,0\nc,3,3,2,0,0\nd,4,4,3,0,0\n", "collinear"},
      {"NaN", "a,1,1,0,0,0\nb,2,2,1,0,0\nc,3,3,0,1,0\nd,nan,4,1,1,0\n", "non-finite"},
      {"text in a number", "a,1,1,0,0,0\nb,2,x,1,0,0\n", "\"x\" is not a number"},
  };
  for (const auto& c : cases) {
    test::write_file(dir / "bad.csv", c.csv);
    const CliRun r = calib({"extrinsics", "--gcps", (dir / "bad.csv").string(), "--fx", "1000", "--fy", "1000", "--cx", "320", "--cy", "240"}, dir);
    EXPECT_EQ(r.rc, 1) << c.why;
    EXPECT_NE(r.out.find(c.expect), std::string::npos) << c.why << ": " << r.out;
  }
  const CliRun no_k = calib({"extrinsics", "--gcps", (dir / "bad.csv").string()}, dir);
  EXPECT_EQ(no_k.rc, 1);
  EXPECT_NE(no_k.out.find("give --intrinsics CAMERA.yaml or --fx --fy --cx --cy"), std::string::npos) << no_k.out;
}

TEST(CalibCli, SeattleLatLonToHomography) {
  test::TempDir dir;
  const CliRun conv = calib({"import-latlon", "--points", test::shared_data("calib-seattle/points.json").string(), "--camera", "1",
                          "--epsg", "32610", "--gcps-out", (dir / "sea.csv").string()}, dir);
  ASSERT_EQ(conv.rc, 0) << conv.out;
  const CliRun h = calib({"homography", "--gcps", (dir / "sea.csv").string(), "--threshold", "10", "--json"}, dir);
  ASSERT_EQ(h.rc, 0) << h.out;
  const json j = last_json_line(h.out);
  EXPECT_EQ(j["ground_from_image"].size(), 9u);
  EXPECT_GE(j["inliers"].get<int>(), 5);
  EXPECT_LT(j["rms_px"].get<double>(), 10.0);
  // At 3 px only a minimal set survives: the tool says the fit is unchecked.
  const CliRun strict = calib({"homography", "--gcps", (dir / "sea.csv").string(), "--json"}, dir);
  ASSERT_EQ(strict.rc, 0);
  EXPECT_NE(strict.out.find("only 4 inliers"), std::string::npos) << strict.out;
}

TEST(CalibCli, DsmTileForACameraConfig) {
  test::TempDir dir;
  test::write_file(dir / "cam.yaml", test::athens_camera_yaml());
  const CliRun r = calib({"dsm-tile", "--dsm", test::shared_data("dsm/athens/DSM.tif").string(), "--camera", (dir / "cam.yaml").string(),
                       "-o", (dir / "tile.tif").string(), "--max-range", "150"}, dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("EPSG:2100"), std::string::npos);
  // The tile is what the edge then loads as its DSM.
  auto cfg = config::load_camera(dir / "cam.yaml", {"dsm=" + (dir / "tile.tif").string()});
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto dsm = geo::Dsm::load(cfg->dsm, cfg->site);
  ASSERT_TRUE(dsm) << dsm.error().message;
  EXPECT_LT(dsm->width(), 400);
  const CliRun bad = calib({"dsm-tile", "--dsm", (dir / "cam.yaml").string(), "--camera", (dir / "cam.yaml").string(), "-o",
                         (dir / "t2.tif").string()}, dir);
  EXPECT_EQ(bad.rc, 1);
  EXPECT_NE(bad.out.find("cannot be read as a raster"), std::string::npos) << bad.out;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) {
    EXPECT_EQ(e.path().filename().string().find("partial"), std::string::npos) << "no partial output left: " << e.path();
  }

  // -o naming the input DSM (here through another spelling of its path) is refused and the
  // DSM is left whole; before, the crop replaced it.
  std::filesystem::copy_file(test::shared_data("dsm/athens/DSM.tif"), dir / "DSM.tif");
  const auto size = std::filesystem::file_size(dir / "DSM.tif");
  const CliRun self = calib({"dsm-tile", "--dsm", (dir / "DSM.tif").string(), "--camera", (dir / "cam.yaml").string(), "-o",
                          (dir.path() / "." / "DSM.tif").string()}, dir);
  EXPECT_EQ(self.rc, 1) << self.out;
  EXPECT_NE(self.out.find("is the input DSM"), std::string::npos) << self.out;
  EXPECT_EQ(std::filesystem::file_size(dir / "DSM.tif"), size);
}

TEST(CalibCli, IntrinsicsWriteIntoTheCameraConfig) {
  test::TempDir dir;
  std::filesystem::create_directories(dir / "boards");
  for (const auto& e : std::filesystem::directory_iterator("/usr/share/doc/opencv-doc/examples/data")) {
    const std::string n = e.path().filename().string();
    if (n.rfind("left0", 0) == 0 && n.size() == 10) std::filesystem::copy_file(e.path(), dir / "boards" / n);
  }
  test::write_file(dir / "cam.yaml", R"(
id: bench-cam
site: {name: lab, crs_epsg: 2100, origin: [0, 0, 0]}
source: {uri: /dev/null}
image: {width: 100, height: 100}
intrinsics: {fx: 1, fy: 1, cx: 50, cy: 50}
cam_from_site: {rotation: [1,0,0, 0,1,0, 0,0,1], translation_m: [0, 0, 1]}
)");
  const CliRun r = calib({"intrinsics", "--images", (dir / "boards").string(), "--board", "9x6", "--square-mm", "25", "--camera",
                       (dir / "cam.yaml").string(), "--json"}, dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_LT(last_json_line(r.out)["rms_px"].get<double>(), 0.5);
  auto cfg = config::load_camera(dir / "cam.yaml");
  ASSERT_TRUE(cfg) << cfg.error().message;
  EXPECT_EQ(cfg->image.width, 640);
  EXPECT_NEAR(cfg->intrinsics.fx, 534, 8);
  EXPECT_TRUE(std::filesystem::exists(dir / "cam.yaml.bak"));
  const CliRun bad_board = calib({"intrinsics", "--images", (dir / "boards").string(), "--board", "nine-by-six", "--square-mm", "25"}, dir);
  EXPECT_EQ(bad_board.rc, 1);
  EXPECT_NE(bad_board.out.find("--board must look like 9x6"), std::string::npos);
}


TEST(CalibCli, DsmFromPointsAndCompareSurfacesSpeakJson) {
  test::TempDir dir;
  const std::string las = test::shared_data("dsm/autzen/autzen_trim.las").string();
  const CliRun dsm = calib({"dsm-from-points", "--points", las, "-o", (dir / "dsm.tif").string(), "--dem-out",
                            (dir / "dem.tif").string(), "--cell", "2", "--json"}, dir);
  ASSERT_EQ(dsm.rc, 0) << dsm.out;
  const json d = last_json_line(dsm.out);
  EXPECT_EQ(d["epsg"], 2993);
  EXPECT_EQ(d["units"], "metre");
  EXPECT_EQ(d["width"], 181);  // 359 m from a cell edge on a multiple of 2 m
  EXPECT_EQ(d["points_read"], 110000);
  EXPECT_NE(d["crs"].get<std::string>().find("foot"), std::string::npos);
  EXPECT_GT(d["dem_cells_measured"].get<int>(), 1000);

  const CliRun cmp = calib({"compare-surfaces", "--reference", las, "--test", (dir / "dsm.tif").string(), "--plot",
                            (dir / "h.png").string(), "--changes", (dir / "c.tif").string(), "--json"}, dir);
  ASSERT_EQ(cmp.rc, 0) << cmp.out;
  const json c = last_json_line(cmp.out);
  for (const char* k : {"rotation_deg", "translation_m", "rmse_m", "within_5cm", "within_10cm", "within_20cm", "histogram", "changes"}) {
    EXPECT_TRUE(c.contains(k)) << k;
  }
  EXPECT_LE(c["within_5cm"].get<double>(), c["within_10cm"].get<double>());
  EXPECT_LE(c["within_10cm"].get<double>(), c["within_20cm"].get<double>());
  EXPECT_LT(c["rotation_deg"].get<double>(), 0.5);
  EXPECT_EQ(c["test_kind"], "DSM raster");
  EXPECT_TRUE(std::filesystem::exists(dir / "h.png"));

  // Bad input: exit 1, a message naming the file, and nothing written.
  const auto empty = dir / "bad";
  std::filesystem::create_directory(empty);
  const CliRun laz = calib({"dsm-from-points", "--points", test::shared_data("dsm/autzen/autzen_trim.laz").string(), "-o",
                            (empty / "x.tif").string()}, dir);
  EXPECT_EQ(laz.rc, 1);
  EXPECT_NE(laz.out.find("LAZ"), std::string::npos) << laz.out;
  const CliRun crs = calib({"compare-surfaces", "--reference", las, "--test", test::shared_data("dsm/autzen/warsaw_small.las").string(),
                            "--srs-test", "EPSG:2180", "--changes", (empty / "c.tif").string()}, dir);
  EXPECT_EQ(crs.rc, 1);
  EXPECT_NE(crs.out.find("one CRS"), std::string::npos) << crs.out;
  int files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(empty)) ++files;
  EXPECT_EQ(files, 0);
}

}  // namespace
}  // namespace livemap::calib
