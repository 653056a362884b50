// libcamera capture (Raspberry Pi camera modules and other CSI sensors): one video stream,
// BGR888 or YUYV at the camera's image size, requests recycled as they complete. Frames carry
// the sensor timestamp (SensorTimestamp, CLOCK_MONOTONIC); gaps in the buffers' sequence
// numbers and buffers the pipeline marks failed are counted as drops. A camera that goes
// away (unplugged, driver unbound: libcamera's disconnected signal, or its media device
// answering ENODEV) ends read() within 200 ms with kUnavailable, and the runner reopens. Built only when libcamera-dev is installed; otherwise
// the factory refuses `kind: libcamera` with the reason.
#pragma once

#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "edge/capture/frame_source.hpp"

namespace libcamera {
class Camera;
class CameraManager;
class FrameBufferAllocator;
class Request;
class Stream;
}  // namespace libcamera

namespace livemap::edge {

class LibcameraSource final : public FrameSource {
 public:
  LibcameraSource(config::SourceConfig source, const Clock& clock);
  ~LibcameraSource() override;
  Status open() override;
  Result<Frame> read() override;
  void close() override;
  double fps() const override { return fps_; }
  std::string describe() const override;

 private:
  void on_complete(libcamera::Request* request);
  void on_disconnected();
  // The media devices present at open, held open: one that answers ENODEV was unbound or
  // unplugged (libcamera tells only pipelines with hotplug, such as UVC).
  void watch_media_devices();
  bool media_device_lost() const;

  config::SourceConfig source_;
  const Clock& clock_;
  std::unique_ptr<libcamera::CameraManager> manager_;
  std::shared_ptr<libcamera::Camera> camera_;
  std::unique_ptr<libcamera::FrameBufferAllocator> allocator_;
  std::vector<std::unique_ptr<libcamera::Request>> requests_;
  libcamera::Stream* stream_ = nullptr;
  std::map<int, std::pair<void*, std::size_t>> mapped_;  // dmabuf fd → mapping
  bool started_ = false;
  bool bgr_ = true;
  int width_ = 0, height_ = 0, stride_ = 0;
  double fps_ = 30;
  uint64_t index_ = 0;
  std::mutex mu_;
  std::condition_variable ready_;
  std::deque<libcamera::Request*> completed_;
  bool disconnected_ = false;          // guarded by mu_
  std::optional<uint32_t> last_sequence_;
  uint32_t failed_buffers_ = 0;        // completed with an error, counted into the next frame's drops
  std::vector<int> media_fds_;
  bool device_lost_ = false;
};

}  // namespace livemap::edge
