// Background model, detectors and their configuration errors, on synthetic scenes and on
// real PETS 2009 frames with the real detector models of ../shared/data/models.
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "edge/perception/background_model.hpp"
#include "edge/perception/detection.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

// A textured static scene, the same every call.
cv::Mat scene(cv::Size size = {320, 240}) {
  cv::Mat m(size, CV_8UC3);
  cv::RNG rng(7);
  rng.fill(m, cv::RNG::UNIFORM, cv::Scalar(60, 60, 60), cv::Scalar(140, 140, 140));
  cv::GaussianBlur(m, m, cv::Size(5, 5), 0);
  return m;
}

UtcTime at(double s) { return UtcTime::from_ms(1'700'000'000'000 + static_cast<int64_t>(s * 1000)); }

config::BackgroundConfig bg_config() {
  config::BackgroundConfig c;
  c.working_width = 320;
  c.movable_after_s = 2;  // 20 frames at 10 fps
  c.min_movable_area_px = 50;
  return c;
}

TEST(BackgroundModel, AMovingSquareIsForegroundAndLeavesNoTrace) {
  BackgroundModel m(bg_config(), {320, 240}, 10);
  const cv::Mat base = scene();
  for (int i = 0; i < 30; ++i) m.update(base, {}, at(i * 0.1));
  for (int i = 0; i < 40; ++i) {
    cv::Mat f = base.clone();
    cv::rectangle(f, cv::Rect(20 + i * 6, 100, 20, 40), cv::Scalar(230, 230, 230), cv::FILLED);
    m.update(f, {}, at(3 + i * 0.1));
    if (i == 20) {
      const cv::Rect square(20 + i * 6, 100, 20, 40);
      EXPECT_GT(cv::countNonZero(m.foreground()(square)), 0.8 * square.area());
      const cv::Rect halo(square.x - 2, square.y - 2, square.width + 4, square.height + 4);  // the 3×3 blur's reach
      EXPECT_LT(cv::countNonZero(m.foreground()) - cv::countNonZero(m.foreground()(halo)), 10) << "foreground outside the square";
    }
  }
  for (int i = 0; i < 5; ++i) m.update(base, {}, at(8 + i * 0.1));
  EXPECT_LT(cv::countNonZero(m.foreground()), 10) << "the square's path must not stay in the background";
  EXPECT_TRUE(m.take_events().empty()) << "a moving object is not a movable object";
}

TEST(BackgroundModel, AnObjectPutDownAppearsThenIsRemovedWithTheSameId) {
  BackgroundModel m(bg_config(), {320, 240}, 10);
  const cv::Mat base = scene();
  double t = 0;
  for (int i = 0; i < 50; ++i, t += 0.1) m.update(base, {}, at(t));  // past the learning period
  cv::Mat with = base.clone();
  const cv::Rect box(150, 120, 40, 30);
  cv::rectangle(with, box, cv::Scalar(20, 200, 240), cv::FILLED);
  std::vector<MovableRegion> events;
  for (int i = 0; i < 40; ++i, t += 0.1) {
    m.update(with, {}, at(t));
    for (auto& e : m.take_events()) events.push_back(e);
  }
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, MovableEventKind::kAppeared);
  EXPECT_LT(std::abs(events[0].box.x - box.x), 4);
  EXPECT_LT(std::abs(events[0].box.width - box.width), 6);
  EXPECT_NEAR((events[0].t_event - events[0].t_first_seen).count() / 1e9, 2.0, 0.25);
  EXPECT_EQ(cv::countNonZero(m.foreground()), 0) << "the parked object joined the background";
  for (int i = 0; i < 40; ++i, t += 0.1) {
    m.update(base, {}, at(t));
    for (auto& e : m.take_events()) events.push_back(e);
  }
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[1].kind, MovableEventKind::kRemoved);
  EXPECT_EQ(events[1].object_id, events[0].object_id);
}

