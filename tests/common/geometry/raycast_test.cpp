#include <cmath>
#include <limits>
#include <random>

#include <gdal_priv.h>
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

TEST(Dsm, AHeaderClaimingAHugeGridIsRefusedBeforeAnythingIsAllocated) {
  // A sparse GeoTIFF of a few hundred bytes whose header claims 100 000 x 100 000 nodes
  // (40 GB as float). Before, the loader allocated what the header said.
  test::TempDir dir;
  GDALAllRegister();
  const std::string path = (dir / "huge.tif").string();
  {
    char** options = CSLSetNameValue(nullptr, "SPARSE_OK", "TRUE");
    options = CSLSetNameValue(options, "TILED", "YES");
    options = CSLSetNameValue(options, "BLOCKXSIZE", "1024");
    options = CSLSetNameValue(options, "BLOCKYSIZE", "1024");
    GDALDataset* ds = GetGDALDriverManager()->GetDriverByName("GTiff")->Create(path.c_str(), 100'000, 100'000, 1, GDT_Float32, options);
    CSLDestroy(options);
    ASSERT_NE(ds, nullptr);
    double gt[6] = {476800, 1, 0, 4206650, 0, -1};
    ds->SetGeoTransform(gt);
    GDALClose(ds);
  }
  ASSERT_LT(std::filesystem::file_size(path), 1u << 20) << "the file itself is small";
  auto huge = Dsm::load(path, testing::site_for(kAthens));
  ASSERT_FALSE(huge);
  EXPECT_EQ(huge.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(huge.error().message.find("100000 x 100000 nodes"), std::string::npos) << huge.error().message;
  EXPECT_NE(huge.error().message.find("huge.tif"), std::string::npos);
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

// The first intersection by brute force: every cell of the grid, its part of the ray by slab
// clipping, the patch's quadratic solved in long double. A hole cell the ray crosses below the
// DSM's top ends it with kNoData, as in RayCaster.
struct Reference {
  CastStatus status = CastStatus::kMiss;
  double t = 0;
};
Reference brute_force(const Dsm& dsm, const Ray& r, double max_range) {
  Reference best{CastStatus::kMiss, std::numeric_limits<double>::infinity()};
  const long double ox = r.origin.x(), oy = r.origin.y(), oz = r.origin.z();
  const long double dx = r.direction.x(), dy = r.direction.y(), dz = r.direction.z();
  // Below the top of the DSM only.
  long double t_lo = 0, t_hi = max_range;
  if (dz > 0) t_hi = std::min<long double>(t_hi, (dsm.max_z() - oz) / dz);
  if (dz < 0) t_lo = std::max<long double>(t_lo, (dsm.max_z() - oz) / dz);
  if (dz == 0 && oz > dsm.max_z()) return best;
  for (int j = 0; j + 1 < dsm.height(); ++j) {
    for (int i = 0; i + 1 < dsm.width(); ++i) {
      long double a = t_lo, b = t_hi;
      const long double lo[2] = {static_cast<long double>(i), static_cast<long double>(j)};
      const long double o[2] = {ox, oy}, d[2] = {dx, dy};
      for (int k = 0; k < 2; ++k) {
        if (d[k] == 0) {
          if (o[k] < lo[k] || o[k] > lo[k] + 1) a = 1, b = 0;
          continue;
        }
        long double e0 = (lo[k] - o[k]) / d[k], e1 = (lo[k] + 1 - o[k]) / d[k];
        if (e0 > e1) std::swap(e0, e1);
        a = std::max(a, e0);
        b = std::min(b, e1);
      }
      if (a > b || a >= best.t) continue;
      const long double z00 = dsm.node(i, j), z10 = dsm.node(i + 1, j), z01 = dsm.node(i, j + 1), z11 = dsm.node(i + 1, j + 1);
      if (std::isnan(z00) || std::isnan(z10) || std::isnan(z01) || std::isnan(z11)) {
        best = {CastStatus::kNoData, static_cast<double>(a)};
        continue;
      }
      // z_ray(t) − z_patch(u(t), v(t)) = 0 with u = ox + t dx − i, v = oy + t dy − j.
      const long double u0 = ox - i, v0 = oy - j;
      const long double B = z10 - z00, C = z01 - z00, E = z00 - z10 - z01 + z11;
      const long double qa = E * dx * dy;
      const long double qb = B * dx + C * dy + E * (u0 * dy + v0 * dx) - dz;
      const long double qc = z00 + B * u0 + C * v0 + E * u0 * v0 - oz;
      auto f = [&](long double t) { return (qa * t + qb) * t + qc; };  // ≥ 0: on or below
      long double root = -1;
      if (f(a) >= 0) {
        root = a;
      } else if (std::fabs(qa) < 1e-18L) {
        if (qb != 0) {
          const long double s = -qc / qb;
          if (s >= a && s <= b) root = s;
        }
      } else {
        const long double disc = qb * qb - 4 * qa * qc;
        if (disc >= 0) {
          // The cancellation-free pair of roots.
          const long double q = -0.5L * (qb + (qb >= 0 ? std::sqrt(disc) : -std::sqrt(disc)));
          const long double s1 = q / qa, s2 = q != 0 ? qc / q : s1;
          for (const long double s : {std::min(s1, s2), std::max(s1, s2)}) {
            if (s >= a - 1e-12L && s <= b + 1e-12L) {
              root = std::clamp(s, a, b);
              break;
            }
          }
        }
      }
      if (root >= 0 && root < best.t) best = {CastStatus::kHit, static_cast<double>(root)};
    }
  }
  // Entering the grid (or the layer below the DSM's top) already under the surface: what lies
  // before is unknown.
  long double t_start = t_lo;
  const long double o2[2] = {ox, oy}, d2[2] = {dx, dy}, hi2[2] = {dsm.width() - 1.0L, dsm.height() - 1.0L};
  for (int k = 0; k < 2; ++k) {
    if (d2[k] != 0) t_start = std::max(t_start, std::min(-o2[k] / d2[k], (hi2[k] - o2[k]) / d2[k]));
  }
  if (best.status == CastStatus::kHit && t_start > 0 && best.t <= t_start + 1e-12L) best.status = CastStatus::kNoData;
  if (best.status == CastStatus::kMiss) best.t = 0;
  return best;
}

// A rough 41 x 37 surface (five blocks by four and a part) with two holes.
Dsm rough_dsm() {
  const int w = 41, h = 37;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> rough(-2, 2);
  std::vector<float> z(static_cast<std::size_t>(w * h));
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) z[static_cast<std::size_t>(j * w + i)] = 10 + 4 * std::sin(0.3 * i) * std::cos(0.2 * j) + rough(rng);
  }
  z[static_cast<std::size_t>(20 * w + 17)] = std::numeric_limits<float>::quiet_NaN();
  z[static_cast<std::size_t>(5 * w + 33)] = std::numeric_limits<float>::quiet_NaN();
  return *Dsm::from_grid(w, h, 0, 0, 1, 1, std::move(z));
}

