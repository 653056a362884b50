#include <fmt/format.h>
#include <gtest/gtest.h>

#include "common/config/livemap_config.hpp"
#include "common/geometry/polygon.hpp"
#include "edge/app/coverage.hpp"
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

// A camera 10 m up at the origin looking north at (0, 30, 0), 640x480, f = 500 px, over the
// ground plane and, optionally, a box 8 m tall (x -3..3, y 15..20) standing in its view.
std::unique_ptr<Georeferencing> box_scene(bool with_box) {
  auto g = std::make_unique<Georeferencing>();
  auto pose = geo::look_at({0, 0, 10}, {0, 30, 0});
  EXPECT_TRUE(pose);
  g->camera = geo::CameraModel(640, 480, {500, 500, 319.5, 239.5, 0}, {}, *pose);
  const geo::RayCast cast = [with_box](const geo::Ray& r) {
    geo::CastResult best = geo::cast_plane(r, 0.0, 500);
    if (!with_box) return best;
    // Slab test against the box [-3, 3] x [15, 20] x [0, 8].
    const Eigen::Vector3d lo(-3, 15, 0), hi(3, 20, 8);
    double t0 = 0, t1 = 500;
    for (int k = 0; k < 3; ++k) {
      if (std::abs(r.direction[k]) < 1e-12) {
        if (r.origin[k] < lo[k] || r.origin[k] > hi[k]) return best;
        continue;
      }
      double a = (lo[k] - r.origin[k]) / r.direction[k], b = (hi[k] - r.origin[k]) / r.direction[k];
      if (a > b) std::swap(a, b);
      t0 = std::max(t0, a);
      t1 = std::min(t1, b);
    }
    if (t0 <= t1 && (!best.hit() || t0 < best.range)) best = {geo::CastStatus::kHit, r.at(t0), t0};
    return best;
  };
  g->lut = geo::GeoLut::build(g->camera, geo::each_ray(cast), 2);
  return g;
}

std::vector<Eigen::Vector2d> ring_of(const GroundCoverage& c) {
  std::vector<Eigen::Vector2d> r;
  for (const Vec2& v : c.ring) r.emplace_back(v.x, v.y);
  return r;
}

TEST(Coverage, TheRingHoldsTheGroundInViewAndEndsWhereAPersonIsTooSmall) {
  auto g = box_scene(false);
  const GroundCoverage c = ground_coverage(*g, {.min_person_px = 24});
  const auto ring = ring_of(c);
  ASSERT_GE(ring.size(), 3u);
  EXPECT_LE(ring.size(), 64u);
  EXPECT_GT(geo::signed_area(ring), 0) << "counter-clockwise";
  EXPECT_NEAR(c.area_m2, geo::signed_area(ring), 1e-6);
  EXPECT_TRUE(geo::point_in_polygon({0, 20}, ring));
  EXPECT_FALSE(geo::point_in_polygon({0, -5}, ring)) << "behind the camera";
  // A 1.7 m person is 24 px tall at about 500 * 1.7 / 24 = 35 m: the ring ends near there.
  EXPECT_TRUE(geo::point_in_polygon({0, 30}, ring));
  EXPECT_FALSE(geo::point_in_polygon({0, 45}, ring));
  // Beyond the edge of the image (about 32° either side of north at 20 m: x = ±12.8).
  EXPECT_TRUE(geo::point_in_polygon({10, 20}, ring));
  EXPECT_FALSE(geo::point_in_polygon({16, 20}, ring));
  // A smaller person threshold reaches further.
  const auto far = ring_of(ground_coverage(*g, {.min_person_px = 8}));
  EXPECT_TRUE(geo::point_in_polygon({0, 60}, far));
}

TEST(Coverage, WhatABuildingHidesIsLeftOut) {
  auto open = ring_of(ground_coverage(*box_scene(false)));
  auto g = box_scene(true);
  const auto ring = ring_of(ground_coverage(*g));
  ASSERT_GE(ring.size(), 3u);
  // Straight behind the box the ground is hidden (the ray to (0, 25) meets the box's front
  // at 4 m height); beside it, it is seen.
  EXPECT_TRUE(geo::point_in_polygon({0, 25}, open));
  EXPECT_FALSE(geo::point_in_polygon({0, 25}, ring));
  EXPECT_FALSE(geo::point_in_polygon({0, 30}, ring));
  EXPECT_TRUE(geo::point_in_polygon({7, 25}, ring)) << [&] {
    std::string r;
    for (const auto& v : ring) r += fmt::format(" ({:.1f}, {:.1f})", v.x(), v.y());
    return r;
  }();
  EXPECT_TRUE(geo::point_in_polygon({0, 12}, ring)) << "in front of the box (the image's bottom edge meets the ground at 10.4 m)";
  // The box's roof faces the camera and is seen.
  EXPECT_TRUE(geo::point_in_polygon({0, 17}, ring));
}

