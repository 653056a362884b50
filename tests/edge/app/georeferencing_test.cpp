#include <gtest/gtest.h>

#include "common/config/livemap_config.hpp"
#include "edge/app/georeferencing.hpp"
#include "tests/support/athens_camera.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

std::string athens_camera(const std::string& dsm, const std::string& cache) {
  return test::athens_camera_yaml("dsm: " + dsm + "\ngeoref: {cache_dir: " + cache + "}\n");
}

TEST(Georeferencing, TheEdgeBuildsItsTableFromTheDsmAndCachesIt) {
  test::TempDir dir;
  test::write_file(dir / "cam.yaml", athens_camera(test::shared_data("dsm/athens/DSM.tif").string(), (dir / "cache").string()));
  auto cfg = config::load_camera(dir / "cam.yaml");
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto log = log::component("test.georef");
  auto first = prepare_georeferencing(*cfg, log);
  ASSERT_TRUE(first) << first.error().message;
  EXPECT_FALSE((*first)->from_cache);
  ASSERT_NE((*first)->dsm, nullptr);
  EXPECT_GT((*first)->lut.valid_count(), 640u * 360u / 2);
  // Looking down at 30° from ~149 m: the image centre meets the surface where the exact cast does.
  const auto p = (*first)->lut.lookup(319.5, 179.5);
  ASSERT_TRUE(p);
  const auto exact = (*first)->caster->cast((*first)->camera.ray_through({319.5, 179.5}), 500);
  ASSERT_TRUE(exact.hit());
  EXPECT_LT((*p - exact.point).norm(), 1e-3);
  auto second = prepare_georeferencing(*cfg, log);
  ASSERT_TRUE(second);
  EXPECT_TRUE((*second)->from_cache);
  EXPECT_EQ((*second)->lut.valid_count(), (*first)->lut.valid_count());
}

TEST(Georeferencing, ACorruptDsmStopsTheEdgeWithTheReason) {
  test::TempDir dir;
  test::write_file(dir / "bad.tif", "not a raster at all");
  test::write_file(dir / "cam.yaml", athens_camera((dir / "bad.tif").string(), ""));
  auto cfg = config::load_camera(dir / "cam.yaml");
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto g = prepare_georeferencing(*cfg, log::component("test.georef"));
  ASSERT_FALSE(g);
  EXPECT_NE(g.error().message.find("bad.tif cannot be read as a raster"), std::string::npos) << g.error().message;
}

TEST(Georeferencing, AHomographyOnlyCameraMapsPixelsToTheGround) {
  // ETH BIWI's published homography (image → world, metres).
  test::TempDir dir;
  test::write_file(dir / "cam.yaml", R"(
id: eth-1
site: {name: eth, crs_epsg: 2056, origin: [0, 0, 0]}
source: {uri: /dev/null}
image: {width: 640, height: 480}
intrinsics: {fx: 500, fy: 500, cx: 320, cy: 240}
ground_from_image: [2.8128700e-02, 2.0091900e-03, -4.6693600e+00, 8.0625700e-04, 2.5195500e-02, -5.0608800e+00, 3.4555400e-04, 9.2512200e-05, 4.6255300e-01]
georef: {cache_dir: ""}
)");
  auto cfg = config::load_camera(dir / "cam.yaml");
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto g = prepare_georeferencing(*cfg, log::component("test.georef"));
  ASSERT_TRUE(g) << g.error().message;
  EXPECT_FALSE((*g)->has_pose);
  const double u = 300, v = 200;
  const double w = 3.4555400e-04 * u + 9.2512200e-05 * v + 4.6255300e-01;
  const auto p = (*g)->lut.lookup(u, v);
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->x(), (2.8128700e-02 * u + 2.0091900e-03 * v - 4.6693600e+00) / w, 1e-4);
  EXPECT_NEAR(p->y(), (8.0625700e-04 * u + 2.5195500e-02 * v - 5.0608800e+00) / w, 1e-4);
}

TEST(Georeferencing, ConfigsWithoutAPoseOrHomographyAreRefused) {
  test::TempDir dir;
  const std::string base = "id: x\nsite: {name: s, crs_epsg: 2100, origin: [0, 0, 0]}\nsource: {uri: a}\n"
                           "image: {width: 64, height: 48}\nintrinsics: {fx: 50, fy: 50, cx: 32, cy: 24}\n";
  test::write_file(dir / "none.yaml", base);
  auto none = config::load_camera(dir / "none.yaml");
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("cam_from_site: is required (or give ground_from_image"), std::string::npos) << none.error().message;
  test::write_file(dir / "sing.yaml", base + "ground_from_image: [1, 2, 3, 2, 4, 6, 0, 0, 1]\n");
  auto singular = config::load_camera(dir / "sing.yaml");
  ASSERT_FALSE(singular);
  EXPECT_NE(singular.error().message.find("ground_from_image: is singular"), std::string::npos);
  test::write_file(dir / "dsm.yaml", base + "ground_from_image: [1, 0, 0, 0, 1, 0, 0, 0, 1]\ndsm: " +
                                         test::shared_data("dsm/athens/DSM.tif").string() + "\n");
  auto dsm = config::load_camera(dir / "dsm.yaml");
  ASSERT_FALSE(dsm);
  EXPECT_NE(dsm.error().message.find("dsm: needs cam_from_site"), std::string::npos);
}

}  // namespace
}  // namespace livemap::edge
