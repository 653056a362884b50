#include <cmath>
#include <fstream>
#include <random>

#include <GeographicLib/Geodesic.hpp>
#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>

#include "common/config/livemap_config.hpp"
#include "common/geometry/dsm.hpp"
#include "edge/calib/calib.hpp"
#include "edge/calib/camera_yaml.hpp"
#include "tests/support/support.hpp"
#include "tests/support/tsai_reference.hpp"

namespace livemap::calib {
namespace {

geo::CameraModel pets_camera() {
  auto c = import_tsai_xml(test::shared_data("video/pets2009-s2l1/View_001.xml"));
  if (!c) throw std::runtime_error(c.error().message);
  return *c;
}

std::vector<Gcp> gcps_from(const geo::CameraModel& cam, const std::vector<Eigen::Vector3d>& pts, double noise_px, std::mt19937& rng) {
  std::normal_distribution<double> n(0, noise_px);
  std::vector<Gcp> out;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto uv = *cam.project(pts[i]);
    out.push_back({"g" + std::to_string(i + 1), uv + Eigen::Vector2d(n(rng), n(rng)), pts[i]});
  }
  return out;
}

// Five well-spread surveyed points on the PETS ground plane and on a kerb/wall.
const std::vector<Eigen::Vector3d> kFivePoints = {{-5, 2, 0}, {12, -6, 0}, {18, 14, 0.15}, {2, 20, 0}, {8, 5, 2.0}};

// Well spread: ground points seen near the image's four corners and centre, one of them a
// 3 m mark on a pole (a survey of a real site picks such points).
std::vector<Eigen::Vector3d> spread_points(const geo::CameraModel& cam) {
  std::vector<Eigen::Vector3d> pts;
  const double w = cam.width(), h = cam.height();
  const Eigen::Vector2d px[5] = {{0.1 * w, 0.45 * h}, {0.9 * w, 0.45 * h}, {0.1 * w, 0.9 * h}, {0.9 * w, 0.9 * h}, {0.5 * w, 0.65 * h}};
  for (int i = 0; i < 5; ++i) {
    const geo::Ray r = cam.ray_through(px[i]);
    Eigen::Vector3d p = r.at(-r.origin.z() / r.direction.z());
    if (i == 4) p.z() += 3.0;
    pts.push_back(p);
  }
  return pts;
}

TEST(ReadGcps, ParsesAndRefusesBadRows) {
  test::TempDir dir;
  test::write_file(dir / "ok.csv", "name,u,v,x,y,z\n# a comment\nA, 10, 20, 1, 2, 3\nB,11,21,4,5,6\n");
  auto ok = read_gcps(dir / "ok.csv");
  ASSERT_TRUE(ok) << ok.error().message;
  ASSERT_EQ(ok->size(), 2u);
  EXPECT_EQ((*ok)[0].name, "A");
  EXPECT_DOUBLE_EQ((*ok)[1].point.z(), 6);
  test::write_file(dir / "short.csv", "A,1,2,3\n");
  auto s = read_gcps(dir / "short.csv");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("short.csv:1: expected 6 columns"), std::string::npos) << s.error().message;
  test::write_file(dir / "nan.csv", "A,1,2,3,4,5\nB,1,two,3,4,5\n");
  auto n = read_gcps(dir / "nan.csv");
  ASSERT_FALSE(n);
  EXPECT_NE(n.error().message.find("nan.csv:2: point \"B\": \"two\" is not a number"), std::string::npos) << n.error().message;
}

TEST(CheckGcps, TableOfBadSets) {
  const Gcp a{"a", {1, 1}, {0, 0, 0}}, b{"b", {2, 2}, {1, 0, 0}}, c{"c", {3, 3}, {0, 1, 0}}, d{"d", {4, 4}, {1, 1, 0}};
  struct Case {
    const char* why;
    std::vector<Gcp> gcps;
    const char* expect;
  };
  const Case cases[] = {
      {"three points", {a, b, c}, "3 ground control points given; at least 4"},
      {"a duplicate name", {a, b, c, Gcp{"a", {5, 5}, {2, 2, 0}}}, "name \"a\" appears twice"},
      {"collinear", {a, b, Gcp{"c", {3, 3}, {2, 0, 0}}, Gcp{"d", {4, 4}, {3, 0, 0}}}, "collinear"},
      {"NaN", {a, b, c, Gcp{"d", {std::nan(""), 4}, {1, 1, 0}}}, "\"d\" has a non-finite number"},
  };
  for (const auto& k : cases) {
    auto st = check_gcps(k.gcps, 4);
    ASSERT_FALSE(st) << k.why;
    EXPECT_NE(st.error().message.find(k.expect), std::string::npos) << k.why << ": " << st.error().message;
  }
  EXPECT_TRUE(check_gcps({a, b, c, d}, 4));
}

