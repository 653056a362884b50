// Video files and stream URLs through OpenCV's VideoCapture (FFmpeg backend): replay and
// RTSP IP cameras. For files, decoding can be paced at the frame rate; when the reader falls
// behind by more than a frame, frames are skipped (grabbed, not decoded) and counted as drops.
#pragma once

#include <opencv2/videoio.hpp>

#include "edge/capture/frame_source.hpp"

namespace livemap::edge {

class VideoFileSource final : public FrameSource {
 public:
  VideoFileSource(config::SourceConfig source, const Clock& clock);
  Status open() override;
  Result<Frame> read() override;
  void close() override;
  double fps() const override { return fps_; }
  std::string describe() const override;

 private:
  bool is_file() const { return source_.kind == config::SourceKind::kFile; }
  config::SourceConfig source_;
  const Clock& clock_;
  cv::VideoCapture capture_;
  double fps_ = 0;
  uint64_t next_index_ = 0;
  MonoTime t_start_{};
  uint64_t index_at_start_ = 0;
  UtcTime utc_start_{};
  uint64_t media_frames_ = 0;  // frames since open, skipped ones and rewinds included
};

}  // namespace livemap::edge
