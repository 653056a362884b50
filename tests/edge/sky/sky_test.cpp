// Sky analysis against real all-sky images: WSISEG's 24 annotated images (cloud 255, clear
// sky 100, undefined 0). The forest is scored by 6-fold cross-validation (trained on 20
// images, scored on the other 4), so no image it is scored on was seen in training; the
// fixed NBRR threshold, tuned on all 24, is the baseline measured in the same run.
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ml.hpp>

#include "edge/sky/sky_analyzer.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge::sky {
namespace {

const std::filesystem::path& wsiseg() {
  static const std::filesystem::path p = test::shared_data("sky/wsiseg");
  return p;
}

struct Wsiseg {
  std::vector<NamedAnnotatedImage> images;
  cv::Mat valid;
  SkyGeometry geometry;
};

const Wsiseg& data() {
  static const Wsiseg d = [] {
    auto images = load_annotated(wsiseg() / "images", wsiseg() / "annotation");
    EXPECT_TRUE(images) << images.error().message;
    cv::Mat valid = cv::imread((wsiseg() / "mask_cam.png").string(), cv::IMREAD_GRAYSCALE);
    auto model = fisheye_from_mask(valid);
    EXPECT_TRUE(model);
    return Wsiseg{std::move(*images), valid, SkyGeometry::fisheye(*model, valid.size())};
  }();
  return d;
}

TEST(SkyGeometry, FisheyeFittedToTheWsisegMaskLooksUpWithEastLeft) {
  const Wsiseg& d = data();
  ASSERT_EQ(d.images.size(), 24u);
  const SkyGeometry& g = d.geometry;
  auto model = fisheye_from_mask(d.valid);
  ASSERT_TRUE(model);
  EXPECT_NEAR(model->centre_px.x, 234.4, 1.0);
  EXPECT_NEAR(model->centre_px.y, 225.9, 1.0);
  EXPECT_NEAR(model->radius_px.x, 219, 1.0);
  EXPECT_NEAR(model->radius_px.y, 205.5, 1.0);
  const int cx = cvRound(model->centre_px.x), cy = cvRound(model->centre_px.y);
  EXPECT_LT(g.zenith().at<float>(cy, cx), 0.01);
  // Half way to the circle is 45° from the zenith; above the centre is north, left is east.
  const int up = cvRound(cy - model->radius_px.y / 2), left = cvRound(cx - model->radius_px.x / 2);
  EXPECT_NEAR(g.zenith().at<float>(up, cx) * 180 / M_PI, 45, 0.5);
  EXPECT_NEAR(g.azimuth().at<float>(up, cx) * 180 / M_PI, 0, 1.0);
  EXPECT_NEAR(g.azimuth().at<float>(cy, left) * 180 / M_PI, 90, 1.0);
  EXPECT_TRUE(std::isnan(g.zenith().at<float>(2, 2))) << "a corner pixel sees no sky";
  // A ray 45° from the zenith meets a plane 1500 m up 1500 m away, here to the east.
  auto east = g.on_plane(left, cy, 1500, 80);
  ASSERT_TRUE(east);
  EXPECT_NEAR(east->x, 1500, 20);
  EXPECT_NEAR(east->y, 0, 20);
  EXPECT_FALSE(g.on_plane(cx - model->radius_px.x * 0.95, cy, 1500, 80)) << "85° is beyond the plane limit";
  cv::Mat empty = cv::Mat::zeros(10, 10, CV_8U);
  EXPECT_FALSE(fisheye_from_mask(empty));
}

TEST(SkyGeometry, CalibratedTiltedCameraLooksWhereItsPosePoints) {
  // A pinhole camera at the site origin looking north and up, 63.4° above the horizon.
  auto pose = geo::look_at({0, 0, 0}, {0, 1000, 2000});
  ASSERT_TRUE(pose) << pose.error().message;
  const geo::CameraModel cam(640, 480, {500, 500, 319.5, 239.5, 0}, {}, *pose);
  const SkyGeometry g = SkyGeometry::calibrated(cam);
  const double zen = g.zenith().at<float>(240, 320) * 180 / M_PI;
  EXPECT_NEAR(zen, 90 - std::atan2(2000, 1000) * 180 / M_PI, 0.2);
  EXPECT_NEAR(g.azimuth().at<float>(240, 320) * 180 / M_PI, 0, 0.5);
  // The image's right side looks east: azimuths grow from left to right.
  const double left = g.azimuth().at<float>(240, 100), right = g.azimuth().at<float>(240, 540);
  EXPECT_GT(std::remainder(right - left, 2 * M_PI), 0);
  auto p = g.on_plane(319.5, 239.5, 1000, 85);
  ASSERT_TRUE(p);
  EXPECT_NEAR(p->x, 0, 2);
  EXPECT_NEAR(p->y, 500, 3);  // 1000 m · tan(26.6°)
}

TEST(SkyGeometry, LensCircleIsFoundInImagesWithoutAMask) {
  const Wsiseg& d = data();
  double sum = 0;
  for (const auto& im : d.images) {
    const cv::Mat est = estimate_valid_mask(im.image.bgr);
    ASSERT_FALSE(est.empty()) << im.name;
    const double iou = cv::countNonZero(est & d.valid) / static_cast<double>(cv::countNonZero(est | d.valid));
    EXPECT_GT(iou, 0.85) << im.name << ": IoU with WSISEG's mask_cam.png";
    sum += iou;
  }
  // Better than the ellipse inscribed in the frame (IoU about 0.83), short of a measured mask.
  std::printf("estimated lens circle: mean IoU %.3f with mask_cam.png\n", sum / d.images.size());
  EXPECT_GT(sum / d.images.size(), 0.92);
  EXPECT_TRUE(estimate_valid_mask(cv::Mat(100, 100, CV_8UC3, cv::Scalar(0, 0, 0))).empty());
}

TEST(SkyAnalysis, OktaRoundsToTheNearestEighth) {
  EXPECT_EQ(okta_from_fraction(0.0), 0);
  EXPECT_EQ(okta_from_fraction(0.06), 0);
  EXPECT_EQ(okta_from_fraction(0.07), 1);
  EXPECT_EQ(okta_from_fraction(0.5), 4);
  EXPECT_EQ(okta_from_fraction(0.95), 8);
  EXPECT_EQ(okta_from_fraction(1.5), 8);
}

TEST(SkyAnalysis, SunIsFoundAndLeftOutOfTheScoredSky) {
  const Wsiseg& d = data();
  // ASC100-1006_065 is a clear sky with the sun high in the frame.
  const auto it = std::find_if(d.images.begin(), d.images.end(), [](const auto& i) { return i.name == "ASC100-1006_065.png"; });
  ASSERT_NE(it, d.images.end());
  SkyAnalyzer a(d.geometry, d.valid, std::make_unique<ThresholdClassifier>());
  auto r = a.analyze(it->image.bgr);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_TRUE(r->sun);
  // The annotation leaves the sun undefined: its centre must be an undefined pixel.
  EXPECT_EQ(it->image.annotation.at<uint8_t>(cvRound(r->sun->centre_px.y), cvRound(r->sun->centre_px.x)), 0);
  EXPECT_EQ(r->sky.at<uint8_t>(cvRound(r->sun->centre_px.y), cvRound(r->sun->centre_px.x)), 0);
  EXPECT_LT(r->sky_pixels, cv::countNonZero(d.valid));
  // Sectors: one zenith disc and two rings of eight.
  ASSERT_EQ(r->sectors.size(), 17u);
  int in_sectors = 0;
  for (const auto& s : r->sectors) in_sectors += s.valid_pixels;
  EXPECT_GT(in_sectors, r->sky_pixels / 2);
  EXPECT_FALSE(a.analyze(cv::Mat(100, 100, CV_8UC3)));
}

TEST(CloudForest, FlattenedTreesVoteLikeOpenCv) {
  const Wsiseg& d = data();
  std::vector<AnnotatedImage> train;
  for (std::size_t i = 0; i < 6; ++i) train.push_back(d.images[i * 4].image);
  auto forest = ForestClassifier::train(train, d.valid, d.geometry, {.trees = 8, .samples_per_image = 1000, .working_scale = 1.0});
  ASSERT_TRUE(forest) << forest.error().message;
  ASSERT_TRUE((*forest)->source_model());
  const auto& im = d.images[1].image;
  const FeatureImage f = compute_features(im.bgr, d.valid, d.geometry, find_sun(im.bgr, d.valid, 245, 40));
  const cv::Mat p = (*forest)->probability(f);
  int disagree = 0, checked = 0;
  for (int i = 0; i < f.rows.rows; i += 97) {
    const float opencv = (*forest)->source_model()->predict(f.rows.row(i));
    disagree += (p.at<float>(i) >= 0.5f) != (opencv >= 0.5f) && std::fabs(p.at<float>(i) - 0.5f) > 1e-6f;
    ++checked;
  }
  EXPECT_GT(checked, 1000);
  EXPECT_EQ(disagree, 0);

  test::TempDir dir;
  const auto file = dir.path() / "forest.yml";
  ASSERT_TRUE((*forest)->save(file));
  auto loaded = ForestClassifier::load(file);
  ASSERT_TRUE(loaded) << loaded.error().message;
  const cv::Mat q = (*loaded)->probability(f);
  EXPECT_EQ(cv::norm(p, q, cv::NORM_INF), 0.0);

  // Broken files: clear errors, never a crash.
  test::write_file(dir.path() / "other.yml", "%YAML:1.0\n---\nformat: something-else\n");
  auto other = ForestClassifier::load(dir.path() / "other.yml");
  ASSERT_FALSE(other);
  EXPECT_NE(other.error().message.find("not a livemap sky forest"), std::string::npos);
  std::string text = test::read_file(file);
  const auto pos = text.find("left:");
  ASSERT_NE(pos, std::string::npos);
  text.replace(text.find("[", pos) + 1, 0, "-7, ");  // shift every child index
  test::write_file(dir.path() / "bad.yml", text);
  auto bad = ForestClassifier::load(dir.path() / "bad.yml");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kCorrupt) << bad.error().message;
  EXPECT_FALSE(ForestClassifier::load(dir.path() / "missing.yml"));
  // One class only cannot be trained.
  AnnotatedImage clear{d.images[0].image.bgr, cv::Mat(d.valid.size(), CV_8U, cv::Scalar(100))};
  EXPECT_FALSE(ForestClassifier::train({clear}, d.valid, d.geometry, {}));
}