TEST(Extrinsics, FivePointsWithOnePixelNoiseGiveTheCentreWithin10cm) {
  const geo::CameraModel truth = pets_camera();
  std::mt19937 rng(1);
  double worst = 0;
  std::vector<double> errors;
  for (int trial = 0; trial < 200; ++trial) {
    const auto g = gcps_from(truth, spread_points(truth), 1.0, rng);
    auto r = solve_extrinsics(g, truth.intrinsics(), truth.distortion(), AxisOrder::kEnu);
    ASSERT_TRUE(r) << r.error().message;
    const double e = (r->camera_centre_input_axes - truth.centre_in_site()).norm();
    errors.push_back(e);
    worst = std::max(worst, e);
    EXPECT_LT(r->rms_px, 3.0);
  }
  std::sort(errors.begin(), errors.end());
  std::printf("camera centre error over 200 trials (σ = 1 px): median %.3f m, 95%% %.3f m, worst %.3f m\n",
              errors[100], errors[190], worst);
  EXPECT_LT(errors[190], 0.10) << "95% of fits within 10 cm";
  // Exact pixels give the exact pose.
  const auto exact = gcps_from(truth, kFivePoints, 0.0, rng);
  auto r = solve_extrinsics(exact, truth.intrinsics(), truth.distortion(), AxisOrder::kEnu);
  ASSERT_TRUE(r);
  EXPECT_LT((r->camera_centre_input_axes - truth.centre_in_site()).norm(), 1e-6);
  EXPECT_LT(r->rms_px, 1e-6);
}

TEST(Extrinsics, NorthEastSurveysAreReadWithAxesNeuAndCaughtWithout) {
  const geo::CameraModel truth = pets_camera();
  std::mt19937 rng(2);
  auto g = gcps_from(truth, kFivePoints, 0.3, rng);
  auto enu = solve_extrinsics(g, truth.intrinsics(), truth.distortion(), AxisOrder::kEnu);
  ASSERT_TRUE(enu) << enu.error().message;
  // 0.3 px on five points: centimetres, with the last digits up to the platform's OpenCV and libm.
  EXPECT_LT((enu->camera_centre_input_axes - truth.centre_in_site()).norm(), 0.15);
  for (auto& p : g) p.point = {p.point.y(), p.point.x(), p.point.z()};  // the survey's x is north
  auto neu = solve_extrinsics(g, truth.intrinsics(), truth.distortion(), AxisOrder::kNeu);
  ASSERT_TRUE(neu) << neu.error().message;
  const Eigen::Vector3d c = enu->camera_centre_input_axes;
  EXPECT_LT((neu->camera_centre_input_axes - Eigen::Vector3d(c.y(), c.x(), c.z())).norm(), 1e-9)
      << "the same fit, its centre reported in the input's axis order";
  auto wrong = solve_extrinsics(g, truth.intrinsics(), truth.distortion(), AxisOrder::kEnu);
  ASSERT_FALSE(wrong);
  EXPECT_NE(wrong.error().message.find("fit only mirrored"), std::string::npos) << wrong.error().message;
  EXPECT_NE(wrong.error().message.find("--axes neu"), std::string::npos);
}

TEST(Extrinsics, PointsBehindTheCameraAreRefused) {
  const geo::CameraModel truth = pets_camera();
  std::mt19937 rng(3);
  auto g = gcps_from(truth, kFivePoints, 0.0, rng);
  // A sixth point surveyed behind the camera cannot be seen; its pixel is made up.
  const Eigen::Vector3d behind = truth.centre_in_site() - 10.0 * truth.cam_from_site().rotation.row(2).transpose();
  g.push_back({"behind", {400, 300}, behind});
  auto r = solve_extrinsics(g, truth.intrinsics(), truth.distortion(), AxisOrder::kEnu);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("behind"), std::string::npos) << r.error().message;
}

