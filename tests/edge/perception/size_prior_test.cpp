// The size check through the real PETS View_001 calibration: walkers rendered at 1.5-1.9 m
// pass everywhere in view; a box of a 0.5 m or 3.5 m "person", a 3 m wide one, a sliver cut by
// the image's side and a foot off the ground are refused, each for its own reason. With a
// homography calibration only the width on the ground is checked.
#include <gtest/gtest.h>

#include "common/config/livemap_config.hpp"
#include "common/geometry/raycast.hpp"
#include "edge/perception/size_prior.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

class SizePriorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto c = config::load_camera(test::source_dir() / "config/cameras/pets-view001.yaml", {});
    ASSERT_TRUE(c) << c.error().message;
    auto cam = geo::CameraModel::from_config(*c);
    ASSERT_TRUE(cam);
    camera = *cam;
    lut = geo::GeoLut::build(camera, geo::each_ray([](const geo::Ray& r) { return geo::cast_plane(r, 0.0, 500); }), 2);
  }
  // The box of an upright object h tall and w wide standing at ground point p.
  std::optional<Detection> box(const Eigen::Vector2d& p, double h, double w, ObjectClass c = ObjectClass::kPerson) const {
    const auto foot = camera.project({p.x(), p.y(), 0});
    const auto head = camera.project({p.x(), p.y(), h});
    if (!foot || !head) return std::nullopt;
    const double hp = foot->y() - head->y(), wp = hp * w / h;
    Detection d;
    d.box = {foot->x() - wp / 2, head->y(), wp, hp};
    d.object_class = c;
    d.confidence = 0.9;
    return d;
  }
  geo::CameraModel camera;
  geo::GeoLut lut;
};

TEST_F(SizePriorTest, RealWalkersPassAndImpossibleBoxesAreRefusedByReason) {
  const SizePrior prior(&camera, lut, {768, 576});
  int checked = 0;
  for (double x = -16; x <= -2; x += 2) {
    for (double y = -14; y <= 8; y += 2) {
      for (const double h : {1.5, 1.7, 1.9}) {
        auto d = box({x, y}, h, 0.6);
        if (!d || d->box.left < 3 || d->box.top < 3 || d->box.left + d->box.width > 765 || d->box.top + d->box.height > 575) continue;
        EXPECT_EQ(prior.check(*d), SizeVerdict::kPlausible) << "walker " << h << " m at " << x << ", " << y;
        ++checked;
        // Its expected height in pixels is the box's own.
        const auto hp = prior.expected_height_px(d->box.left + d->box.width / 2 - 0.5, d->box.top + d->box.height - 0.5, h);
        ASSERT_TRUE(hp);
        EXPECT_NEAR(*hp, d->box.height, 0.02 * d->box.height + 0.6);
      }
    }
  }
  EXPECT_GT(checked, 150);
  const Eigen::Vector2d at(-9, -3);
  EXPECT_EQ(prior.check(*box(at, 0.5, 0.3)), SizeVerdict::kTooShort);
  EXPECT_EQ(prior.check(*box(at, 3.5, 0.6)), SizeVerdict::kTooTall);
  EXPECT_EQ(prior.check(*box(at, 1.7, 3.0)), SizeVerdict::kTooWide);
  EXPECT_EQ(prior.check(*box(at, 1.7, 0.1)), SizeVerdict::kTooNarrow);
  // The same 3 m wide, 1.7 m tall box is a plausible car.
  EXPECT_EQ(prior.check(*box(at, 1.7, 3.0, ObjectClass::kCar)), SizeVerdict::kPlausible);
  // A walker entering at the right edge: a sliver of her, 0.12 as wide as tall, is a partial view.
  auto whole = box(at, 1.7, 0.6);
  Detection sliver = *whole;
  sliver.box.width = 0.12 * whole->box.height;
  sliver.box.left = 768 - sliver.box.width;
  EXPECT_EQ(prior.check(sliver), SizeVerdict::kCutByBorder);
  // Half of her in view is still a (cut) walker: a whole one is at least 0.2 as wide as tall.
  Detection half = sliver;
  half.box.width = whole->box.height * 0.3;
  half.box.left = 768 - half.box.width;
  EXPECT_EQ(prior.check(half), SizeVerdict::kPlausible);

  std::vector<Detection> all = {*whole, *box(at, 3.5, 0.6), sliver};
  SizeVerdictCounts dropped{};
  prior.apply(all, &dropped);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(dropped[static_cast<std::size_t>(SizeVerdict::kTooTall)], 1u);
  EXPECT_EQ(dropped[static_cast<std::size_t>(SizeVerdict::kCutByBorder)], 1u);
}

TEST_F(SizePriorTest, AHomographyChecksTheGroundWidthOnly) {
  const SizePrior prior(nullptr, lut, {768, 576});
  const Eigen::Vector2d at(-9, -3);
  EXPECT_EQ(prior.check(*box(at, 3.5, 0.6)), SizeVerdict::kPlausible) << "no pose: no height";
  EXPECT_EQ(prior.check(*box(at, 1.7, 3.0)), SizeVerdict::kTooWide);
  EXPECT_FALSE(prior.expected_height_px(400, 300, 1.7));
  const auto w = prior.ground_width_m(400, 300, 30);
  ASSERT_TRUE(w);
  EXPECT_GT(*w, 0.3);
  EXPECT_LT(*w, 2.0);
}

}  // namespace
}  // namespace livemap::edge
