// Still images from a directory (PNG/JPEG, name order), as most all-sky cameras deliver
// them: one frame per image at fps_override (default 1 Hz), optionally looping. Paced like
// a video file when real_time is on.
#pragma once

#include <filesystem>
#include <vector>

#include "edge/capture/frame_source.hpp"

namespace livemap::edge {

class ImageDirectorySource final : public FrameSource {
 public:
  ImageDirectorySource(config::SourceConfig source, const Clock& clock);
  Status open() override;
  Result<Frame> read() override;
  void close() override {}
  double fps() const override { return fps_; }
  std::string describe() const override;

 private:
  config::SourceConfig source_;
  const Clock& clock_;
  std::vector<std::filesystem::path> files_;
  std::size_t next_ = 0;
  uint64_t index_ = 0;
  double fps_ = 1;
  MonoTime t_start_{};
};

}  // namespace livemap::edge