TEST(RayCaster, AgreesWithBruteForceInEveryDirection) {
  // Rays chosen to hit the traversal's edge cases: along grid lines and block boundaries,
  // through block corners, axis-aligned, horizontal, rising, from outside the grid and ending
  // inside it.
  const Dsm dsm = rough_dsm();
  const int w = dsm.width(), h = dsm.height();
  std::mt19937 rng(5);
  const RayCaster caster(dsm);
  std::uniform_real_distribution<double> px(-10, w + 10), py(-10, h + 10), pz(0, 30), dir(-1, 1);
  std::uniform_int_distribution<int> grid_x(0, w - 1), grid_y(0, h - 1), kind(0, 7);
  int checked = 0, hits = 0, holes = 0;
  for (int k = 0; k < 4000; ++k) {
    Eigen::Vector3d o(px(rng), py(rng), pz(rng)), d(dir(rng), dir(rng), dir(rng) - 0.3);
    switch (kind(rng)) {
      case 0: o.x() = grid_x(rng); break;                       // on a grid line
      case 1: o.y() = 8 * (grid_y(rng) / 8); d.y() = 0; break;  // along a block boundary
      case 2: o.head<2>() = Eigen::Vector2d(8, 16); d.x() = d.y() = 0.5; break;  // through block corners
      case 3: d.x() = 0; break;                                  // axis-aligned in plan
      case 4: d.z() = 0; break;                                  // horizontal
      case 5: d.z() = std::fabs(d.z()) * 0.2; break;             // rising
      case 6: d.x() = d.y() = 0; d.z() = -1; break;              // straight down
      default: break;
    }
    if (d.norm() < 1e-3) continue;
    const Ray r{o, d.normalized()};
    const CastResult got = caster.cast(r, 200);
    if (got.status == CastStatus::kOriginBelowSurface) continue;
    const Reference ref = brute_force(dsm, r, 200);
    ++checked;
    // Where the ray starts inside the grid below the surface RayCaster says so first; the
    // brute force sees that as a hit at t = 0.
    ASSERT_EQ(got.status, ref.status) << "ray " << k << " from " << o.transpose() << " along " << r.direction.transpose() << ": t "
                                      << got.range << " vs " << ref.t;
    if (got.status == CastStatus::kHit || got.status == CastStatus::kNoData) {
      // Ten nanometres: the brute force solves in long double, the caster in double.
      EXPECT_NEAR(got.range, ref.t, 1e-8) << "ray " << k;
      (got.status == CastStatus::kHit ? hits : holes) += 1;
    }
  }
  EXPECT_GT(checked, 3000);
  EXPECT_GT(hits, 700);
  EXPECT_GT(holes, 5);
}