TEST(Coverage, PoseAnglesAndFieldOfViewReadAsAPersonWouldSayThem) {
  auto g = box_scene(false);
  const CameraPose p = pose_angles(g->camera);
  EXPECT_NEAR(p.yaw_deg, 0, 1e-9);
  EXPECT_NEAR(p.pitch_deg, -std::atan2(10.0, 30.0) * 180 / M_PI, 1e-9);
  EXPECT_NEAR(p.roll_deg, 0, 1e-9);
  EXPECT_NEAR(p.position_in_site_m.z, 10, 1e-9);
  auto east = geo::look_at({0, 0, 10}, {30, 0, 0});
  ASSERT_TRUE(east);
  const CameraPose e = pose_angles(geo::CameraModel(640, 480, {500, 500, 319.5, 239.5, 0}, {}, *east));
  EXPECT_NEAR(e.yaw_deg, 90, 1e-9);
  // Rolled: the image turned clockwise by 10° about the axis (seen from behind the camera).
  geo::Rigid3 rolled = *east;
  const double a = 10 * M_PI / 180;
  Eigen::Matrix3d rz;
  rz << std::cos(a), std::sin(a), 0, -std::sin(a), std::cos(a), 0, 0, 0, 1;
  rolled.rotation = rz * rolled.rotation;
  rolled.translation = rz * rolled.translation;
  const CameraPose r = pose_angles(geo::CameraModel(640, 480, {500, 500, 319.5, 239.5, 0}, {}, rolled));
  EXPECT_NEAR(r.yaw_deg, 90, 1e-6);
  EXPECT_NEAR(std::abs(r.roll_deg), 10, 1e-6);

  const GroundCoverage c = ground_coverage(*g);
  const CameraInfo info = make_camera_info("cam", g.get(), c, 640, 480, 7, UtcTime::from_ms(1000));
  EXPECT_NEAR(info.hfov_deg, 2 * std::atan(320.0 / 500) * 180 / M_PI, 0.01);
  EXPECT_NEAR(info.vfov_deg, 2 * std::atan(240.0 / 500) * 180 / M_PI, 0.01);
  ASSERT_TRUE(info.pose);
  EXPECT_EQ(info.coverage_in_site_m.size(), c.ring.size());
  // The hash follows the geometry, not the time or the frame rate.
  EXPECT_EQ(make_camera_info("cam", g.get(), c, 640, 480, 12.5, UtcTime::from_ms(9000)).geometry_hash, info.geometry_hash);
  const GroundCoverage hidden = ground_coverage(*box_scene(true));
  EXPECT_NE(make_camera_info("cam", g.get(), hidden, 640, 480, 7, UtcTime::from_ms(1000)).geometry_hash, info.geometry_hash);
}

TEST(Coverage, OnTheAthensDsmTheRingAgreesWithWhatTheCameraSees) {
  // The real city surface: what the ring holds is what exact visibility (the table against
  // the surface under each point) says the camera sees, away from the ring's edge.
  test::TempDir dir;
  test::write_file(dir / "cam.yaml", athens_camera(test::shared_data("dsm/athens/DSM.tif").string(), ""));
  auto cfg = config::load_camera(dir / "cam.yaml");
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto g = prepare_georeferencing(*cfg, log::component("test.georef"));
  ASSERT_TRUE(g) << g.error().message;
  // 74 m up with f = 500 px: a person is a few pixels tall down there, far below the default
  // 24 px of a street camera's detector.
  const GroundCoverage c = ground_coverage(**g, {.min_person_px = 4});
  const auto ring = ring_of(c);
  ASSERT_GE(ring.size(), 3u);
  EXPECT_LE(ring.size(), 64u);
  Eigen::Vector2d lo = ring.front(), hi = ring.front();
  for (const auto& v : ring) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  int inside = 0, inside_seen = 0, outside = 0, outside_seen = 0;
  for (double x = lo.x() - 20; x <= hi.x() + 20; x += 2) {
    for (double y = lo.y() - 20; y <= hi.y() + 20; y += 2) {
      const double d = geo::signed_distance_to_ring({x, y}, ring);
      if (std::abs(d) < 3) continue;
      const bool seen = (*g)->pixel_of({x, y}).has_value();
      if (d < 0) {
        ++inside;
        inside_seen += seen;
      } else {
        ++outside;
        outside_seen += seen;
      }
    }
  }
  std::printf("athens quads: %zu, %zu across depth edges, %zu too far\n", c.quads, c.quads_depth_edge, c.quads_too_small);
  std::printf("athens coverage: %zu points, %.0f m2 (filled %.0f m2); inside %d points, %.3f seen; outside %d points, %.3f seen\n",
              ring.size(), c.area_m2, c.filled_area_m2, inside, static_cast<double>(inside_seen) / inside, outside,
              static_cast<double>(outside_seen) / outside);
  ASSERT_GT(inside, 100);
  EXPECT_GT(static_cast<double>(inside_seen) / inside, 0.85);
  // A stricter detector (a person at least 20 px tall) covers less of the same view.
  const GroundCoverage strict = ground_coverage(**g, {.min_person_px = 20});
  EXPECT_GT(strict.quads_too_small, 0u);
  EXPECT_LT(strict.filled_area_m2, c.filled_area_m2);
  int hidden_near = 0;
  for (double x = lo.x(); x <= hi.x(); x += 2) {
    for (double y = lo.y(); y <= hi.y(); y += 2) {
      if (geo::signed_distance_to_ring({x, y}, ring) > 3 && !(*g)->pixel_of({x, y})) ++hidden_near;
    }
  }
  EXPECT_GT(hidden_near, 0) << "the DSM hides some ground inside the ring's bounding box";
  EXPECT_GT(c.quads_depth_edge, 0u) << "building edges against the streets behind them";
}

}  // namespace
}  // namespace livemap::edge
