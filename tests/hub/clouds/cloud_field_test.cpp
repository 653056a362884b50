// The cloud field on synthetic skies with known truth: the thin-plate spline, advection,
// uncertainty, districts, and — the figure of issue 8 — how well the field reproduces a
// held-out sky camera compared with the nearest camera and the global mean.
#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "hub/clouds/cloud_service.hpp"
#include "hub/store/store.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub::clouds {
namespace {

TEST(ThinPlateSpline, InterpolatesExactlyWithoutSmoothingAndReproducesPlanes) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pos(-5000, 5000);
  std::vector<DensitySample> bumpy, plane;
  for (int i = 0; i < 40; ++i) {
    const Eigen::Vector2d p(pos(rng), pos(rng));
    bumpy.push_back({p, 0.5 + 0.4 * std::sin(p.x() / 1500) * std::cos(p.y() / 2000)});
    plane.push_back({p, 0.3 + 2e-5 * p.x() - 1e-5 * p.y()});
  }
  auto exact = ThinPlateSpline::fit(bumpy, {.smoothing = 0});
  ASSERT_TRUE(exact) << exact.error().message;
  for (const auto& s : bumpy) EXPECT_NEAR((*exact)(s.position_m), s.density, 1e-6);
  // The degree-one polynomial carries a plane exactly, even with smoothing.
  auto flat = ThinPlateSpline::fit(plane, {.smoothing = 0.5});
  ASSERT_TRUE(flat);
  for (const Eigen::Vector2d& q : {Eigen::Vector2d(0, 0), Eigen::Vector2d(3000, -4000), Eigen::Vector2d(9000, 9000)}) {
    EXPECT_NEAR((*flat)(q), 0.3 + 2e-5 * q.x() - 1e-5 * q.y(), 1e-6);
  }
  // Smoothing pulls noisy samples towards the trend instead of through every one.
  auto smooth = ThinPlateSpline::fit(bumpy, {.smoothing = 1.0});
  ASSERT_TRUE(smooth);
  double residual = 0;
  for (const auto& s : bumpy) residual += std::fabs((*smooth)(s.position_m) - s.density);
  EXPECT_GT(residual / bumpy.size(), 0.01);
  // Degenerate inputs.
  EXPECT_FALSE(ThinPlateSpline::fit({}, {}));
  auto one = ThinPlateSpline::fit({{Eigen::Vector2d(0, 0), 0.7}}, {});
  ASSERT_TRUE(one);
  EXPECT_NEAR((*one)(Eigen::Vector2d(5000, 5000)), 0.7, 1e-9);
  auto line = ThinPlateSpline::fit({{Eigen::Vector2d(0, 0), 0.2}, {Eigen::Vector2d(1000, 0), 0.4}, {Eigen::Vector2d(2000, 0), 0.6}}, {.smoothing = 0});
  ASSERT_TRUE(line) << "collinear samples fall back to a constant polynomial part";
  EXPECT_NEAR((*line)(Eigen::Vector2d(1000, 0)), 0.4, 1e-6);
  EXPECT_FALSE(ThinPlateSpline::fit({{Eigen::Vector2d(0, std::nan("")), 0.2}}, {}));
}

// A smooth random sky: a few Gaussian cloud banks on a background, moving with `v`.
struct Sky {
  struct Bank {
    Eigen::Vector2d c;
    double sigma, amp;
  };
  std::vector<Bank> banks;
  double base = 0.2;
  double operator()(const Eigen::Vector2d& p) const {
    double d = base;
    for (const auto& b : banks) d += b.amp * std::exp(-(p - b.c).squaredNorm() / (2 * b.sigma * b.sigma));
    return std::clamp(d, 0.0, 1.0);
  }
};

Sky random_sky(std::mt19937& rng) {
  std::uniform_real_distribution<double> pos(-12'000, 12'000), sigma(3000, 8000), amp(-0.3, 0.7), base(0.1, 0.5);
  Sky s;
  s.base = base(rng);
  for (int i = 0; i < 6; ++i) s.banks.push_back({{pos(rng), pos(rng)}, sigma(rng), amp(rng)});
  return s;
}