TEST(Homography, RecoversAPlaneAndNamesTheOutlier) {
  const geo::CameraModel cam = pets_camera();
  std::mt19937 rng(4);
  std::vector<Eigen::Vector3d> ground;
  for (int i = 0; i < 12; ++i) ground.emplace_back(-5.0 + 2.0 * i, (i % 4) * 6.0 - 3, 0);
  // No lens distortion for a homography: use the undistorted pixels.
  auto g = gcps_from(cam, ground, 0.5, rng);
  for (auto& p : g) p.pixel = cam.undistort_pixel(p.pixel);
  g[5].pixel += Eigen::Vector2d(40, -25);  // a mis-clicked point
  auto r = solve_homography(g, 3.0);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_EQ(r->outliers, std::vector<std::string>{"g6"});
  EXPECT_EQ(r->inliers, 11);
  EXPECT_LT(r->rms_px, 1.5);
  const Eigen::Vector3d back = r->ground_from_image * Eigen::Vector3d(g[0].pixel.x(), g[0].pixel.y(), 1);
  EXPECT_LT((back.head<2>() / back.z() - ground[0].head<2>()).norm(), 0.1);
  std::vector<Gcp> line;
  for (int i = 0; i < 5; ++i) line.push_back({"l" + std::to_string(i), {100.0 + i, 50.0 + 3 * i}, {1.0 * i, 2.0 * i, 0}});
  auto bad = solve_homography(line);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("collinear"), std::string::npos);
}

TEST(Intrinsics, ChessboardsFromOpencvDocMatchTheirPublishedCalibration) {
  const std::filesystem::path src = "/usr/share/doc/opencv-doc/examples/data";
  test::TempDir dir;
  for (const auto& e : std::filesystem::directory_iterator(src)) {
    const std::string n = e.path().filename().string();
    if (n.rfind("left", 0) == 0 && n.size() == 10 && n.substr(6) == ".jpg") std::filesystem::copy_file(e.path(), dir / n);
  }
  test::write_file(dir / "not-an-image.jpg", "text");
  auto r = calibrate_intrinsics(dir.path(), 9, 6, 25.0);
  ASSERT_TRUE(r) << r.error().message;
  // left_intrinsics.yml, shipped beside the images (fixed aspect ratio, 13 views).
  cv::FileStorage ref((src / "left_intrinsics.yml").string(), cv::FileStorage::READ);
  cv::Mat K;
  ref["camera_matrix"] >> K;
  std::printf("fx %.2f fy %.2f cx %.2f cy %.2f rms %.3f px (reference fx=fy %.2f cx %.2f cy %.2f); dropped %zu\n", r->k.fx, r->k.fy,
              r->k.cx, r->k.cy, r->rms_px, K.at<double>(0, 0), K.at<double>(0, 2), K.at<double>(1, 2), r->dropped.size());
  EXPECT_EQ(r->width, 640);
  EXPECT_EQ(r->height, 480);
  EXPECT_NEAR(r->k.fx, K.at<double>(0, 0), 0.01 * K.at<double>(0, 0));
  EXPECT_NEAR(r->k.fy, K.at<double>(1, 1), 0.01 * K.at<double>(1, 1));
  EXPECT_NEAR(r->k.cx, K.at<double>(0, 2), 3.0);
  EXPECT_NEAR(r->k.cy, K.at<double>(1, 2), 3.0);
  EXPECT_LT(r->rms_px, 0.3);
  bool unreadable_named = false;
  for (const auto& d : r->dropped) unreadable_named |= d.find("not-an-image.jpg (unreadable)") != std::string::npos;
  EXPECT_TRUE(unreadable_named);
  EXPECT_FALSE(calibrate_intrinsics(dir.path(), 9, 6, 0));
  auto wrong_board = calibrate_intrinsics(dir.path(), 12, 12, 25);
  ASSERT_FALSE(wrong_board);
  EXPECT_NE(wrong_board.error().message.find("a board was found in 0 images"), std::string::npos);
}