TEST(RayCaster, BundlesAgreeWithBruteForceAndWithRaysCastAlone) {
  // Bundles of rays from one point, as narrow as a tile of pixels and as wide as half a
  // radian, from above, inside and outside the grid; some bundles carry strays: rays from
  // another origin (cast alone), along the other major axis or the other way (bundles of
  // their own), straight down (decided at set-up).
  const Dsm dsm = rough_dsm();
  const RayCaster caster(dsm);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> px(-10, dsm.width() + 10), py(-10, dsm.height() + 10), pz(5, 40), unit(-1, 1);
  std::uniform_int_distribution<int> size(1, 200), kind(0, 5);
  const double spreads[] = {1e-4, 1e-3, 1e-2, 0.1, 0.5};
  int rays_checked = 0, hits = 0, holes = 0, strays = 0;
  for (int b = 0; b < 300; ++b) {
    const Eigen::Vector3d o(px(rng), py(rng), pz(rng));
    const Eigen::Vector3d axis = Eigen::Vector3d(unit(rng), unit(rng), unit(rng) - 0.5).normalized();
    const double spread = spreads[b % 5];
    std::vector<Ray> rays;
    const int n = size(rng);
    for (int k = 0; k < n; ++k) {
      Eigen::Vector3d d = (axis + spread * Eigen::Vector3d(unit(rng), unit(rng), unit(rng))).normalized();
      Eigen::Vector3d from = o;
      if (k > 0 && kind(rng) == 0) {
        switch (kind(rng)) {
          case 0: from.x() += 1e-7; break;              // another origin
          case 1: d = {d.y(), d.x(), d.z()}; break;     // the other major axis, mostly
          case 2: d = {0, 0, -1}; break;                // straight down
          default: d = -d; break;                       // the other way
        }
        ++strays;
      }
      rays.push_back({from, d});
    }
    std::vector<CastResult> got(rays.size());
    caster.cast_bundle(rays, 200, got);
    for (std::size_t k = 0; k < rays.size(); ++k) {
      const CastResult alone = caster.cast(rays[k], 200);
      ASSERT_EQ(got[k].status, alone.status) << "bundle " << b << " ray " << k;
      EXPECT_NEAR(got[k].range, alone.range, 1e-9) << "bundle " << b << " ray " << k;
      if (got[k].status == CastStatus::kOriginBelowSurface) continue;
      const Reference ref = brute_force(dsm, rays[k], 200);
      ASSERT_EQ(got[k].status, ref.status) << "bundle " << b << " ray " << k << ": t " << got[k].range << " vs " << ref.t;
      if (got[k].status == CastStatus::kHit || got[k].status == CastStatus::kNoData) {
        EXPECT_NEAR(got[k].range, ref.t, 1e-8) << "bundle " << b << " ray " << k;
        (got[k].status == CastStatus::kHit ? hits : holes) += 1;
      }
      ++rays_checked;
    }
  }
  std::printf("%d rays in bundles: %d hits, %d over holes, %d strays\n", rays_checked, hits, holes, strays);
  EXPECT_GT(rays_checked, 20000);
  EXPECT_GT(hits, 4000);
  EXPECT_GT(holes, 20);
  EXPECT_GT(strays, 1000);
}

