// libcamera capture (Raspberry Pi camera modules and other CSI sensors): one video stream,
// BGR888 or YUYV at the camera's image size, requests recycled as they complete. Frames carry
// the sensor timestamp (SensorTimestamp, CLOCK_MONOTONIC). Built only when libcamera-dev is
// installed; otherwise the factory refuses `kind: libcamera` with the reason.
#pragma once

#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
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
};

}  // namespace livemap::edge
