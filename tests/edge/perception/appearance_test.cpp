// Appearance descriptors on real PETS frames: the same walker a few frames apart looks alike,
// two different walkers do not; a box too small has no descriptor, and no descriptor is
// evidence for nothing. Boxes from the reference tracks of the dev frames.
#include <map>

#include <gtest/gtest.h>
#include <opencv2/videoio.hpp>

#include "edge/perception/appearance.hpp"
#include "edge/tracking/mot_metrics.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

TEST(Appearance, TheSameWalkerLooksAlikeAndOthersDoNot) {
  auto ref = read_mot(test::shared_data("video/pets2009-s2l1/gt-dev-frames-0-299.txt"));
  ASSERT_TRUE(ref) << ref.error().message;
  cv::VideoCapture video(test::shared_data("video/pets2009-s2l1/vtest.avi").string());
  ASSERT_TRUE(video.isOpened());
  // Frames 1 and 4 (MOT numbering): every walker in both.
  std::map<int64_t, std::map<int64_t, geo::BoxPx>> boxes;
  for (const auto& b : *ref) {
    if (b.frame == 1 || b.frame == 4) boxes[b.frame][b.id] = b.box;
  }
  cv::Mat f1, f4, skip;
  ASSERT_TRUE(video.read(f1));
  ASSERT_TRUE(video.read(skip) && video.read(skip) && video.read(f4));
  std::vector<double> same, other;
  for (const auto& [id, box] : boxes[1]) {
    if (!boxes[4].contains(id)) continue;
    const Appearance a = describe_appearance(f1, box);
    ASSERT_TRUE(a.valid);
    same.push_back(appearance_distance(a, describe_appearance(f4, boxes[4][id])));
    for (const auto& [id2, box2] : boxes[4]) {
      if (id2 != id) other.push_back(appearance_distance(a, describe_appearance(f4, box2)));
    }
  }
  ASSERT_GE(same.size(), 3u);
  std::sort(same.begin(), same.end());
  std::sort(other.begin(), other.end());
  // The walker against herself three frames on: all under the default gate (0.4); other
  // walkers mostly over it.
  EXPECT_LT(same.back(), 0.4) << "worst self-distance";
  EXPECT_GT(other[other.size() / 2], same.back()) << "the median of the others is further than the worst self-distance";
  for (double d : other) {
    EXPECT_GE(d, 0.0);
    EXPECT_LE(d, 1.0);
  }
}

TEST(Appearance, SmallBoxesHaveNoneAndNoneIsNoEvidence) {
  cv::Mat red(100, 100, CV_8UC3, cv::Scalar(0, 0, 200)), blue(100, 100, CV_8UC3, cv::Scalar(200, 0, 0));
  const Appearance r = describe_appearance(red, {10, 10, 40, 80});
  const Appearance b = describe_appearance(blue, {10, 10, 40, 80});
  ASSERT_TRUE(r.valid && b.valid);
  EXPECT_NEAR(appearance_distance(r, r), 0.0, 1e-6);
  EXPECT_GT(appearance_distance(r, b), 0.9) << "red against blue";
  EXPECT_DOUBLE_EQ(appearance_distance(r, b), appearance_distance(b, r));
  const Appearance tiny = describe_appearance(red, {10, 10, 4, 4});
  EXPECT_FALSE(tiny.valid);
  EXPECT_EQ(appearance_distance(tiny, b), 0.0);
  EXPECT_FALSE(describe_appearance(red, {500, 500, 40, 80}).valid) << "off the image";
  // A running mean moves towards what it sees, and starts from the first valid one.
  Appearance track;
  blend_appearance(track, tiny, 0.2);
  EXPECT_FALSE(track.valid);
  blend_appearance(track, r, 0.2);
  EXPECT_NEAR(appearance_distance(track, r), 0.0, 1e-6);
  blend_appearance(track, b, 0.5);
  EXPECT_GT(appearance_distance(track, r), 0.1);
  EXPECT_LT(appearance_distance(track, b), appearance_distance(r, b));
}

}  // namespace
}  // namespace livemap::edge
