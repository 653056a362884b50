#include <random>

#include <gtest/gtest.h>

#include "common/geometry/raycast.hpp"
#include "tests/common/geometry/geometry_fixtures.hpp"

namespace livemap::geo {
namespace {

using testing::kAthens;
using testing::kGoteborg;

Dsm tilted_plane(int n = 50, double a = 2, double b = 0.1, double c = -0.05, float hole_at = -1) {
  std::vector<float> z(static_cast<std::size_t>(n * n));
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) z[static_cast<std::size_t>(j * n + i)] = static_cast<float>(a + b * i + c * j);
  }
  if (hole_at >= 0) z[static_cast<std::size_t>(hole_at)] = std::numeric_limits<float>::quiet_NaN();
  return *Dsm::from_grid(n, n, 0, 0, 1, 1, std::move(z));
}

TEST(Dsm, LoadsTheRealRastersIntoTheSiteFrame) {
  const Dsm athens = testing::load_dsm(kAthens);
  EXPECT_EQ(athens.width(), 400);
  EXPECT_EQ(athens.height(), 400);
  EXPECT_EQ(athens.crs_epsg(), 2100);
  EXPECT_DOUBLE_EQ(athens.spacing(), 1.0);
  EXPECT_NEAR(athens.min_z(), 108.96, 0.01);
  EXPECT_NEAR(athens.max_z(), 174.42, 0.01);
  // Node (0, 0) is the centre of the first pixel: 0.5 m in from the raster's corner.
  EXPECT_DOUBLE_EQ(athens.x0(), 476800.5 - kAthens.origin_e);
  EXPECT_DOUBLE_EQ(athens.y0(), 4206249.5 - kAthens.origin_n);
  EXPECT_EQ(athens.content_hash(), testing::load_dsm(kAthens).content_hash());
  const Dsm gbg = testing::load_dsm(kGoteborg);
  EXPECT_EQ(gbg.crs_epsg(), 3007);
  EXPECT_NE(gbg.content_hash(), athens.content_hash());
}

