#include <random>

#include <gtest/gtest.h>

#include "common/geometry/camera.hpp"

namespace livemap::geo {
namespace {

CameraModel pets_like() {
  // The PETS View_001 numbers of config/cameras/pets-view001.yaml, with tangential terms and skew added.
  Rigid3 pose;
  pose.rotation << 0.569578671428, -0.820312352693, -0.051650567017, -0.261607765988, -0.121356256702,
      -0.957514509412, 0.779192860483, 0.558892031593, -0.283722017462;
  pose.translation << 0.82873214225, -3.1754796051, 35.469298547;
  return CameraModel(768, 576, {1185.0013, 1194.6061, 324.2215, 282.5665, 0.7}, {-0.15772, 0.074627, -0.047081, 0.001, -0.0007}, pose);
}

TEST(CameraModel, UndistortInvertsDistortAcrossTheImage) {
  const CameraModel cam = pets_like();
  double worst = 0;
  for (int v = 0; v < cam.height(); v += 16) {
    for (int u = 0; u < cam.width(); u += 16) {
      const Eigen::Vector2d uv(u, v);
      const Eigen::Vector2d back = cam.normalised_to_pixel(cam.distort(cam.undistort(cam.pixel_to_normalised(uv))));
      worst = std::max(worst, (back - uv).norm());
    }
  }
  EXPECT_LT(worst, 1e-9) << "pixels";
}

TEST(CameraModel, RaysPassThroughThePointsTheyCameFrom) {
  const CameraModel cam = pets_like();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-15, 25), z(0, 3);
  int in_view = 0;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    const auto uv = cam.project(p);
    if (!uv || uv->x() < 0 || uv->y() < 0 || uv->x() > cam.width() || uv->y() > cam.height()) continue;
    ++in_view;
    const Ray r = cam.ray_through(*uv);
    const double t = (p - r.origin).dot(r.direction);
    EXPECT_GT(t, 0);
    EXPECT_LT((r.at(t) - p).norm(), 1e-7 * t) << "ray misses its point";
  }
  EXPECT_GT(in_view, 100);
}

TEST(CameraModel, CentreAndBehindTheCamera) {
  const CameraModel cam = pets_like();
  const Eigen::Vector3d c = cam.centre_in_site();
  EXPECT_NEAR(c.x(), -28.940, 1e-3);
  EXPECT_NEAR(c.y(), -19.529, 1e-3);
  EXPECT_NEAR(c.z(), 7.066, 1e-3);
  const Eigen::Vector3d forward = cam.cam_from_site().rotation.row(2).transpose();
  EXPECT_FALSE(cam.project(c - 5.0 * forward)) << "points behind the camera have no pixel";
  EXPECT_TRUE(cam.project(c + 5.0 * forward));
}

TEST(LookAt, BuildsARightHandedLevelCamera) {
  auto pose = look_at({0, 0, 10}, {0, 20, 0});
  ASSERT_TRUE(pose);
  EXPECT_NEAR(pose->rotation.determinant(), 1.0, 1e-12);
  const CameraModel cam(640, 480, {500, 500, 320, 240, 0}, {}, *pose);
  const auto centre_px = cam.project({0, 20, 0});
  ASSERT_TRUE(centre_px);
  EXPECT_NEAR(centre_px->x(), 320, 1e-9);
  EXPECT_NEAR(centre_px->y(), 240, 1e-9);
  EXPECT_GT(cam.project({1, 20, 0})->x(), 320) << "east is to the right when looking north";
  EXPECT_GT(cam.project({0, 15, 0})->y(), 240) << "nearer ground is lower in the image";
  EXPECT_FALSE(look_at({0, 0, 10}, {0, 0, 0})) << "straight down has no level orientation";
}

}  // namespace
}  // namespace livemap::geo