TEST(Importers, TsaiReproducesThePetsProjections) {
  const geo::CameraModel cam = pets_camera();
  double worst = 0;
  int n = 0;
  for (double x = -20; x <= 30; x += 2.5) {
    for (double y = -20; y <= 30; y += 2.5) {
      for (double z : {0.0, 1.8}) {
        const Eigen::Vector3d p(x, y, z);
        const Eigen::Vector2d ref = test::tsai_project(test::kPetsView001, p);
        if (ref.x() < 0 || ref.y() < 0 || ref.x() > 768 || ref.y() > 576) continue;
        worst = std::max(worst, (*cam.project(p) - ref).norm());
        ++n;
      }
    }
  }
  EXPECT_GT(n, 60);
  EXPECT_LT(worst, 0.1) << "pixels";
  // The example config was transcribed by hand with the same conversion.
  auto cfg = config::load_camera(test::source_dir() / "config/cameras/pets-view001.yaml");
  ASSERT_TRUE(cfg);
  EXPECT_NEAR(cfg->intrinsics.fx, cam.intrinsics().fx, 1e-6);
  EXPECT_NEAR(cfg->distortion.k2, cam.distortion().k2, 1e-9);
  test::TempDir dir;
  test::write_file(dir / "bad.xml", "<Camera><Geometry width=\"768\"/></Camera>");
  auto bad = import_tsai_xml(dir / "bad.xml");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("missing Geometry.height"), std::string::npos) << bad.error().message;
}

TEST(Importers, AnOpencvMatrixClaimingAHugeSizeIsRefusedBeforeItIsAllocated) {
  // Before, OpenCV's reader allocated what rows x cols claimed (48 GB here; found by fuzz_calib).
  test::TempDir dir;
  test::write_file(dir / "huge.xml", "<?xml version=\"1.0\"?>\n<opencv_storage>\n<camera_matrix type_id=\"opencv-matrix\">\n"
                                     "  <rows>100000</rows><cols>80000</cols><dt>d</dt><data>1 2 3</data></camera_matrix>\n"
                                     "</opencv_storage>\n");
  auto r = import_opencv_xml(dir / "huge.xml", dir / "huge.xml", 1920, 1080, 0.01);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("camera_matrix claims 100000 x 80000 values"), std::string::npos) << r.error().message;
}

TEST(Importers, OpencvXmlReproducesCvProjectPoints) {
  const auto base = test::shared_data("calib-opentraj/Wildtrack/calibrations");
  for (const std::string cam_name : {"CVLab1", "CVLab3", "IDIAP2"}) {
    const auto intr = base / "intrinsic_original" / ("intr_" + cam_name + ".xml");
    const auto extr = base / "extrinsic" / ("extr_" + cam_name + ".xml");
    auto cam = import_opencv_xml(intr, extr, 1920, 1080, 0.01);
    ASSERT_TRUE(cam) << cam.error().message;
    cv::FileStorage fi(intr.string(), cv::FileStorage::READ), fe(extr.string(), cv::FileStorage::READ);
    cv::Mat K, D;
    std::vector<double> rvec, tvec;
    fi["camera_matrix"] >> K;
    fi["distortion_coefficients"] >> D;
    fe["rvec"] >> rvec;
    fe["tvec"] >> tvec;
    // Points on the Wildtrack ground (cm), projected by OpenCV from the raw files.
    std::vector<cv::Point3d> world_cm;
    for (int i = 0; i < 20; ++i) {
      for (int j = 0; j < 20; ++j) world_cm.emplace_back(-300 + 60.0 * i, -90 + 60.0 * j, 0);
    }
    std::vector<cv::Point2d> ref;
    cv::projectPoints(world_cm, rvec, tvec, K, D, ref);
    double worst = 0;
    int n = 0;
    for (std::size_t i = 0; i < world_cm.size(); ++i) {
      const Eigen::Vector3d p_m(world_cm[i].x / 100, world_cm[i].y / 100, 0);
      const auto uv = cam->project(p_m);
      if (!uv || ref[i].x < 0 || ref[i].y < 0 || ref[i].x > 1920 || ref[i].y > 1080) continue;
      worst = std::max(worst, (*uv - Eigen::Vector2d(ref[i].x, ref[i].y)).norm());
      ++n;
    }
    EXPECT_GT(n, 20) << cam_name;
    EXPECT_LT(worst, 1e-6) << cam_name << ": pixels against cv::projectPoints";
  }
}