TEST(Dsm, BadRastersAreRefusedWithTheReason) {
  test::TempDir dir;
  test::write_file(dir / "broken.tif", "II*\0 this is not a GeoTIFF");
  auto broken = Dsm::load(dir / "broken.tif", testing::site_for(kAthens));
  ASSERT_FALSE(broken);
  EXPECT_EQ(broken.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(broken.error().message.find("broken.tif"), std::string::npos);
  auto missing = Dsm::load(dir / "none.tif", testing::site_for(kAthens));
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
  config::SiteConfig wrong = testing::site_for(kAthens);
  wrong.crs_epsg = 3007;
  auto mismatch = Dsm::load(test::shared_data(kAthens.file), wrong);
  ASSERT_FALSE(mismatch);
  EXPECT_NE(mismatch.error().message.find("EPSG:2100 but the site is in EPSG:3007"), std::string::npos) << mismatch.error().message;
  std::vector<float> all_holes(16, std::numeric_limits<float>::quiet_NaN());
  EXPECT_FALSE(Dsm::from_grid(4, 4, 0, 0, 1, 1, all_holes));
}

TEST(RayCaster, MatchesTheAnalyticIntersectionWithAPlane) {
  const Dsm dsm = tilted_plane();
  const RayCaster caster(dsm);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pos(5, 44), dir(-1, 1);
  for (int k = 0; k < 500; ++k) {
    const Ray r{{pos(rng), pos(rng), 30}, Eigen::Vector3d(dir(rng), dir(rng), -1).normalized()};
    // Plane z = 2 + 0.1 x − 0.05 y: solve o + t d on it.
    const double num = 2 + 0.1 * r.origin.x() - 0.05 * r.origin.y() - r.origin.z();
    const double den = r.direction.z() - 0.1 * r.direction.x() + 0.05 * r.direction.y();
    const double t = num / den;
    const Eigen::Vector3d expected = r.at(t);
    const CastResult got = caster.cast(r, 1000);
    const bool inside = expected.x() >= 0 && expected.y() >= 0 && expected.x() <= 49 && expected.y() <= 49;
    if (!inside) {
      EXPECT_NE(got.status, CastStatus::kHit);
      continue;
    }
    ASSERT_EQ(got.status, CastStatus::kHit) << k;
    EXPECT_LT((got.point - expected).norm(), 1e-6) << "micrometres: floating point only";
    EXPECT_NEAR(got.range, t, 1e-6);
  }
}

TEST(RayCaster, HolesMaxRangeUpwardRaysAndBuriedOrigins) {
  const Dsm dsm = tilted_plane(50, 2, 0, 0, /*hole at node*/ 25 * 50 + 25);
  const RayCaster caster(dsm);
  const Ray down_on_hole{{25.2, 25.3, 10}, {0, 0, -1}};
  EXPECT_EQ(caster.cast(down_on_hole, 100).status, CastStatus::kNoData);
  const Ray down{{10.5, 10.5, 10}, {0, 0, -1}};
  const CastResult hit = caster.cast(down, 100);
  ASSERT_TRUE(hit.hit());
  EXPECT_NEAR(hit.point.z(), 2.0, 1e-12);
  EXPECT_NEAR(hit.range, 8.0, 1e-12);
  EXPECT_EQ(caster.cast(down, 7.9).status, CastStatus::kMiss) << "beyond the maximum range";
  EXPECT_EQ(caster.cast({{10, 10, 10}, Eigen::Vector3d(1, 0, 0.1).normalized()}, 100).status, CastStatus::kMiss);
  EXPECT_EQ(caster.cast({{10, 10, 1}, {0, 0, -1}}, 100).status, CastStatus::kOriginBelowSurface);
  EXPECT_EQ(caster.cast({{-100, -100, 10}, Eigen::Vector3d(-1, -1, -0.1).normalized()}, 1000).status, CastStatus::kMiss)
      << "never crosses the DSM";
  // Entering from outside the extent already below the surface: what lies beyond is unknown.
  EXPECT_EQ(caster.cast({{-5, 10, 1}, {1, 0, 0}}, 100).status, CastStatus::kNoData);
}

// Rays from a street camera over a real DSM, all three casts against each other.
void compare_on(const testing::DsmCase& c) {
  const Dsm dsm = testing::load_dsm(c);
  const RayCaster caster(dsm);
  const CameraModel cam = testing::street_camera(dsm);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, cam.width() - 1), v(0, cam.height() - 1);
  double worst_exact = 0, worst_march = 0;
  int hits = 0, agree = 0;
  for (int k = 0; k < 300; ++k) {
    const Ray r = cam.ray_through({u(rng), v(rng)});
    const CastResult ref = cast_dense(dsm, r, 500, 0.002);
    const CastResult exact = caster.cast(r, 500);
    ASSERT_EQ(exact.status == CastStatus::kHit, ref.status == CastStatus::kHit) << c.name << " ray " << k << " status " << static_cast<int>(exact.status) << " at " << exact.range << " ref at " << ref.range;
    if (!ref.hit()) continue;
    ++hits;
    worst_exact = std::max(worst_exact, (exact.point - ref.point).norm());
    const CastResult march = march_seed(dsm, r, 500);
    if (march.hit()) {
      ++agree;
      worst_march = std::max(worst_march, (march.point - ref.point).norm());
    }
  }
  std::printf("%s: %d hits; worst error exact %.2e m, seed march %.3f m\n", c.name, hits, worst_exact, worst_march);
  EXPECT_GT(hits, 150);
  EXPECT_LT(worst_exact, 0.01) << "exact cast within 1 cm of the dense reference";
  EXPECT_GT(worst_march, 10 * worst_exact) << "the fixed-step march is visibly worse";
}

TEST(RayCaster, ExactOnTheAthensDsm) { compare_on(kAthens); }
TEST(RayCaster, ExactOnTheGoteborgDsm) { compare_on(kGoteborg); }

TEST(CastPlane, GroundPlane) {
  const CastResult r = cast_plane({{0, 0, 10}, Eigen::Vector3d(0, 1, -1).normalized()}, 0, 100);
  ASSERT_TRUE(r.hit());
  EXPECT_NEAR(r.point.y(), 10, 1e-12);
  EXPECT_EQ(cast_plane({{0, 0, 10}, {0, 1, 0}}, 0, 100).status, CastStatus::kMiss);
  EXPECT_EQ(cast_plane({{0, 0, -1}, {0, 0, -1}}, 0, 100).status, CastStatus::kOriginBelowSurface);
}

}  // namespace
}  // namespace livemap::geo
