#include <gtest/gtest.h>

#include "common/core/features.hpp"
#include "edge/capture/v4l2_source.hpp"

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

TEST(FrameSourceFactory, GivesEachKindItsBackend) {
  SystemClock clock;
  auto v4l2 = make_frame_source({.kind = config::SourceKind::kV4l2, .uri = "/dev/video0"}, clock);
  ASSERT_TRUE(v4l2);
  EXPECT_EQ((*v4l2)->describe(), "v4l2 /dev/video0");
  auto file = make_frame_source({.kind = config::SourceKind::kFile, .uri = pets_video()}, clock);
  ASSERT_TRUE(file);
  EXPECT_EQ((*file)->describe(), "file " + pets_video());
}

// The device paths that are not cameras: refused with what is wrong, and the runner's retry
// codes (kNotFound for a missing device, kInvalidArgument for a wrong one).
TEST(V4l2Source, MissingAndWrongDevicesAreRefusedWithTheReason) {
  SystemClock clock;
  V4l2Source missing({.kind = config::SourceKind::kV4l2, .uri = "/dev/video-livemap-none"}, clock);
  auto st = missing.open();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, ErrorCode::kNotFound);
  EXPECT_NE(st.error().message.find("/dev/video-livemap-none"), std::string::npos);
  V4l2Source null_device({.kind = config::SourceKind::kV4l2, .uri = "/dev/null"}, clock);
  st = null_device.open();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(st.error().message.find("not a V4L2 device"), std::string::npos) << st.error().message;
  test::TempDir dir;
  test::write_file(dir.path() / "video9", "");
  V4l2Source file({.kind = config::SourceKind::kV4l2, .uri = (dir.path() / "video9").string()}, clock);
  st = file.open();
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("not a character device"), std::string::npos);
  auto r = file.read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kUnavailable);
}

#if LIVEMAP_HAVE_LIBCAMERA
TEST(LibcameraSource, AnUnknownCameraIsRefusedNamingTheCamerasFound) {
  SystemClock clock;
  auto src = make_frame_source({.kind = config::SourceKind::kLibcamera, .uri = "/base/soc/i2c0mux/i2c@1/imx708@1a"}, clock);
  ASSERT_TRUE(src);
  auto st = (*src)->open();
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("imx708"), std::string::npos) << st.error().message;
  EXPECT_NE(st.error().message.find("cameras found"), std::string::npos) << st.error().message;
}
#endif

}  // namespace
}  // namespace livemap::edge
