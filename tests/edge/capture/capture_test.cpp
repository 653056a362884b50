#include <gtest/gtest.h>

#include "edge/capture/video_file_source.hpp"
#include "tests/support/support.hpp"

namespace livemap::edge {
namespace {

std::string pets_video() { return test::shared_data("video/pets2009-s2l1/vtest.avi").string(); }

TEST(VideoFileSource, DecodesThePetsVideoWithTheFpsOverride) {
  SystemClock clock;
  VideoFileSource src({.kind = config::SourceKind::kFile, .uri = pets_video(), .fps_override = 7, .real_time = false}, clock);
  ASSERT_TRUE(src.open());
  EXPECT_DOUBLE_EQ(src.fps(), 7.0) << "the header says 10; the override wins";
  UtcTime previous;
  for (uint64_t i = 0; i < 20; ++i) {
    auto f = src.read();
    ASSERT_TRUE(f) << f.error().message;
    EXPECT_EQ(f->index, i);
    EXPECT_EQ(f->image.cols, 768);
    EXPECT_EQ(f->image.rows, 576);
    EXPECT_EQ(f->image.type(), CV_8UC3);
    EXPECT_GE(f->t_capture, previous);
    previous = f->t_capture;
  }
}

TEST(VideoFileSource, WithoutOverrideTrustsTheHeader) {
  SystemClock clock;
  VideoFileSource src({.kind = config::SourceKind::kFile, .uri = pets_video(), .real_time = false}, clock);
  ASSERT_TRUE(src.open());
  EXPECT_NEAR(src.fps(), 10.0, 0.01);
}

TEST(VideoFileSource, EndsAfterTheLastFrameAndLoopsWhenAsked) {
  SystemClock clock;
  VideoFileSource once({.kind = config::SourceKind::kFile, .uri = pets_video(), .real_time = false}, clock);
  ASSERT_TRUE(once.open());
  uint64_t frames = 0;
  while (once.read()) ++frames;
  EXPECT_EQ(frames, 795u) << "PETS S2L1 View_001 has 795 frames";
  auto end = once.read();
  ASSERT_FALSE(end);
  EXPECT_EQ(end.error().code, ErrorCode::kUnavailable);

  VideoFileSource looped({.kind = config::SourceKind::kFile, .uri = pets_video(), .loop = true, .real_time = false}, clock);
  ASSERT_TRUE(looped.open());
  for (int i = 0; i < 800; ++i) ASSERT_TRUE(looped.read()) << "frame " << i;
}

TEST(VideoFileSource, RealTimePacingHoldsTheFrameRate) {
  SystemClock clock;
  VideoFileSource src({.kind = config::SourceKind::kFile, .uri = pets_video(), .fps_override = 50, .real_time = true}, clock);
  ASSERT_TRUE(src.open());
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 26; ++i) ASSERT_TRUE(src.read());
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // 25 periods of 20 ms: at least 0.5 s (pacing never runs early).
  EXPECT_GE(elapsed, 0.49);
}

TEST(VideoFileSource, MissingFileIsNotFound) {
  SystemClock clock;
  VideoFileSource src({.kind = config::SourceKind::kFile, .uri = "/nonexistent/video.avi"}, clock);
  auto st = src.open();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, ErrorCode::kNotFound);
  EXPECT_NE(st.error().message.find("/nonexistent/video.avi"), std::string::npos);
}

TEST(VideoFileSource, AFileThatIsNotAVideoIsRefused) {
  test::TempDir dir;
  test::write_file(dir / "not-a-video.avi", "this is text, not a video");
  SystemClock clock;
  VideoFileSource src({.kind = config::SourceKind::kFile, .uri = (dir / "not-a-video.avi").string()}, clock);
  auto st = src.open();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, ErrorCode::kUnavailable);
}

TEST(FrameSourceFactory, RefusesBackendsThisBuildDoesNotHave) {
  SystemClock clock;
  auto v4l2 = make_frame_source({.kind = config::SourceKind::kV4l2, .uri = "/dev/video0"}, clock);
  ASSERT_FALSE(v4l2);
  EXPECT_NE(v4l2.error().message.find("v4l2"), std::string::npos);
  auto file = make_frame_source({.kind = config::SourceKind::kFile, .uri = pets_video()}, clock);
  ASSERT_TRUE(file);
  EXPECT_EQ((*file)->describe(), "file " + pets_video());
}

}  // namespace
}  // namespace livemap::edge