TEST(Importers, EthHomographyMapsTheVideoOntoTheAnnotatedGround) {
  auto h = import_homography_txt(test::shared_data("calib-opentraj/ETH-seq_eth/H.txt"));
  ASSERT_TRUE(h) << h.error().message;
  EXPECT_NEAR((*h)(0, 0), 2.81287e-02, 1e-9);
  // obsmat positions were made from image positions with H: mapped back they land in the 640x480 frame.
  std::ifstream obs(test::shared_data("calib-opentraj/ETH-seq_eth/obsmat.txt"));
  const Eigen::Matrix3d image_from_world = h->inverse();
  double frame, id, x, z, y, vx, vz, vy;
  int n = 0, inside = 0;
  while (obs >> frame >> id >> x >> z >> y >> vx >> vz >> vy && n < 2000) {
    const Eigen::Vector3d uv = image_from_world * Eigen::Vector3d(x, y, 1);
    const double u = uv.x() / uv.z(), v = uv.y() / uv.z();
    inside += (u > -20 && u < 660 && v > -20 && v < 500) ? 1 : 0;
    ++n;
  }
  EXPECT_GT(n, 1000);
  EXPECT_GT(inside, 0.98 * n) << "ETH's H maps image to world; the inverse brings every annotation into the frame";
  test::TempDir dir;
  test::write_file(dir / "h8.txt", "1 0 0 0 1 0 0 0");
  EXPECT_FALSE(import_homography_txt(dir / "h8.txt"));
  test::write_file(dir / "singular.txt", "1 2 3 2 4 6 0 0 1");
  EXPECT_FALSE(import_homography_txt(dir / "singular.txt"));
}

TEST(Importers, SeattleLatLonBecomeUtmPointsAtTheRightDistances) {
  auto g = import_latlon_gcps(test::shared_data("calib-seattle/points.json"), "1", 32610);
  ASSERT_TRUE(g) << g.error().message;
  ASSERT_EQ(g->size(), 8u);
  EXPECT_NEAR((*g)[0].point.x(), 550009.7, 1.0) << "UTM 10N easting of 2nd Ave & Marion St";
  EXPECT_NEAR((*g)[0].point.y(), 5272559.6, 1.0);
  // Planar distances agree with geodesic ones (GeographicLib) to the UTM scale factor.
  const auto& geod = GeographicLib::Geodesic::WGS84();
  const double lat1 = 47.60451460509246, lon1 = -122.33465669797755, lat7 = 47.60575971763516, lon7 = -122.33579261347401;
  double s = 0;
  geod.Inverse(lat1, lon1, lat7, lon7, s);
  const double planar = ((*g)[0].point - (*g)[6].point).norm();
  EXPECT_NEAR(planar / s, 1.0, 0.001) << "planar " << planar << " m, geodesic " << s << " m";
  EXPECT_FALSE(import_latlon_gcps(test::shared_data("calib-seattle/points.json"), "99", 32610));
  EXPECT_FALSE(latlon_to_crs({{47.6, -122.3}}, 999999));
  EXPECT_FALSE(latlon_to_crs({{147.6, -122.3}}, 32610)) << "latitude beyond 90°";
  // A point that is not a pair of numbers is named (before: an uncaught JSON exception
  // aborted livemap-calib; found by the fuzz_calib harness).
  test::TempDir dir;
  for (const char* bad : {R"({"points": {"1": {"pts": [[47.6]], "2dpts": [[100, 200]]}}})",
                          R"({"points": {"1": {"pts": [[47.6, -122.3]], "2dpts": [["a", 200]]}}})",
                          R"({"points": {"1": {"pts": {"x": 1}, "2dpts": {"y": 2}}}})"}) {
    test::write_file(dir / "bad.json", bad);
    auto r = import_latlon_gcps(dir / "bad.json", "1", 32610);
    ASSERT_FALSE(r) << bad;
    EXPECT_NE(r.error().message.find("bad.json"), std::string::npos) << r.error().message;
  }
}

double raster_value(const std::filesystem::path& tif, double x, double y) {
  GDALAllRegister();
  GDALDataset* ds = static_cast<GDALDataset*>(GDALOpen(tif.c_str(), GA_ReadOnly));
  double gt[6];
  ds->GetGeoTransform(gt);
  const int col = static_cast<int>((x - gt[0]) / gt[1]), row = static_cast<int>((y - gt[3]) / gt[5]);
  float v = 0;
  if (ds->GetRasterBand(1)->RasterIO(GF_Read, col, row, 1, 1, &v, 1, 1, GDT_Float32, 0, 0) != CE_None) v = NAN;
  GDALClose(ds);
  return v;
}

