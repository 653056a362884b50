// hub/scene: the terrain pyramid's geometry and values, the shaded relief's tiles, the lon/lat
// affine, and the /api/v1/scene routes, on synthetic grids and on the real Athens DSM.
#include "hub/scene/scene.hpp"
#include "hub/scene/streets.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "hub/api/api.hpp"
#include "hub/http/http.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub {
namespace {

const std::filesystem::path kAthens = test::shared_dir() / "data/dsm/athens/DSM.tif";

config::SiteConfig athens_site() {
  return config::SiteConfig{.name = "athens", .crs_epsg = 2100, .origin_in_crs = {477000, 4206050, 100}};
}

// z = 0.1·x + 0.2·y + 5 on a w × h grid at `step` m from (x0, y0), north-up; optional holes.
geo::Dsm plane(int w, int h, double step, bool holes = false) {
  std::vector<float> z;
  const double x0 = -50, y_north = 40;
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const double x = x0 + i * step, y = y_north - j * step;
      z.push_back(holes && i == w / 2 && j == h / 2 ? std::nanf("") : static_cast<float>(0.1 * x + 0.2 * y + 5));
    }
  }
  return *geo::Dsm::from_grid(w, h, x0, y_north, step, -step, std::move(z));
}

std::vector<float> floats(const std::string& bytes) {
  std::vector<float> v(bytes.size() / sizeof(float));
  std::memcpy(v.data(), bytes.data(), bytes.size());
  return v;
}

TEST(TerrainPyramid, LevelsReachTheDsmSpacingAndTilesShareTheirEdges) {
  const geo::Dsm dsm = plane(201, 121, 0.5);  // 100 m × 60 m at 0.5 m
  auto p = TerrainPyramid::build(dsm, 17);
  ASSERT_TRUE(p) << p.error().message;
  EXPECT_DOUBLE_EQ(p->side(), 100.0);
  // 100 m / 16 = 6.25 m at level 0; halving to ≤ 0.5 m needs level 4 (0.39 m).
  ASSERT_EQ(p->levels(), 5);
  EXPECT_LE(p->spacing(p->levels() - 1), 0.5);
  EXPECT_GT(p->spacing(p->levels() - 2), 0.5);
  for (int level = 0; level < p->levels(); ++level) {
    const int n = p->tiles_per_side(level);
    auto a = p->tile(level, 0, 0), right = p->tile(level, std::min(1, n - 1), 0), below = p->tile(level, 0, std::min(1, n - 1));
    ASSERT_TRUE(a && right && below);
    ASSERT_EQ(a->size(), 17u * 17u * sizeof(float));
    if (n == 1) continue;
    const auto fa = floats(*a), fr = floats(*right), fb = floats(*below);
    for (int k = 0; k < 17; ++k) {
      EXPECT_EQ(std::memcmp(&fa[k * 17 + 16], &fr[k * 17], sizeof(float)), 0) << "level " << level << " row " << k;
      EXPECT_EQ(std::memcmp(&fa[16 * 17 + k], &fb[k], sizeof(float)), 0) << "level " << level << " col " << k;
    }
  }
  EXPECT_FALSE(p->tile(p->levels(), 0, 0));
  EXPECT_FALSE(p->tile(0, 1, 0));
  EXPECT_FALSE(p->tile(2, 0, -1));
}

TEST(TerrainPyramid, HeightsFollowTheSurfaceAtEveryLevelAndAreNanOffIt) {
  const geo::Dsm dsm = plane(201, 121, 0.5, /*holes=*/true);
  auto p = TerrainPyramid::build(dsm, 17);
  ASSERT_TRUE(p);
  for (int level = 0; level < p->levels(); ++level) {
    const double d = p->spacing(level);
    const int n = p->tiles_per_side(level) * 16 + 1;
    int checked = 0;
    for (int row = 0; row < n; row += 3) {
      for (int col = 0; col < n; col += 3) {
        const double x = p->x_min() + col * d, y = p->y_max() - row * d;
        const float z = p->at(level, col, row);
        if (y < -20 - d - 1e-9) {  // south of the DSM (60 m tall in a 100 m square), past the smoothing
          EXPECT_TRUE(std::isnan(z)) << "level " << level << " (" << x << ", " << y << ")";
          continue;
        }
        if (std::isnan(z)) continue;  // beside the hole, or at the edge of the data
        // A plane survives smoothing wherever the filter saw data on both sides.
        EXPECT_NEAR(z, 0.1 * x + 0.2 * y + 5, level == p->levels() - 1 ? 1e-3 : 0.05 + 0.2 * d) << "level " << level;
        ++checked;
      }
    }
    EXPECT_GT(checked, 10) << "level " << level;
  }
}

