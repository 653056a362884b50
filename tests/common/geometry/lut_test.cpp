#include <random>

#include <gtest/gtest.h>

#include "common/geometry/lut.hpp"
#include "common/geometry/object_geometry.hpp"
#include "tests/common/geometry/geometry_fixtures.hpp"

namespace livemap::geo {
namespace {

using testing::kAthens;
using testing::kGoteborg;

// Surface nodes visible from the camera: projected to pixels, georeferenced back.
void round_trip_on(const testing::DsmCase& c) {
  const Dsm dsm = testing::load_dsm(c);
  const RayCaster caster(dsm);
  const CameraModel cam = testing::street_camera(dsm);
  const GeoLut lut = GeoLut::build(cam, [&](std::span<const Ray> rays, std::span<CastResult> out) { caster.cast_bundle(rays, 500, out); }, 0);
  const Georeferencer geo(cam, caster, lut, 500);
  int visible = 0, lut_within_1cm = 0;
  double worst_cast = 0, worst_locate = 0;
  int occluded_by_slivers = 0;
  std::vector<double> lut_err;
  for (int j = 0; j < dsm.height(); j += 3) {
    for (int i = 0; i < dsm.width(); i += 3) {
      if (dsm.is_hole(i, j)) continue;
      const Eigen::Vector2d xy = dsm.site_from_grid(i, j);
      const Eigen::Vector3d p(xy.x(), xy.y(), dsm.node(i, j));
      const auto uv = cam.project(p);
      if (!uv || uv->x() < 1 || uv->y() < 1 || uv->x() > cam.width() - 2 || uv->y() > cam.height() - 2) continue;
      const Ray r = cam.ray_through(*uv);
      // Visible when the brute-force reference meets the surface at the point itself.
      const CastResult ref = cast_dense(dsm, r, 500, 0.01);
      if (!ref.hit() || (ref.point - p).norm() > 0.005) continue;
      const CastResult ex = caster.cast(r, 500);
      // 1 cm steps can pass over a grazing sliver of roof edge; where the exact cast disagrees,
      // ask the reference again with 0.1 mm steps before calling the point visible.
      if ((ex.point - p).norm() > 0.005) {
        const CastResult fine = cast_dense(dsm, r, 500, 0.0001);
        if (!fine.hit() || (fine.point - p).norm() > 0.005) {
          ++occluded_by_slivers;
          continue;
        }
      }
      ++visible;
      worst_cast = std::max(worst_cast, (ex.point - p).norm());
      const auto located = geo.locate(uv->x(), uv->y());
      ASSERT_TRUE(located) << "visible point not located";
      worst_locate = std::max(worst_locate, (*located - p).norm());
      const auto back = geo.lookup(uv->x(), uv->y());
      ASSERT_TRUE(back) << "visible point without a table entry";
      lut_err.push_back((*back - p).norm());
      lut_within_1cm += lut_err.back() < 0.01 ? 1 : 0;
    }
  }
  std::sort(lut_err.begin(), lut_err.end());
  const double p95 = lut_err[lut_err.size() * 95 / 100];
  std::printf("%s: %d visible nodes (%d hidden by slivers); worst error: cast %.2e m, locate %.2e m; table read: median %.4f m, "
              "p95 %.3f m, within 1 cm %.1f%%\n",
              c.name, visible, occluded_by_slivers, worst_cast, worst_locate, lut_err[lut_err.size() / 2], p95, 100.0 * lut_within_1cm / visible);
  ASSERT_GT(visible, 200);
  EXPECT_LT(worst_cast, 0.01) << "every visible surface point comes back within 1 cm";
  EXPECT_LT(worst_locate, 0.01) << "the table-bracketed exact position, for every visible point";
  EXPECT_LT(lut_err[lut_err.size() / 2], 0.01) << "the table's sub-pixel interpolation, typical point";
  EXPECT_GT(lut_within_1cm, visible / 2);
  // At silhouettes a neighbouring pixel sees another surface, so the tail of the plain table
  // read is long (printed above); locate() is the exact answer there.
  // At pixel centres the table holds the exact casts.
  std::mt19937 rng(2);
  for (int k = 0; k < 500; ++k) {
    const int u = static_cast<int>(rng() % static_cast<unsigned>(cam.width()));
    const int v = static_cast<int>(rng() % static_cast<unsigned>(cam.height()));
    const CastResult r = caster.cast(cam.ray_through({static_cast<double>(u), static_cast<double>(v)}), 500);
    const LutEntry& e = lut.entry(u, v);
    ASSERT_EQ(r.hit(), !std::isnan(e.x));
    if (r.hit()) {
      EXPECT_LT((Eigen::Vector3d(e.x, e.y, e.z) - r.point).norm(), 1e-3) << "float storage";
    }
  }
}

TEST(GeoLut, VisibleSurfacePointsComeBackOnAthens) { round_trip_on(kAthens); }
TEST(GeoLut, VisibleSurfacePointsComeBackOnGoteborg) { round_trip_on(kGoteborg); }

TEST(GeoLut, CacheIsKeyedByCameraAndSurface) {
  const Dsm dsm = testing::load_dsm(kAthens);
  const RayCaster caster(dsm);
  const CameraModel cam = testing::street_camera(dsm, {0, 0}, 20, 70, 320, 180);
  const SurfaceCast cast = [&](std::span<const Ray> rays, std::span<CastResult> out) { caster.cast_bundle(rays, 500, out); };
  test::TempDir dir;
  const auto file = dir / "lut.bin";
  const uint64_t key = GeoLut::cache_key(cam, dsm.content_hash(), 500);
  bool cached = true;
  auto first = GeoLut::load_or_build(file, key, cam, cast, 2, &cached);
  ASSERT_TRUE(first);
  EXPECT_FALSE(cached);
  EXPECT_GT(first->valid_count(), 320u * 180u / 2);
  auto second = GeoLut::load_or_build(file, key, cam, cast, 2, &cached);
  ASSERT_TRUE(second);
  EXPECT_TRUE(cached);
  for (int v = 0; v < 180; v += 7) {
    for (int u = 0; u < 320; u += 7) {
      EXPECT_EQ(std::isnan(first->entry(u, v).x), std::isnan(second->entry(u, v).x));
      if (!std::isnan(first->entry(u, v).x)) {
        EXPECT_EQ(first->entry(u, v).z, second->entry(u, v).z);
      }
    }
  }
  // Any change of camera or DSM changes the key; a stale or corrupt file is rebuilt.
  const CameraModel moved = testing::street_camera(dsm, {0.01, 0}, 20, 70, 320, 180);
  EXPECT_NE(GeoLut::cache_key(moved, dsm.content_hash(), 500), key);
  EXPECT_NE(GeoLut::cache_key(cam, dsm.content_hash() + 1, 500), key);
  EXPECT_FALSE(GeoLut::load(file, key + 1));
  test::write_file(file, "garbage");
  auto rebuilt = GeoLut::load_or_build(file, key, cam, cast, 2, &cached);
  ASSERT_TRUE(rebuilt);
  EXPECT_FALSE(cached);
  EXPECT_EQ(rebuilt->valid_count(), first->valid_count());
}

TEST(GeoLut, GroundPlaneWithoutADsm) {
  // Looking 11° down with a ±20° field of view: the top rows see the sky.
  auto pose = look_at({0, 0, 8}, {0, 20, 4});
  const CameraModel cam(640, 360, {500, 500, 319.5, 179.5, 0}, {}, *pose);
  const GeoLut lut = GeoLut::build(cam, each_ray([](const Ray& r) { return cast_plane(r, 0, 300); }), 1);
  const auto p = lut.lookup(319.5, 179.5);
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->y(), 40.0, 0.005);
  EXPECT_NEAR(p->z(), 0.0, 1e-6);
  EXPECT_FALSE(lut.lookup(100, 5)) << "sky above the horizon has no ground point";
  EXPECT_FALSE(lut.lookup(-1, 10));
  EXPECT_FALSE(lut.lookup(640, 10));
}

// The table cast in bundles of 16 x 16 pixels is the table cast ray by ray.
TEST(GeoLut, BundledBuildEqualsTheRayByRayBuild) {
  for (const auto& c : {kAthens, kGoteborg}) {
    const Dsm dsm = testing::load_dsm(c);
    const RayCaster caster(dsm);
    const CameraModel cam = testing::street_camera(dsm);
    const GeoLut bundled = GeoLut::build(cam, [&](std::span<const Ray> rays, std::span<CastResult> out) { caster.cast_bundle(rays, 500, out); }, 0);
    const GeoLut alone = GeoLut::build(cam, each_ray([&](const Ray& r) { return caster.cast(r, 500); }), 0);
    ASSERT_EQ(bundled.valid_count(), alone.valid_count()) << c.name;
    EXPECT_GT(alone.valid_count(), static_cast<std::size_t>(cam.width() * cam.height() / 4)) << c.name;
    float worst = 0;
    for (int v = 0; v < cam.height(); ++v) {
      for (int u = 0; u < cam.width(); ++u) {
        const LutEntry &a = bundled.entry(u, v), &b = alone.entry(u, v);
        ASSERT_EQ(std::isnan(a.x), std::isnan(b.x)) << c.name << " pixel " << u << "," << v;
        if (std::isnan(a.x)) continue;
        worst = std::max({worst, std::fabs(a.x - b.x), std::fabs(a.y - b.y), std::fabs(a.z - b.z), std::fabs(a.range - b.range)});
      }
    }
    EXPECT_LE(worst, 1e-4f) << c.name;  // float rounding of values a few hundred metres at most
  }
}

// Vertical poles of known height standing on the surface come back with their height.
TEST(ObjectGeometry, PolesOfKnownHeightOnTheAthensSurface) {
  const Dsm dsm = testing::load_dsm(kAthens);
  const RayCaster caster(dsm);
  const CameraModel cam = testing::street_camera(dsm);
  const GeoLut lut = GeoLut::build(cam, [&](std::span<const Ray> rays, std::span<CastResult> out) { caster.cast_bundle(rays, 500, out); }, 0);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> px(200, 1700), py(500, 1000), h(0.5, 4.0);
  int measured = 0;
  double worst = 0;
  for (int k = 0; k < 400 && measured < 60; ++k) {
    const auto foot = lut.lookup(px(rng), py(rng));
    if (!foot) continue;
    const double height = h(rng);
    const Eigen::Vector3d top = *foot + Eigen::Vector3d(0, 0, height);
    // The pole must be in view and not hidden: the top is seen where its ray meets nothing first.
    const auto foot_px = cam.project(*foot), top_px = cam.project(top);
    if (!foot_px || !top_px || top_px->y() < 0) continue;
    const CastResult blocker = caster.cast(cam.ray_through(*top_px), (top - cam.centre_in_site()).norm());
    if (blocker.hit()) continue;
    // A box from the projections, as a detector would draw it (the top projects near the foot's column).
    BoxPx box{top_px->x() - 3, top_px->y(), 6, foot_px->y() - top_px->y()};
    const Eigen::Vector3d foot_in_box = *lut.lookup(box.left + 3, box.top + box.height);
    auto g = measure_object_at(cam, *foot, box);
    ASSERT_TRUE(g);
    (void)foot_in_box;
    worst = std::max(worst, std::fabs(g->height_m - height));
    EXPECT_GT(g->width_m, 0.0);
    ++measured;
  }
  std::printf("poles measured: %d, worst height error %.4f m\n", measured, worst);
  ASSERT_GE(measured, 30);
  EXPECT_LT(worst, 0.02);
}

TEST(MedianWindow, RejectsSpikes) {
  MedianWindow m(5);
  for (double v : {1.70, 1.72, 9.0, 1.69, 1.71}) m.push(v);
  EXPECT_DOUBLE_EQ(*m.value(), 1.71);
  m.push(0.1);  // window now 1.72, 9.0, 1.69, 1.71, 0.1
  EXPECT_DOUBLE_EQ(*m.value(), 1.71);
  m.push(0.2);  // 9.0, 1.69, 1.71, 0.1, 0.2
  EXPECT_DOUBLE_EQ(*m.value(), 1.69);
  EXPECT_EQ(m.size(), 5u);
  EXPECT_FALSE(MedianWindow(3).value());
}

}  // namespace
}  // namespace livemap::geo