TEST(CloudMask, ForestBeatsTheFixedThresholdInCrossValidationOnWsiseg) {
  const Wsiseg& d = data();
  constexpr int kFolds = 6;
  MaskScore forest_pixels, baseline_pixels;
  double forest_mae = 0, baseline_mae = 0;
  int okta_ok = 0;
  const int n = static_cast<int>(d.images.size());
  for (int fold = 0; fold < kFolds; ++fold) {
    std::vector<AnnotatedImage> train;
    for (int i = 0; i < n; ++i) {
      if (i % kFolds != fold) train.push_back(d.images[static_cast<std::size_t>(i)].image);
    }
    auto forest = ForestClassifier::train(train, d.valid, d.geometry, {});
    ASSERT_TRUE(forest) << forest.error().message;
    SkyAnalyzer learned(d.geometry, d.valid, std::move(*forest));
    SkyAnalyzer fixed(d.geometry, d.valid, std::make_unique<ThresholdClassifier>());
    for (int i = fold; i < n; i += kFolds) {
      const auto& im = d.images[static_cast<std::size_t>(i)];
      auto a = learned.analyze(im.image.bgr);
      auto b = fixed.analyze(im.image.bgr);
      ASSERT_TRUE(a && b);
      const MaskScore sa = score_mask(a->cloud_mask, im.image.annotation), sb = score_mask(b->cloud_mask, im.image.annotation);
      forest_pixels += sa;
      baseline_pixels += sb;
      forest_mae += std::fabs(a->cloud_fraction - sa.truth_fraction());
      baseline_mae += std::fabs(b->cloud_fraction - sb.truth_fraction());
      okta_ok += std::abs(a->okta - okta_from_fraction(sa.truth_fraction())) <= 1;
      std::printf("%s  truth %.3f  forest %.3f (F1 %.3f)  fixed %.3f (F1 %.3f)\n", im.name.c_str(), sa.truth_fraction(),
                  a->cloud_fraction, sa.f1(), b->cloud_fraction, sb.f1());
    }
  }
  forest_mae /= n;
  baseline_mae /= n;
  std::printf("WSISEG %d-fold: forest pixel F1 %.4f, fraction MAE %.4f, okta within 1: %d/%d; fixed threshold F1 %.4f, MAE %.4f\n", kFolds,
              forest_pixels.f1(), forest_mae, okta_ok, n, baseline_pixels.f1(), baseline_mae);
  EXPECT_GT(forest_pixels.f1(), baseline_pixels.f1() + 0.03);
  EXPECT_GE(forest_pixels.f1(), 0.94);
  EXPECT_LE(forest_mae, 0.021);
  EXPECT_LT(forest_mae, 0.6 * baseline_mae);
  EXPECT_GE(okta_ok, n - 1);  // ≥ 95% of images
}