// Rays whose span is a single point (no range, starting on the surface) meet it there, in a
// bundle as alone.
TEST(RayCaster, BundleOfRaysWithoutRange) {
  const Dsm dsm = tilted_plane(50, 2, 0, 0);
  const RayCaster caster(dsm);
  const Eigen::Vector3d o(10.5, 20.25, 2.0);
  const std::vector<Ray> rays{{o, Eigen::Vector3d(1, 0.2, -0.3).normalized()}, {o, Eigen::Vector3d(1, 0.3, -0.2).normalized()}};
  std::vector<CastResult> got(rays.size());
  caster.cast_bundle(rays, 0, got);
  for (std::size_t k = 0; k < rays.size(); ++k) {
    const CastResult alone = caster.cast(rays[k], 0);
    EXPECT_EQ(alone.status, CastStatus::kHit) << k;
    EXPECT_EQ(got[k].status, alone.status) << k;
    EXPECT_EQ(got[k].range, 0.0) << k;
  }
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
  // 16 x 16 tiles of pixels cast as bundles, as the lookup table does: the same answers as
  // ray by ray, and the walk over the open part of the scene is shared.
  CastStats alone_work, bundle_work;
  int tile_rays = 0;
  double worst_bundle = 0;
  for (int t = 0; t < 40; ++t) {
    const int u0 = static_cast<int>(u(rng)) / 16 * 16, v0 = static_cast<int>(v(rng)) / 16 * 16;
    std::vector<Ray> tile;
    for (int dv = 0; dv < 16 && v0 + dv < cam.height(); ++dv) {
      for (int du = 0; du < 16 && u0 + du < cam.width(); ++du) tile.push_back(cam.ray_through({u0 + du + 0.0, v0 + dv + 0.0}));
    }
    std::vector<CastResult> got(tile.size());
    caster.cast_bundle(tile, 500, got, &bundle_work);
    for (std::size_t k = 0; k < tile.size(); ++k) {
      const CastResult alone = caster.cast_between(tile[k], 0, 500, &alone_work);
      ASSERT_EQ(got[k].status, alone.status) << c.name << " tile " << t << " ray " << k;
      worst_bundle = std::max(worst_bundle, std::fabs(got[k].range - alone.range));
      ++tile_rays;
    }
  }
  EXPECT_LT(worst_bundle, 1e-9);
  EXPECT_LT(bundle_work.iterations, alone_work.iterations / 2) << "the bundle shares the walk";
  std::printf("%s: %d hits; worst error exact %.2e m, seed march %.3f m; tiles: %.1f steps a ray alone, %.1f in bundles\n", c.name,
              hits, worst_exact, worst_march, static_cast<double>(alone_work.iterations) / tile_rays,
              static_cast<double>(bundle_work.iterations) / tile_rays);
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
