// Surfaces from point clouds: the DSM a unit casts its georeferencing table on, made from the
// Autzen LiDAR, and registration that recovers known motions.
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "common/geometry/dsm.hpp"
#include "common/geometry/lut.hpp"
#include "common/geometry/raycast.hpp"
#include "edge/calib/surfaces.hpp"
#include "tests/common/geometry/geometry_fixtures.hpp"
#include "tests/support/support.hpp"

namespace livemap::calib {
namespace {

namespace fs = std::filesystem;

fs::path autzen(const char* name) { return test::shared_data(std::string("dsm/autzen/") + name); }

TEST(DsmFromPoints, TheAutzenDsmIsInMetresAndTheEdgeCastsItsGeoreferencingTableOnIt) {
  test::TempDir dir;
  DsmFromPointsOptions o;
  o.points = autzen("autzen_trim.las");
  o.dsm_out = dir / "dsm.tif";
  o.dem_out = dir / "dem.tif";
  auto r = dsm_from_points(o);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->grid.epsg, 2993);
  // 1178 x 562 international feet is 359 x 171 m.
  EXPECT_EQ(r->grid.width, 360);
  EXPECT_EQ(r->grid.height, 172);
  EXPECT_NE(r->crs_note.find("foot"), std::string::npos);
  // The site: EPSG:2993 with its origin at the DSM's centre, as a camera config names it.
  const double cx = r->grid.x0 + r->grid.width / 2.0, cy = r->grid.y_top - r->grid.height / 2.0;
  const config::SiteConfig site{"autzen", 2993, {cx, cy, 0.0}, ""};
  auto dsm = geo::Dsm::load(o.dsm_out, site);
  ASSERT_TRUE(dsm) << dsm.error().message;
  EXPECT_EQ(dsm->crs_epsg(), 2993);
  // Eugene's stadium ground lies near 125 m above the datum; its stands rise 20-35 m above.
  EXPECT_GT(dsm->min_z(), 115);
  EXPECT_LT(dsm->min_z(), 130);
  EXPECT_GT(dsm->max_z(), 145);
  EXPECT_LT(dsm->max_z(), 175);
  auto dem = geo::Dsm::load(o.dem_out, site);
  ASSERT_TRUE(dem) << dem.error().message;
  EXPECT_LT(dem->max_z(), dsm->max_z() - 10);  // the stands are not ground