TEST(DsmTile, CropsTheAthensDsmToTheCameraAndKeepsItsValues) {
  const Eigen::Vector3d origin(477000, 4206050, 0);
  auto pose = geo::look_at({0, 0, 160}, {0, 60, 130});
  ASSERT_TRUE(pose);
  const geo::CameraModel cam(1280, 720, {900, 900, 640, 360, 0}, {}, *pose);
  test::TempDir dir;
  auto r = make_dsm_tile(test::shared_data("dsm/athens/DSM.tif"), cam, 2100, origin, dir / "tile.tif", {.max_range_m = 150});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_LT(r->width, 400);
  EXPECT_GT(r->width, 50);
  EXPECT_LE(r->bounds_in_crs[1], origin.y() + 1);
  // Same CRS, aligned grid: cells keep their source values.
  const double x = origin.x() + 3.5, y = origin.y() + 40.5;
  EXPECT_NEAR(raster_value(dir / "tile.tif", x, y), raster_value(test::shared_data("dsm/athens/DSM.tif"), x, y), 1e-3);
}

TEST(DsmTile, ReprojectsGoteborgIntoAnotherCrs) {
  // SWEREF99 12 00 (EPSG:3007) to SWEREF99 TM (EPSG:3006).
  // The DSM's centre, taken into EPSG:3006.
  auto xy = transform_xy({{147720.0 + 117, 6398780.0 - 111.5}}, 3007, 3006);
  ASSERT_TRUE(xy);
  const Eigen::Vector3d origin((*xy)[0].x(), (*xy)[0].y(), 0);
  auto pose = geo::look_at({0, 0, 40}, {30, 30, 0});
  const geo::CameraModel cam(640, 480, {500, 500, 320, 240, 0}, {}, *pose);
  test::TempDir dir;
  auto r = make_dsm_tile(test::shared_data("dsm/goteborg/DSM_KRbig.tif"), cam, 3006, origin, dir / "tile.tif", {.max_range_m = 80});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_GT(r->width, 10);
  auto dsm = geo::Dsm::load(dir / "tile.tif", config::SiteConfig{"g", 3006, {origin.x(), origin.y(), 0}, ""});
  ASSERT_TRUE(dsm) << dsm.error().message;
  EXPECT_EQ(dsm->crs_epsg(), 3006);
  EXPECT_GT(dsm->max_z(), 5.0) << "buildings survive the warp";
  auto missing = make_dsm_tile(dir / "none.tif", cam, 3006, origin, dir / "t2.tif");
  EXPECT_FALSE(missing);
}

TEST(CameraYaml, UpdatesOnlyWhenTheResultValidates) {
  test::TempDir dir;
  std::filesystem::copy_file(test::source_dir() / "config/cameras/pets-view001.yaml", dir / "cam.yaml");
  std::filesystem::copy_file(test::source_dir() / "config/dds/loopback.xml", dir / "loopback.xml");
  std::filesystem::create_directories(dir / "../sites");
  // The copy names ../sites/pets2009.yaml and ../dds/loopback.xml: point them at real files.
  auto text = test::read_file(dir / "cam.yaml");
  text.replace(text.find("../sites/pets2009.yaml"), 22, (test::source_dir() / "config/sites/pets2009.yaml").string());
  text.replace(text.find("../dds/loopback.xml"), 19, (test::source_dir() / "config/dds/loopback.xml").string());
  for (std::size_t at; (at = text.find("../../../shared/data/")) != std::string::npos;) text.replace(at, 21, test::shared_data("").string() + "/");
  test::write_file(dir / "cam.yaml", text);
  const geo::CameraModel cam = pets_camera();
  geo::Rigid3 moved = cam.cam_from_site();
  moved.translation.z() += 1.0;
  ASSERT_TRUE(update_camera_file(dir / "cam.yaml", camera_yaml(geo::CameraModel(768, 576, cam.intrinsics(), cam.distortion(), moved), kPose)));
  auto cfg = config::load_camera(dir / "cam.yaml");
  ASSERT_TRUE(cfg) << cfg.error().message;
  EXPECT_NEAR(cfg->cam_from_site.translation_m[2], 36.469298547, 1e-9);
  EXPECT_EQ(cfg->id, "pets-view001") << "other keys are kept";
  YAML::Node bad;
  bad["intrinsics"]["fx"] = -1;
  auto st = update_camera_file(dir / "cam.yaml", bad);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("nothing written"), std::string::npos);
  EXPECT_TRUE(config::load_camera(dir / "cam.yaml")) << "the file is untouched";
}

}  // namespace
}  // namespace livemap::calib