// Shifts the clouds of a real image by a known displacement on the cloud-base plane: each
// pixel of the second frame takes the colour the first frame had at its plane point minus
// the displacement.
cv::Mat shifted_on_plane(const cv::Mat& bgr, const SkyGeometry& g, const FisheyeModel& m, cv::Point2d shift_m, double base_m) {
  cv::Mat map_x(bgr.size(), CV_32F), map_y(bgr.size(), CV_32F);
  for (int v = 0; v < bgr.rows; ++v) {
    for (int u = 0; u < bgr.cols; ++u) {
      map_x.at<float>(v, u) = static_cast<float>(u);
      map_y.at<float>(v, u) = static_cast<float>(v);
      auto p = g.on_plane(u, v, base_m, 85);
      if (!p) continue;
      const cv::Point2d q = *p - shift_m;  // where this cloud was
      const double r = std::hypot(q.x, q.y);
      const double zen = std::atan2(r, base_m), az = std::atan2(q.x, q.y);
      const double rho = zen / (m.max_zenith_deg * M_PI / 180);
      const double alpha = -az;  // east is left: azimuth = −alpha for azimuth_of_up 0
      map_x.at<float>(v, u) = static_cast<float>(m.centre_px.x + rho * m.radius_px.x * std::sin(alpha));
      map_y.at<float>(v, u) = static_cast<float>(m.centre_px.y - rho * m.radius_px.y * std::cos(alpha));
    }
  }
  cv::Mat out;
  cv::remap(bgr, out, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  return out;
}

TEST(CloudMotion, RecoversAKnownShiftOnTheCloudBase) {
  const Wsiseg& d = data();
  auto model = fisheye_from_mask(d.valid);
  ASSERT_TRUE(model);
  const auto& first = d.images[0].image.bgr;  // partly cloudy, good texture
  const double base = 1500;
  const cv::Point2d shift(60, -40);  // metres in 10 s: 6 m/s east, 4 m/s south
  const cv::Mat second = shifted_on_plane(first, d.geometry, *model, shift, base);
  CloudMotion motion(d.geometry);
  const MonoTime t0{};
  EXPECT_FALSE(motion.update(first, {}, t0, base)) << "one frame: no motion yet";
  auto v = motion.update(second, {}, t0 + std::chrono::seconds(10), base);
  ASSERT_TRUE(v);
  std::printf("cloud velocity %.2f, %.2f m/s (truth 6, -4) from %d points, coherence %.2f\n", v->velocity_mps.x, v->velocity_mps.y,
              v->points, v->coherence);
  EXPECT_NEAR(v->velocity_mps.x, 6.0, 0.8);
  EXPECT_NEAR(v->velocity_mps.y, -4.0, 0.8);
  // Unrelated frames (two different skies) give no estimate rather than a wild one.
  auto unrelated = motion.update(d.images[14].image.bgr, {}, t0 + std::chrono::seconds(20), base);
  EXPECT_FALSE(unrelated && std::hypot(unrelated->velocity_mps.x, unrelated->velocity_mps.y) > 30);
}

TEST(SkyObserver, ClosesAlignedWindowsWithSamplesOnTheCloudBase) {
  const Wsiseg& d = data();
  SkyAnalyzer a(d.geometry, d.valid, std::make_unique<ThresholdClassifier>());
  auto r = a.analyze(d.images[0].image.bgr);
  ASSERT_TRUE(r);
  SkyObserver obs({.camera_id = "sky-1", .position_in_site = {100, 200}, .cloud_base_m = 1000, .window = std::chrono::seconds(60)});
  const UtcTime t = UtcTime::from_ms(1'800'000'000'000);  // a multiple of 60 s
  EXPECT_FALSE(obs.add(*r, CloudVelocity{{3, 4}, 100, 1}, t + std::chrono::seconds(5)));
  EXPECT_FALSE(obs.add(*r, std::nullopt, t + std::chrono::seconds(35)));
  auto done = obs.add(*r, CloudVelocity{{5, 6}, 100, 1}, t + std::chrono::seconds(65));
  ASSERT_TRUE(done);
  EXPECT_EQ(done->camera_id, "sky-1");
  EXPECT_EQ(done->window_start, t);
  EXPECT_EQ(done->window, std::chrono::seconds(60));
  EXPECT_NEAR(done->cloud_fraction, r->cloud_fraction, 1e-9);
  EXPECT_DOUBLE_EQ(done->cloud_velocity_mps.x, 3);
  ASSERT_EQ(done->samples.size(), 17u);
  EXPECT_NEAR(done->samples[0].position_in_site_m.x, 100, 1e-6);  // the zenith disc sits above the camera
  EXPECT_NEAR(done->samples[0].density, r->sectors[0].cloud_fraction, 1e-9);
  // Outer ring, first sector (azimuth 22.5°): tan(58.3°) · 1000 m from the camera.
  const double dist = std::hypot(done->samples[9].position_in_site_m.x - 100, done->samples[9].position_in_site_m.y - 200);
  EXPECT_NEAR(dist, 1000 * std::tan(58.333 * M_PI / 180), 2);
  auto last = obs.flush();
  ASSERT_TRUE(last);
  EXPECT_EQ(last->window_start, t + std::chrono::seconds(60));
  EXPECT_FALSE(obs.flush());
}

}  // namespace
}  // namespace livemap::edge::sky