  // A street camera on the LiDAR surface: the table georeferences what it sees back onto it.
  const geo::CameraModel cam = geo::testing::street_camera(*dsm, {-40, -20}, 60, 60, 640, 360);
  const geo::RayCaster caster(*dsm);
  const geo::GeoLut lut = geo::GeoLut::build(cam, [&](std::span<const geo::Ray> rays, std::span<geo::CastResult> out) {
    caster.cast_bundle(rays, 300, out);
  }, 0);
  EXPECT_GT(lut.valid_count(), static_cast<std::size_t>(0.5 * 640 * 360));
  const geo::Georeferencer geo(cam, caster, lut, 300);
  int checked = 0, within_5cm = 0;
  for (int j = 0; j < dsm->height(); j += 4) {
    for (int i = 0; i < dsm->width(); i += 4) {
      if (dsm->is_hole(i, j)) continue;
      const Eigen::Vector2d xy = dsm->site_from_grid(i, j);
      const Eigen::Vector3d p(xy.x(), xy.y(), dsm->node(i, j));
      const auto uv = cam.project(p);
      if (!uv || uv->x() < 2 || uv->y() < 2 || uv->x() > cam.width() - 3 || uv->y() > cam.height() - 3) continue;
      const geo::CastResult hit = caster.cast(cam.ray_through(*uv), 300);
      if (!hit.hit() || (hit.point - p).norm() > 0.01) continue;  // hidden behind something nearer
      const auto located = geo.locate(uv->x(), uv->y());
      ASSERT_TRUE(located);
      ++checked;
      within_5cm += (*located - p).norm() < 0.05;
    }
  }
  EXPECT_GT(checked, 100);
  EXPECT_GT(within_5cm, 0.9 * checked);
}

TEST(DsmFromPoints, BadInputLeavesNoOutputFile) {
  test::TempDir dir;
  DsmFromPointsOptions o;
  o.dsm_out = dir / "dsm.tif";
  o.dem_out = dir / "dem.tif";
  o.points = autzen("autzen_trim.laz");
  auto laz = dsm_from_points(o);
  ASSERT_FALSE(laz);
  EXPECT_NE(laz.error().message.find("autzen_trim.laz"), std::string::npos);
  o.points = autzen("warsaw_small.las");  // no CRS
  EXPECT_FALSE(dsm_from_points(o));
  // The DEM cannot be written (its directory is missing): the DSM written before it goes too.
  o.srs = "EPSG:2180";
  o.dem_out = dir / "missing" / "dem.tif";
  auto no_dem = dsm_from_points(o);
  ASSERT_FALSE(no_dem);
  EXPECT_NE(no_dem.error().message.find("dem.tif"), std::string::npos) << no_dem.error().message;
  EXPECT_TRUE(fs::is_empty(dir.path()));
  o.dem_out = dir / "dem.tif";
  ASSERT_TRUE(dsm_from_points(o));
  EXPECT_TRUE(fs::exists(o.dsm_out));
  EXPECT_TRUE(fs::exists(o.dem_out));
}

// The Autzen cloud moved by known rigid motions (≤ 5°, ≤ 5 m) with 2 cm noise on every
// coordinate: registration must undo each within 1 cm and 0.01°. (livemap-bench surfaces
// runs 20 such trials; three here.)
TEST(RegisterClouds, KnownMotionsOfTheAutzenCloudAreRecoveredWithin1cmAnd0p01Degree) {
  auto cloud = pointcloud::load_surface_points(autzen("autzen_trim.las"));
  ASSERT_TRUE(cloud) << cloud.error().message;
  ASSERT_EQ(cloud->points.size(), 110000u);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : cloud->points) c += p;
  c /= static_cast<double>(cloud->points.size());
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n01(0, 1), noise(0, 0.02);
  for (int trial = 0; trial < 3; ++trial) {
    const double deg = 2.0 + 1.5 * trial, metres = 5.0 - trial;
    const Eigen::Matrix3d R = Eigen::AngleAxisd(deg * M_PI / 180, Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized()).toRotationMatrix();
    const Eigen::Vector3d t = c - R * c + metres * Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
    std::vector<Eigen::Vector3d> test(cloud->points.size());
    for (std::size_t i = 0; i < test.size(); ++i) test[i] = R * cloud->points[i] + t + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    auto reg = register_clouds(cloud->points, test);
    ASSERT_TRUE(reg) << reg.error().message;
    Eigen::Matrix4d applied = Eigen::Matrix4d::Identity();
    applied.block<3, 3>(0, 0) = R;
    applied.block<3, 1>(0, 3) = t;
    const Eigen::Matrix4d E = reg->test_to_reference * applied;
    const double err_deg = Eigen::AngleAxisd(Eigen::Matrix3d(E.block<3, 3>(0, 0))).angle() * 180 / M_PI;
    const double err_m = (E.block<3, 3>(0, 0) * c + E.block<3, 1>(0, 3) - c).norm();
    EXPECT_LT(err_deg, 0.01) << "trial " << trial;
    EXPECT_LT(err_m, 0.01) << "trial " << trial;
    // The reported motion is the inverse of the applied one, about the centroid.
    EXPECT_NEAR(reg->rotation_deg(), deg, 0.01);
    EXPECT_NEAR(reg->translation().norm(), (R.transpose() * (c - t) - c).norm(), 0.01);
    EXPECT_NEAR(reg->rmse_m, 0.02 * std::sqrt(3.0 / 2.0), 0.015);  // the noise, seen along the normal and a bit more
  }
}