TEST(TerrainPyramid, RefusesAnEvenSampleCount) {
  auto even = TerrainPyramid::build(plane(20, 20, 1), 16);
  ASSERT_FALSE(even);
  EXPECT_NE(even.error().message.find("odd number"), std::string::npos);
  EXPECT_TRUE(TerrainPyramid::build(plane(20, 20, 1), 17));
}

class AthensScene : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(kAthens)) GTEST_SKIP() << kAthens << " missing";
    auto proj = geometry::SiteProjection::create(site_);
    ASSERT_TRUE(proj);
    projection_.emplace(std::move(*proj));
    auto s = Scene::create(config::SceneConfig{.dsm = kAthens, .tile_samples = 65}, site_, *projection_, {-100, -100, 100, 100});
    ASSERT_TRUE(s) << s.error().message;
    scene_ = std::move(*s);
  }
  config::SiteConfig site_ = athens_site();
  std::optional<geometry::SiteProjection> projection_;
  std::unique_ptr<Scene> scene_;
};

TEST_F(AthensScene, DescribesTheDsmAndItsPyramid) {
  const auto& m = scene_->meta();
  EXPECT_TRUE(m.at("available").get<bool>());
  // 400 × 400 nodes at 1 m: 399 m; level 3 is 0.78 m.
  EXPECT_EQ(m.at("terrain").at("levels").get<int>(), 4);
  EXPECT_EQ(m.at("terrain").at("samples").get<int>(), 65);
  const auto e = m.at("dsm").at("extent_site");
  EXPECT_NEAR(e[0].get<double>(), -199.5, 1e-6);
  EXPECT_NEAR(e[3].get<double>(), 199.5, 1e-6);
  // Heights in the site frame: the DSM's 109-174 m minus the origin's 100 m.
  EXPECT_NEAR(m.at("dsm").at("z_min").get<double>(), 8.96, 0.05);
  EXPECT_NEAR(m.at("dsm").at("z_max").get<double>(), 74.42, 0.05);
  EXPECT_LT(m.at("lonlat_to_site").at("max_error_m").get<double>(), 0.05);
  const auto b = m.at("relief").at("bounds_lonlat");
  // WGS84 (PROJ applies GGRS87's datum shift, ~150 m here, which gdalinfo's GGRS87 degrees omit).
  EXPECT_NEAR(b[0].get<double>(), 23.7374, 2e-4);
  EXPECT_NEAR(b[3].get<double>(), 38.0062, 2e-4);
  EXPECT_GE(m.at("relief").at("max_native_zoom").get<int>(), 18);
}

TEST_F(AthensScene, TheAffineMapsLonLatOntoTheSiteFrame) {
  const auto mat = scene_->meta().at("lonlat_to_site").at("matrix");
  for (const Eigen::Vector2d& site : {Eigen::Vector2d(-150, 120), Eigen::Vector2d(30, -170), Eigen::Vector2d(0, 0)}) {
    auto ll = projection_->to_lonlat(site);
    ASSERT_TRUE(ll);
    const double x = mat[0][0].get<double>() * ll->x() + mat[0][1].get<double>() * ll->y() + mat[0][2].get<double>();
    const double y = mat[1][0].get<double>() * ll->x() + mat[1][1].get<double>() * ll->y() + mat[1][2].get<double>();
    EXPECT_NEAR(x, site.x(), 0.05);
    EXPECT_NEAR(y, site.y(), 0.05);
  }
}

// Web Mercator tile of a lon/lat at zoom z.
std::pair<int, int> tile_of(double lon, double lat, int z) {
  const double n = std::ldexp(1.0, z), r = lat * M_PI / 180;
  return {static_cast<int>((lon + 180) / 360 * n), static_cast<int>((1 - std::asinh(std::tan(r)) / M_PI) / 2 * n)};
}