// What a sky camera at `at` reports: 17 sector samples on a 1500 m cloud base (the edge's
// layout: the zenith disc and two rings of eight out to 70°), each the truth plus noise.
SkyObservation observe(const Sky& sky, const std::string& id, const Eigen::Vector2d& at, UtcTime t, std::mt19937& rng, double noise) {
  std::normal_distribution<double> n(0, noise);
  SkyObservation o;
  o.camera_id = id;
  o.window_start = t - std::chrono::seconds(30);
  o.window = std::chrono::seconds(60);
  o.cloud_base_m = 1500;
  auto add = [&](double zen_deg, double az_deg) {
    const double r = 1500 * std::tan(zen_deg * M_PI / 180);
    const Eigen::Vector2d p = at + r * Eigen::Vector2d(std::sin(az_deg * M_PI / 180), std::cos(az_deg * M_PI / 180));
    o.samples.push_back({{p.x(), p.y()}, std::clamp(sky(p) + n(rng), 0.0, 1.0)});
  };
  add(0, 0);
  for (double zen : {35.0, 58.33}) {
    for (int s = 0; s < 8; ++s) add(zen, 22.5 + 45 * s);
  }
  double sum = 0;
  for (const auto& s : o.samples) sum += s.density;
  o.cloud_fraction = sum / o.samples.size();
  return o;
}

TEST(CloudField, ReproducesAHeldOutSkyCameraBetterThanNearestCameraOrGlobalMean) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> pos(-10'000, 10'000);
  const UtcTime t = UtcTime::from_ms(1'800'000'000'000);
  FieldOptions options;
  double mae_rbf = 0, mae_nearest = 0, mae_mean = 0;
  int n = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const Sky sky = random_sky(rng);
    std::vector<SkyObservation> cams;
    for (int c = 0; c < 6; ++c) cams.push_back(observe(sky, "sky-" + std::to_string(c), {pos(rng), pos(rng)}, t, rng, 0.05));
    for (std::size_t held = 0; held < cams.size(); ++held) {
      std::vector<SkyObservation> others;
      for (std::size_t c = 0; c < cams.size(); ++c) {
        if (c != held) others.push_back(cams[c]);
      }
      const auto samples = advected_samples(others, t, options);
      auto spline = ThinPlateSpline::fit(samples, options.spline);
      ASSERT_TRUE(spline);
      double global = 0;
      for (const auto& s : samples) global += s.density;
      global /= samples.size();
      // The nearest other camera's cover (the zenith sample marks where a camera stands).
      const Eigen::Vector2d here(cams[held].samples[0].position_in_site_m.x, cams[held].samples[0].position_in_site_m.y);
      const SkyObservation* nearest = nullptr;
      double best = 1e300;
      for (const auto& o : others) {
        const double dd = (Eigen::Vector2d(o.samples[0].position_in_site_m.x, o.samples[0].position_in_site_m.y) - here).norm();
        if (dd < best) {
          best = dd;
          nearest = &o;
        }
      }
      for (const auto& s : cams[held].samples) {
        const Eigen::Vector2d p(s.position_in_site_m.x, s.position_in_site_m.y);
        const double truth = sky(p);
        mae_rbf += std::fabs(std::clamp((*spline)(p), 0.0, 1.0) - truth);
        mae_nearest += std::fabs(nearest->cloud_fraction - truth);
        mae_mean += std::fabs(global - truth);
        ++n;
      }
    }
  }
  mae_rbf /= n;
  mae_nearest /= n;
  mae_mean /= n;
  std::printf("held-out sky camera MAE: thin-plate field %.4f, nearest camera %.4f, global mean %.4f (%d samples)\n", mae_rbf,
              mae_nearest, mae_mean, n);
  EXPECT_LT(mae_rbf, 0.85 * mae_nearest);
  EXPECT_LT(mae_rbf, 0.85 * mae_mean);
}

