// V4L2 capture (ARCHITECTURE.md, Edge): memory-mapped streaming I/O on /dev/videoN, YUYV or
// MJPEG, converted to BGR. Frames are stamped with the driver's monotonic buffer time (the
// moment the frame was captured, not when it was read) and gaps in the driver's sequence
// numbers are reported as dropped frames. A device that vanishes or stops delivering for two
// seconds fails read() with kUnavailable; the runner reopens it with back-off.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "edge/capture/frame_source.hpp"

namespace livemap::edge {

class V4l2Source final : public FrameSource {
 public:
  V4l2Source(config::SourceConfig source, const Clock& clock);
  ~V4l2Source() override { close(); }
  Status open() override;
  Result<Frame> read() override;
  void close() override;
  double fps() const override { return fps_; }
  std::string describe() const override;

  // What the driver agreed to, after open().
  uint32_t pixel_format() const { return fourcc_; }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  Status fail(const std::string& what, int err);
  struct Buffer {
    void* start = nullptr;
    std::size_t length = 0;
  };
  config::SourceConfig source_;
  const Clock& clock_;
  int fd_ = -1;
  std::vector<Buffer> buffers_;
  bool streaming_ = false;
  uint32_t fourcc_ = 0;
  int width_ = 0, height_ = 0;
  std::size_t bytes_per_line_ = 0;
  double fps_ = 0;
  int64_t last_sequence_ = -1;
  uint64_t index_ = 0;
  std::string card_;
};

}  // namespace livemap::edge