TEST_F(AthensScene, ReliefTilesAreShadedPngsCachedOnceAndEmptyOffTheDsm) {
  const auto b = scene_->meta().at("relief").at("bounds_lonlat");
  const double lon = (b[0].get<double>() + b[2].get<double>()) / 2, lat = (b[1].get<double>() + b[3].get<double>()) / 2;
  auto [x, y] = tile_of(lon, lat, 18);  // the DSM's centre
  auto t = scene_->relief_tile(18, x, y);
  ASSERT_TRUE(t) << t.error().message;
  ASSERT_TRUE(*t);
  const std::string& png = ***t;
  cv::Mat img = cv::imdecode(cv::Mat(1, static_cast<int>(png.size()), CV_8U, const_cast<char*>(png.data())), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(img.type(), CV_8UC4);
  ASSERT_EQ(img.rows, 256);
  std::vector<cv::Mat> ch;
  cv::split(img, ch);
  EXPECT_GT(cv::countNonZero(ch[3]), 256 * 256 * 9 / 10);  // opaque where the DSM is
  double lo = 0, hi = 0;
  cv::minMaxLoc(ch[1], &lo, &hi, nullptr, nullptr, ch[3]);
  EXPECT_GT(hi - lo, 60) << "a city's relief is not flat";
  EXPECT_EQ(scene_->relief_cached(), 1u);
  auto again = scene_->relief_tile(18, x, y);
  ASSERT_TRUE(again && *again);
  EXPECT_EQ(again->value().get(), t->value().get()) << "served from the cache";
  auto [fx, fy] = tile_of(23.80, 38.05, 18);  // a few km away
  auto off = scene_->relief_tile(18, fx, fy);
  ASSERT_TRUE(off);
  EXPECT_FALSE(*off);
  EXPECT_FALSE(scene_->relief_tile(23, 0, 0));
  EXPECT_FALSE(scene_->relief_tile(3, 8, 0));
}

TEST_F(AthensScene, RoutesServeTilesAndNameWhatIsWrong) {
  http::Router router;
  add_scene_routes(router, scene_.get());
  auto get = [&router](const std::string& path) {
    http::Request r{.method = "GET", .target = path, .path = path};
    return router.dispatch(r);
  };
  EXPECT_EQ(get("/api/v1/scene").status, 200);
  const auto tile = get("/api/v1/scene/terrain/3/7/0");
  ASSERT_EQ(tile.status, 200);
  EXPECT_EQ(tile.content_type, "application/octet-stream");
  EXPECT_EQ(tile.body.size(), 65u * 65u * 4u);
  const auto f = floats(tile.body);
  // North-east corner tile: heights of central Athens above the origin (10-75 m).
  EXPECT_GT(f[0], 5);
  EXPECT_LT(f[0], 80);
  const auto past = get("/api/v1/scene/terrain/4/0/0");
  EXPECT_EQ(past.status, 404);
  EXPECT_NE(past.body.find("finest"), std::string::npos);
  EXPECT_EQ(get("/api/v1/scene/terrain/1/2/0").status, 404);
  EXPECT_EQ(get("/api/v1/scene/terrain/x/0/0").status, 400);
  EXPECT_EQ(get("/api/v1/scene/terrain/1/-1/0").status, 400);
  const auto b = scene_->meta().at("relief").at("bounds_lonlat");
  auto [x, y] = tile_of((b[0].get<double>() + b[2].get<double>()) / 2, (b[1].get<double>() + b[3].get<double>()) / 2, 17);
  const auto relief = get("/api/v1/scene/relief/17/" + std::to_string(x) + "/" + std::to_string(y) + ".png");
  ASSERT_EQ(relief.status, 200);
  EXPECT_EQ(relief.content_type, "image/png");
  ASSERT_TRUE(relief.shared_body);
  EXPECT_EQ(relief.shared_body->substr(1, 3), "PNG");
  EXPECT_EQ(get("/api/v1/scene/relief/17/" + std::to_string(x) + "/" + std::to_string(y)).status, 400);
  EXPECT_EQ(get("/api/v1/scene/relief/17/0/0.png").status, 404);
  EXPECT_EQ(get("/api/v1/scene/relief/40/0/0.png").status, 400);
}

TEST(Scene, WithoutADsmTheGroundIsAPlaneOverTheGivenExtent) {
  const config::SiteConfig site{.name = "pets", .crs_epsg = 27700, .origin_in_crs = {473600, 171600, 60}};
  auto proj = geometry::SiteProjection::create(site);
  ASSERT_TRUE(proj);
  auto s = Scene::create(config::SceneConfig{}, site, *proj, {-80, -60, 120, 90});
  ASSERT_TRUE(s) << s.error().message;
  const auto& m = (*s)->meta();
  EXPECT_FALSE(m.at("available").get<bool>());
  EXPECT_EQ(m.at("extent_site")[2].get<double>(), 120);
  EXPECT_LT(m.at("lonlat_to_site").at("max_error_m").get<double>(), 0.05);
  EXPECT_FALSE((*s)->pyramid());
  http::Router router;
  add_scene_routes(router, s->get());
  http::Request r{.method = "GET", .target = "/api/v1/scene/terrain/0/0/0", .path = "/api/v1/scene/terrain/0/0/0"};
  const auto res = router.dispatch(r);
  EXPECT_EQ(res.status, 404);
  EXPECT_NE(res.body.find("scene.dsm"), std::string::npos);
}

TEST(Scene, ACorruptDsmIsRefusedByName) {
  const auto bad = std::filesystem::temp_directory_path() / "livemap-scene-corrupt.tif";
  {
    std::ofstream(bad) << "II*\0 not a tiff at all";
  }
  const config::SiteConfig site = athens_site();
  auto proj = geometry::SiteProjection::create(site);
  ASSERT_TRUE(proj);
  auto s = Scene::create(config::SceneConfig{.dsm = bad}, site, *proj, {-1, -1, 1, 1});
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("scene.dsm"), std::string::npos) << s.error().message;
  std::filesystem::remove(bad);
}

}  // namespace
}  // namespace livemap::hub