TEST(CompareSurfaces, ACloudAgainstItselfAndAgainstItsOwnDsm) {
  test::TempDir dir;
  CompareOptions o;
  o.reference = autzen("autzen_trim.las");
  o.test = autzen("autzen_trim.las");
  o.plot_out = dir / "hist.png";
  auto same = compare_surfaces(o);
  ASSERT_TRUE(same) << same.error().message;
  EXPECT_LT(same->registration.rotation_deg(), 1e-4);
  EXPECT_LT(same->registration.translation().norm(), 1e-4);
  EXPECT_DOUBLE_EQ(same->distances.within_5cm, 1.0);
  EXPECT_EQ(same->distances.compared, 110000u);
  EXPECT_TRUE(fs::exists(dir / "hist.png"));

  // Its 1 m DSM, sampled at the cell centres: on the LiDAR surface, but a cell centre is up to
  // 0.7 m from the point that set it, so nearest-point distances grow and distances to the
  // local plane stay small.
  DsmFromPointsOptions d;
  d.points = autzen("autzen_trim.las");
  d.dsm_out = dir / "dsm.tif";
  d.raster.fill_radius_m = 0;
  ASSERT_TRUE(dsm_from_points(d));
  o.test = d.dsm_out;
  o.changes_out = dir / "changes.tif";
  o.registration.align = false;
  auto dsm = compare_surfaces(o);
  ASSERT_TRUE(dsm) << dsm.error().message;
  EXPECT_EQ(dsm->test_kind, "DSM raster");
  EXPECT_LT(dsm->distances.within_5cm, 0.5);
  EXPECT_GT(dsm->distances.plane_within_20cm, 0.75);
  EXPECT_GT(dsm->distances.plane_within_5cm, dsm->distances.within_5cm);
  // Same surface: hardly any cell changed by more than a metre (edges of roofs and stands).
  EXPECT_GT(dsm->cells_compared, 30000u);
  EXPECT_LT(dsm->cells_changed, dsm->cells_compared / 50);
  EXPECT_TRUE(fs::exists(o.changes_out));
}

TEST(CompareSurfaces, ANewBuildingShowsInTheChangeRaster) {
  test::TempDir dir;
  auto r = pointcloud::LasReader::open(autzen("autzen_trim.las"));
  ASSERT_TRUE(r);
  std::vector<pointcloud::LasPoint> pts;
  ASSERT_TRUE(r->for_each_chunk([&](std::span<const pointcloud::LasPoint> c) {
    pts.insert(pts.end(), c.begin(), c.end());
    return ok();
  }));
  // A 30 x 20 m block 10 m tall (in the file's feet) where the parking lot was.
  const double x0 = r->header().min[0] + 200, y0 = r->header().min[1] + 200;
  std::size_t raised = 0;
  for (auto& p : pts) {
    if (p.x >= x0 && p.x < x0 + 30 / 0.3048 && p.y >= y0 && p.y < y0 + 20 / 0.3048) p.z += 10 / 0.3048, ++raised;
  }
  ASSERT_GT(raised, 500u);
  pointcloud::LasWriteOptions wo;
  for (const auto& v : r->header().vlrs) {
    if (v.record_id == 2112) wo.wkt.assign(v.data.begin(), v.data.end());
  }
  while (!wo.wkt.empty() && wo.wkt.back() == '\0') wo.wkt.pop_back();
  ASSERT_TRUE(pointcloud::write_las(dir / "built.las", pts, wo));
  CompareOptions o;
  o.reference = autzen("autzen_trim.las");
  o.test = dir / "built.las";
  o.changes_out = dir / "changes.tif";
  o.change_threshold_m = 2;
  auto cmp = compare_surfaces(o);
  ASSERT_TRUE(cmp) << cmp.error().message;
  // The block is 1.8 % of the points: the registration is not pulled by it.
  EXPECT_LT(cmp->registration.translation().norm(), 0.02);
  EXPECT_NEAR(cmp->changed_area_m2, 600, 120);
  auto changes = geo::Dsm::load(o.changes_out, config::SiteConfig{});
  ASSERT_TRUE(changes) << changes.error().message;
  EXPECT_NEAR(changes->max_z(), 10, 0.5);
}

TEST(CompareSurfaces, TwoCrssOrAMissingCrsAreRefusedNamingTheFiles) {
  test::TempDir dir;
  CompareOptions o;
  o.reference = autzen("autzen_trim.las");
  o.test = autzen("warsaw_small.las");
  auto none = compare_surfaces(o);
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("warsaw_small.las"), std::string::npos);
  o.srs_test = "EPSG:2180";
  auto two = compare_surfaces(o);
  ASSERT_FALSE(two);
  EXPECT_NE(two.error().message.find("one CRS"), std::string::npos) << two.error().message;
  EXPECT_NE(two.error().message.find("autzen_trim.las"), std::string::npos);
  EXPECT_NE(two.error().message.find("CS92"), std::string::npos);
  o.changes_out = dir / "c.tif";
  o.plot_out = dir / "p.png";
  EXPECT_FALSE(compare_surfaces(o));
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

}  // namespace
}  // namespace livemap::calib
