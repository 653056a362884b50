// Capture behind one interface (ARCHITECTURE.md, Edge). Every frame carries its capture
// stamp in UTC and on the monotonic clock.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core/mat.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"
#include "common/core/time.hpp"

namespace livemap::edge {

struct Frame {
  cv::Mat image;            // BGR, 8 bit
  UtcTime t_capture;
  MonoTime t_capture_mono;
  uint64_t index = 0;       // 0-based position in the source (for files: the frame number)
  uint32_t dropped_before = 0;  // frames skipped just before this one (late pipeline, driver gaps)
};

// Stamps a frame with a device's CLOCK_MONOTONIC capture time (the clock steady_clock reads
// on Linux), its UTC derived through the clock's current offset. A stamp in the future or
// older than 5 s is not believed: the frame gets "now".
void stamp_from_device(Frame& frame, std::optional<MonoTime> device_stamp, const Clock& clock);

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Opens (or reopens) the source. kNotFound / kUnavailable when it cannot.
  virtual Status open() = 0;
  // Blocks until the next frame. kUnavailable when the source ended or failed: the caller
  // closes, waits and opens again.
  virtual Result<Frame> read() = 0;
  virtual void close() = 0;
  // Frames per second the source delivers (override, or what the source says).
  virtual double fps() const = 0;
  virtual std::string describe() const = 0;
};

// The backend the config names. Backends not built into this binary are refused with the
// reason (for example libcamera on a machine without it).
Result<std::unique_ptr<FrameSource>> make_frame_source(const config::SourceConfig& source, const Clock& clock);

}  // namespace livemap::edge