namespace livemap::hub {
namespace {

// A 200 m square at 1 m: 10 m high blocks between four streets each way, 10 m wide, centred on
// x, y = 25, 75, 125, 175 (site frame, the raster's north-west node at (0, 199)).
std::pair<geo::Dsm, geo::Dsm> street_grid() {
  std::vector<float> dsm, dem;
  auto street = [](double v) { return std::fmod(v, 50.0) >= 20 && std::fmod(v, 50.0) < 30; };
  for (int j = 0; j < 200; ++j) {
    for (int i = 0; i < 200; ++i) {
      const double x = i, y = 199 - j;
      dem.push_back(2.0f);
      dsm.push_back(street(x) || street(y) ? 2.3f : 12.0f);
    }
  }
  return {*geo::Dsm::from_grid(200, 200, 0, 199, 1, -1, dsm), *geo::Dsm::from_grid(200, 200, 0, 199, 1, -1, dem)};
}

TEST(Streets, AGridOfStreetsBetweenBlocksBecomesItsCentreLinesAndCrossings) {
  auto [dsm, dem] = street_grid();
  auto g = streets_from_surface(dsm, dem);
  ASSERT_TRUE(g) << g.error().message;
  // Four lines each way: 16 crossings, 3 streets between crossings and 2 to the edge per line.
  EXPECT_EQ(g->streets.size(), 40u);
  std::vector<int> degree(g->nodes.size(), 0);
  for (const Street& s : g->streets) {
    ++degree[static_cast<std::size_t>(s.from)];
    ++degree[static_cast<std::size_t>(s.to)];
    EXPECT_NEAR(s.width_m, 10, 2);
    // Every street runs along a street's centre line.
    for (const auto& p : s.line) {
      const double dx = std::fabs(std::fmod(p.x(), 50.0) - 24.5), dy = std::fabs(std::fmod(p.y(), 50.0) - 24.5);
      EXPECT_LT(std::min(dx, dy), 1.6) << p.transpose();
    }
  }
  int crossings = 0, edge_ends = 0;
  for (std::size_t n = 0; n < g->nodes.size(); ++n) {
    if (degree[n] == 4) {
      ++crossings;
      const auto& p = g->nodes[n];
      EXPECT_NEAR(std::fmod(p.x(), 50.0), 24.5, 2) << p.transpose();
      EXPECT_NEAR(std::fmod(p.y(), 50.0), 24.5, 2) << p.transpose();
    }
    if (g->node_at_edge[n]) ++edge_ends;
  }
  EXPECT_EQ(crossings, 16);
  EXPECT_EQ(edge_ends, 16);
}

TEST(Streets, ACourtyardAndANarrowGapAreNotStreets) {
  auto [dsm, dem] = street_grid();
  std::vector<float> z;
  for (int j = 0; j < 200; ++j) {
    for (int i = 0; i < 200; ++i) {
      float v = dsm.node(i, j);
      // A 12 m courtyard inside the block at x 30-70, y 130-170, and a 2 m gap through a block.
      if (i >= 44 && i < 56 && 199 - j >= 144 && 199 - j < 156) v = 2.1f;
      if (i >= 100 && i < 102 && 199 - j >= 30 && 199 - j < 70) v = 2.1f;
      z.push_back(v);
    }
  }
  auto with = geo::Dsm::from_grid(200, 200, 0, 199, 1, -1, z);
  auto g = streets_from_surface(*with, dem);
  ASSERT_TRUE(g);
  EXPECT_EQ(g->streets.size(), 40u);
}

TEST(Streets, RastersOnDifferentGridsAreRefused) {
  auto [dsm, dem] = street_grid();
  auto other = geo::Dsm::from_grid(100, 100, 0, 99, 1, -1, std::vector<float>(100 * 100, 2.0f));
  auto g = streets_from_surface(dsm, *other);
  ASSERT_FALSE(g);
  EXPECT_NE(g.error().message.find("same grid"), std::string::npos);
}

}  // namespace
}  // namespace livemap::hub