TEST(BackgroundModel, TrackedObjectsAreKeptOutOfTheUpdate) {
  BackgroundModel m(bg_config(), {320, 240}, 10);
  const cv::Mat base = scene();
  double t = 0;
  for (int i = 0; i < 50; ++i, t += 0.1) m.update(base, {}, at(t));
  cv::Mat with = base.clone();
  const cv::Rect box(150, 120, 40, 30);
  cv::rectangle(with, box, cv::Scalar(20, 200, 240), cv::FILLED);
  for (int i = 0; i < 60; ++i, t += 0.1) m.update(with, {cv::Rect(145, 115, 50, 40)}, at(t));
  EXPECT_TRUE(m.take_events().empty());
  EXPECT_GT(cv::countNonZero(m.foreground()(box)), 0.9 * box.area()) << "a tracked (standing) entity stays foreground";
}

TEST(BackgroundModel, WhatStandsInTheFirstFrameLeavesWithoutAnEvent) {
  BackgroundModel m(bg_config(), {320, 240}, 10);
  const cv::Mat base = scene();
  cv::Mat with = base.clone();
  cv::rectangle(with, cv::Rect(100, 100, 30, 30), cv::Scalar(250, 250, 250), cv::FILLED);
  double t = 0;
  for (int i = 0; i < 5; ++i, t += 0.1) m.update(with, {}, at(t));
  for (int i = 0; i < 40; ++i, t += 0.1) m.update(base, {}, at(t));
  EXPECT_TRUE(m.take_events().empty());
  EXPECT_EQ(cv::countNonZero(m.foreground()), 0) << "the ghost is absorbed";
}

TEST(BackgroundModel, WorksAtTheWorkingResolution) {
  config::BackgroundConfig c = bg_config();
  c.working_width = 160;
  BackgroundModel m(c, {640, 480}, 10);
  EXPECT_EQ(m.working_size(), cv::Size(160, 120));
  EXPECT_DOUBLE_EQ(m.scale(), 4.0);
  const cv::Mat base = scene({640, 480});
  for (int i = 0; i < 10; ++i) m.update(base, {}, at(i * 0.1));
  cv::Mat f = base.clone();
  cv::rectangle(f, cv::Rect(400, 200, 40, 80), cv::Scalar(250, 250, 250), cv::FILLED);
  m.update(f, {}, at(1.1));
  EXPECT_GT(cv::countNonZero(m.foreground()(cv::Rect(100, 50, 10, 20))), 150);
}

TEST(MotionDetector, SeparateBlobsBecomeBoxesInOriginalPixels) {
  config::DetectorConfig c;
  c.kind = config::DetectorKind::kMotion;
  c.min_box_area_px = 100;
  auto d = make_detector(c, {640, 480});
  ASSERT_TRUE(d) << d.error().message;
  cv::Mat fg(240, 320, CV_8U, cv::Scalar(0));
  cv::rectangle(fg, cv::Rect(20, 30, 10, 30), 255, cv::FILLED);
  cv::rectangle(fg, cv::Rect(200, 100, 16, 40), 255, cv::FILLED);
  cv::rectangle(fg, cv::Rect(300, 200, 2, 2), 255, cv::FILLED);  // too small
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
  auto found = (*d)->detect({frame, fg});
  ASSERT_TRUE(found);
  ASSERT_EQ(found->size(), 2u);
  std::sort(found->begin(), found->end(), [](const Detection& a, const Detection& b) { return a.box.left < b.box.left; });
  EXPECT_NEAR((*found)[0].box.left, 40, 2);
  EXPECT_NEAR((*found)[0].box.height, 60, 8);
  EXPECT_NEAR((*found)[1].box.left, 400, 2);
  EXPECT_NEAR((*found)[1].box.width, 32, 2);
}