TEST(CloudField, AdvectsSamplesWithTheMedianMotionAndGrowsUncertaintyWithDistance) {
  std::mt19937 rng(7);
  Sky sky;
  sky.base = 0.1;
  sky.banks.push_back({{0, 0}, 2000, 0.8});
  const UtcTime t = UtcTime::from_ms(1'800'000'000'000);
  std::vector<SkyObservation> cams = {observe(sky, "a", {0, 0}, t, rng, 0), observe(sky, "b", {6000, 0}, t, rng, 0),
                                      observe(sky, "c", {0, 6000}, t, rng, 0)};
  cams[0].cloud_velocity_mps = {10, 0};
  cams[1].cloud_velocity_mps = {12, 0};
  cams[2].cloud_velocity_mps = {0, 0};  // not measured: left out of the median
  EXPECT_NEAR(common_velocity(cams)->x(), 11, 1e-9);
  auto grid = grid_around({{0, 0}, {6000, 6000}}, 5000, 200);
  ASSERT_TRUE(grid);
  EXPECT_EQ(std::fmod(grid->x0_m, 200.0), 0.0);
  FieldOptions options;
  options.spline.smoothing = 0.001;
  auto now = interpolate(cams, *grid, t, options);
  ASSERT_TRUE(now) << now.error().message;
  EXPECT_EQ(now->cameras, 3);
  EXPECT_EQ(now->samples, 51);
  // Ten minutes later the bank has moved 6.6 km east with the clouds.
  auto later = interpolate(cams, *grid, t + std::chrono::minutes(10), options);
  ASSERT_TRUE(later);
  EXPECT_GT(now->at({0, 0}), now->at({6600, 0}));
  EXPECT_NEAR(later->at({6600, 0}), now->at({0, 0}), 0.05);
  // Uncertainty: smallest on the samples, prior far away.
  const auto& u = options.uncertainty;
  std::size_t at_camera = 0, far_corner = 0;
  double best = 1e300;
  for (int r = 0; r < grid->height; ++r) {
    for (int c = 0; c < grid->width; ++c) {
      if (const double d = grid->centre(c, r).norm(); d < best) {
        best = d;
        at_camera = static_cast<std::size_t>(r) * grid->width + c;
      }
    }
  }
  far_corner = static_cast<std::size_t>(grid->height - 1) * grid->width;  // south-west corner
  EXPECT_LT(now->sd[at_camera], u.sample_sd + 0.05);  // the nearest cell centre is up to 141 m off
  EXPECT_GT(now->sd[far_corner], now->sd[at_camera] + 0.1);
  EXPECT_LE(now->sd[far_corner], u.prior_sd + 1e-6);
  // Observations past the age limit are left out.
  auto stale = interpolate(cams, *grid, t + std::chrono::hours(2), options);
  ASSERT_FALSE(stale);
  EXPECT_EQ(stale.error().code, ErrorCode::kNotFound);
}

TEST(CloudField, DistrictCoverAveragesTheCellsInside) {
  Field f;
  f.grid = {0, 0, 100, 10, 10};
  f.density.assign(100, 0.2f);
  f.sd.assign(100, 0.1f);
  for (int r = 0; r < 5; ++r) {
    for (int c = 0; c < 10; ++c) f.density[static_cast<std::size_t>(r) * 10 + c] = 0.8f;  // northern half
  }
  const District north{"n", "North", {{0, 500}, {1000, 500}, {1000, 1000}, {0, 1000}, {0, 500}}};
  const District south{"s", "South", {{0, 0}, {1000, 0}, {1000, 500}, {0, 500}, {0, 0}}};
  const District tiny{"t", "Tiny", {{610, 610}, {640, 610}, {640, 640}, {610, 640}, {610, 610}}};
  EXPECT_NEAR(district_cover(f, north).cover, 0.8, 1e-6);
  EXPECT_EQ(district_cover(f, north).cells, 50);
  EXPECT_NEAR(district_cover(f, south).cover, 0.2, 1e-6);
  EXPECT_EQ(district_cover(f, tiny).cells, 0);
  EXPECT_NEAR(district_cover(f, tiny).cover, 0.8, 1e-6);
}

TEST(CloudField, StoredFieldRoundTripsThroughSqliteOnDisk) {
  test::TempDir dir;
  FakeClock clock(UtcTime::from_ms(1'800'000'000'000));
  auto store = open_sqlite_store({.path = dir.path() / "hub.sqlite3"}, clock);
  ASSERT_TRUE(store) << store.error().message;
  ASSERT_TRUE((*store)->start());
  Field f;
  f.t = clock.utc_now();
  f.grid = {-1000, -2000, 250, 4, 3};
  for (int i = 0; i < 12; ++i) {
    f.density.push_back(i / 11.0f);
    f.sd.push_back(0.1f + i / 100.0f);
  }
  f.cameras = 2;
  f.samples = 34;
  f.velocity_mps = {3, -1};
  ASSERT_TRUE((*store)->put(to_stored(f)));
  StoredCloudField broken = to_stored(f);
  broken.sd.pop_back();
  EXPECT_FALSE((*store)->put(broken));
  ASSERT_TRUE((*store)->flush());
  EXPECT_FALSE(*(*store)->cloud_field_at(f.t - std::chrono::seconds(1)));
  auto back = (*store)->cloud_field_at(f.t + std::chrono::hours(1));
  ASSERT_TRUE(back && *back);
  const Field g = from_stored(**back);
  EXPECT_EQ(g.t, f.t);
  EXPECT_EQ(g.grid.width, 4);
  EXPECT_DOUBLE_EQ(g.grid.y0_m, -2000);
  for (std::size_t i = 0; i < 12; ++i) {
    EXPECT_NEAR(g.density[i], f.density[i], 0.5 / 255 + 1e-6);
    EXPECT_NEAR(g.sd[i], f.sd[i], 0.5 / 255 + 1e-6);
  }
  EXPECT_EQ(g.samples, 34);
  EXPECT_DOUBLE_EQ(g.velocity_mps.x(), 3);
  (*store)->stop();
}

}  // namespace
}  // namespace livemap::hub::clouds