TEST(Detections, OverlapsAreSuppressedPerClassAndTheRoiKeepsFootPointsInside) {
  std::vector<Detection> d = {{{10, 10, 20, 40}, ObjectClass::kPerson, 0.9},
                              {{12, 11, 20, 40}, ObjectClass::kPerson, 0.6},
                              {{12, 11, 20, 40}, ObjectClass::kBicycle, 0.7},
                              {{200, 10, 20, 40}, ObjectClass::kPerson, 0.3}};
  auto kept = suppress_overlaps(d, 0.4, 0.45);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].confidence, 0.9);
  EXPECT_EQ(kept[1].object_class, ObjectClass::kBicycle);
  cv::Mat mask(100, 300, CV_8U, cv::Scalar(0));
  mask(cv::Rect(0, 40, 100, 20)).setTo(255);  // foot points at y = 49 lie inside for x < 100
  apply_roi(mask, d);
  ASSERT_EQ(d.size(), 3u);
  for (const auto& k : d) EXPECT_LT(k.box.left, 100);
  EXPECT_EQ(object_class_from_name("motorbike"), ObjectClass::kMotorcycle);
  EXPECT_EQ(object_class_from_name("body"), ObjectClass::kPerson);
  EXPECT_FALSE(object_class_from_name("giraffe"));
  EXPECT_EQ(coco_class_names().size(), 80u);
}

cv::Mat pets_frame(int index) {
  cv::VideoCapture cap(test::shared_data("video/pets2009-s2l1/vtest.avi").string(), cv::CAP_FFMPEG);
  cv::Mat f;
  for (int i = 0; i <= index; ++i) cap.read(f);
  return f;
}

int people(const std::vector<Detection>& d) {
  return static_cast<int>(std::count_if(d.begin(), d.end(), [](const Detection& x) { return x.object_class == ObjectClass::kPerson; }));
}

// Frame 201 of View_001 shows eight walkers, all standing clear of each other.
TEST(DnnDetector, FastestDetAndYoloFastestFindThePeopleInAPetsFrame) {
  const cv::Mat frame = pets_frame(200);
  ASSERT_FALSE(frame.empty());
  const cv::Mat none;
  config::DetectorConfig fd;
  fd.kind = config::DetectorKind::kDnn;
  fd.model = test::shared_data("models/fastestdet/FastestDet.onnx");
  fd.confidence = 0.4;
  auto a = make_detector(fd, frame.size());
  ASSERT_TRUE(a) << a.error().message;
  auto found = (*a)->detect({frame, none});
  ASSERT_TRUE(found);
  EXPECT_GE(people(*found), 5) << (*a)->describe();

  config::DetectorConfig yolo;
  yolo.kind = config::DetectorKind::kDnn;
  yolo.model = test::shared_data("models/yolo-fastest/yolo-fastest-1.1-xl.weights");
  yolo.model_config = test::shared_data("models/yolo-fastest/yolo-fastest-1.1-xl.cfg");
  yolo.input_width = yolo.input_height = 320;
  auto b = make_detector(yolo, frame.size());
  ASSERT_TRUE(b) << b.error().message;
  found = (*b)->detect({frame, none});
  ASSERT_TRUE(found);
  EXPECT_GE(people(*found), 6);
  for (const auto& d : *found) {
    if (d.object_class != ObjectClass::kPerson) continue;
    EXPECT_GT(d.box.height, d.box.width) << "people are taller than wide";
    EXPECT_GT(d.box.height, 30);
    EXPECT_LT(d.box.height, 200);
  }

  config::DetectorConfig body = yolo;
  body.model = test::shared_data("models/yolo-fastest/yolo-fastest-1.1_body.weights");
  body.model_config = test::shared_data("models/yolo-fastest/yolo-fastest-1.1_body.cfg");
  body.class_names = test::shared_data("models/yolo-fastest/body.names");
  auto c = make_detector(body, frame.size());
  ASSERT_TRUE(c) << c.error().message;
  found = (*c)->detect({frame, none});
  ASSERT_TRUE(found);
  EXPECT_GE(people(*found), 5) << "the person-only model's class 'body' maps to person";
}

// detector.fuse_motion: a moving blob the network's boxes cover is left to them; one no box
// covers is added, of no class, with detector.motion_score.
TEST(DnnDetector, FusedMotionAddsOnlyTheBlobsTheNetworkMissed) {
  const cv::Mat frame = pets_frame(200);
  ASSERT_FALSE(frame.empty());
  config::DetectorConfig c;
  c.kind = config::DetectorKind::kDnn;
  c.model = test::shared_data("models/yolo-fastest/yolo-fastest-1.1_body.weights");
  c.model_config = test::shared_data("models/yolo-fastest/yolo-fastest-1.1_body.cfg");
  c.class_names = test::shared_data("models/yolo-fastest/body.names");
  c.input_width = 640, c.input_height = 480;
  c.min_box_area_px = 100;
  auto plain = make_detector(c, frame.size());
  ASSERT_TRUE(plain) << plain.error().message;
  const cv::Mat none;
  auto walkers = (*plain)->detect({frame, none});
  ASSERT_TRUE(walkers);
  ASSERT_FALSE(walkers->empty());
  // A foreground at half the image's size: one blob on the first walker the network found, one
  // on the lawn at the top left, where nobody is.
  cv::Mat fg(frame.rows / 2, frame.cols / 2, CV_8U, cv::Scalar(0));
  const geo::BoxPx w = walkers->front().box;
  cv::rectangle(fg, cv::Rect(static_cast<int>(w.left / 2), static_cast<int>(w.top / 2), static_cast<int>(w.width / 2), static_cast<int>(w.height / 2)),
                255, cv::FILLED);
  const cv::Rect lawn(10, 10, 12, 30);
  for (const auto& d : *walkers) ASSERT_LT(intersection_over_union(d.box, {20, 20, 24, 60}), 0.01) << "the lawn blob must be free of walkers";
  cv::rectangle(fg, lawn, 255, cv::FILLED);

  c.fuse_motion = true;
  c.motion_score = 0.3;
  auto fused = make_detector(c, frame.size());
  ASSERT_TRUE(fused) << fused.error().message;
  EXPECT_NE((*fused)->describe().find("motion blobs it misses"), std::string::npos) << (*fused)->describe();
  auto found = (*fused)->detect({frame, fg});
  ASSERT_TRUE(found);
  ASSERT_EQ(found->size(), walkers->size() + 1) << "only the lawn blob is added";
  const Detection& added = found->back();
  EXPECT_EQ(added.object_class, ObjectClass::kUnknown);
  EXPECT_DOUBLE_EQ(added.confidence, 0.3);
  EXPECT_NEAR(added.box.left, 20, 2);
  EXPECT_NEAR(added.box.width, 24, 2);
  // Without a foreground (the background model has none yet) the network's boxes alone.
  auto alone = (*fused)->detect({frame, none});
  ASSERT_TRUE(alone);
  EXPECT_EQ(alone->size(), walkers->size());
}

TEST(HogDetector, FindsWalkersInAPetsFrame) {
  const cv::Mat frame = pets_frame(200);
  config::DetectorConfig c;
  c.kind = config::DetectorKind::kHog;
  c.confidence = 0.5;
  auto d = make_detector(c, frame.size());
  ASSERT_TRUE(d);
  const cv::Mat none;
  auto found = (*d)->detect({frame, none});
  ASSERT_TRUE(found);
  EXPECT_GE(people(*found), 3);
}

TEST(DetectorConfig, BadModelsAndMasksAreRefusedNamingTheField) {
  test::TempDir dir;
  config::DetectorConfig c;
  c.kind = config::DetectorKind::kDnn;
  auto r = make_detector(c, {768, 576});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("detector.model"), std::string::npos);

  c.model = test::shared_data("models/yolo-fastest/yolo-fastest-1.1.weights");
  r = make_detector(c, {768, 576});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("detector.model_config"), std::string::npos);

  test::write_file(dir.path() / "broken.onnx", "not a network at all");
  c.model = dir.path() / "broken.onnx";
  r = make_detector(c, {768, 576});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("broken.onnx"), std::string::npos) << r.error().message;

  test::write_file(dir.path() / "names.txt", "giraffe\nzebra\n");
  c.model = test::shared_data("models/fastestdet/FastestDet.onnx");
  c.class_names = dir.path() / "names.txt";
  r = make_detector(c, {768, 576});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("detector.class_names"), std::string::npos);

  config::DetectorConfig m;
  m.roi_mask = dir.path() / "mask.png";
  cv::imwrite(m.roi_mask.string(), cv::Mat(10, 10, CV_8U, cv::Scalar(255)));
  r = make_detector(m, {768, 576});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("detector.roi_mask"), std::string::npos);
  EXPECT_NE(r.error().message.find("10x10"), std::string::npos);
}

}  // namespace
}  // namespace livemap::edge
