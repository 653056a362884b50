#include "edge/capture/libcamera_source.hpp"

#include <sys/mman.h>

#include <fmt/format.h>
#include <libcamera/libcamera.h>
#include <opencv2/imgproc.hpp>

namespace livemap::edge {

LibcameraSource::LibcameraSource(config::SourceConfig source, const Clock& clock) : source_(std::move(source)), clock_(clock) {}

LibcameraSource::~LibcameraSource() { close(); }

std::string LibcameraSource::describe() const {
  return camera_ ? fmt::format("libcamera {} ({}x{} {})", source_.uri, width_, height_, bgr_ ? "BGR888" : "YUYV")
                 : "libcamera " + source_.uri;
}

Status LibcameraSource::open() {
  close();
  manager_ = std::make_unique<libcamera::CameraManager>();
  if (manager_->start() != 0) {
    manager_.reset();
    return make_error(ErrorCode::kUnavailable, "libcamera: the camera manager does not start");
  }
  camera_ = manager_->get(source_.uri);
  if (!camera_) {
    std::string found;
    for (const auto& c : manager_->cameras()) found += (found.empty() ? "" : ", ") + c->id();
    close();
    return make_error(ErrorCode::kNotFound, fmt::format("libcamera: no camera \"{}\" (cameras found: {})", source_.uri, found.empty() ? "none" : found));
  }
  if (camera_->acquire() != 0) {
    close();
    return make_error(ErrorCode::kUnavailable, "libcamera " + source_.uri + ": in use by another process");
  }
  auto cfg = camera_->generateConfiguration({libcamera::StreamRole::VideoRecording});
  if (!cfg || cfg->empty()) {
    close();
    return make_error(ErrorCode::kUnavailable, "libcamera " + source_.uri + ": no video configuration");
  }
  libcamera::StreamConfiguration& sc = cfg->at(0);
  // libcamera's BGR888 is stored B, G, R in memory: OpenCV's order.
  sc.pixelFormat = source_.format == config::PixelFormat::kYuyv ? libcamera::formats::YUYV : libcamera::formats::BGR888;
  if (source_.width > 0) sc.size = libcamera::Size(static_cast<unsigned>(source_.width), static_cast<unsigned>(source_.height));
  sc.bufferCount = static_cast<unsigned>(source_.buffers);
  if (cfg->validate() == libcamera::CameraConfiguration::Invalid || camera_->configure(cfg.get()) != 0) {
    close();
    return make_error(ErrorCode::kInvalidArgument, "libcamera " + source_.uri + ": the configuration " + sc.toString() + " is refused");
  }
  if (sc.pixelFormat != libcamera::formats::BGR888 && sc.pixelFormat != libcamera::formats::YUYV) {
    const std::string got = sc.pixelFormat.toString();
    close();
    return make_error(ErrorCode::kInvalidArgument, "libcamera " + source_.uri + ": the camera gives " + got + "; livemap reads BGR888 and YUYV");
  }
  bgr_ = sc.pixelFormat == libcamera::formats::BGR888;
  width_ = static_cast<int>(sc.size.width);
  height_ = static_cast<int>(sc.size.height);
  stride_ = static_cast<int>(sc.stride);
  if (source_.width > 0 && (width_ != source_.width || height_ != source_.height)) {
    close();
    return make_error(ErrorCode::kInvalidArgument, fmt::format("libcamera {}: asked for {}x{}, the camera gives {}x{}", source_.uri,
                                                               source_.width, source_.height, width_, height_));
  }
  stream_ = sc.stream();
  allocator_ = std::make_unique<libcamera::FrameBufferAllocator>(camera_);
  if (allocator_->allocate(stream_) < 0) {
    close();
    return make_error(ErrorCode::kUnavailable, "libcamera " + source_.uri + ": cannot allocate buffers");
  }
  for (const auto& buffer : allocator_->buffers(stream_)) {
    auto request = camera_->createRequest();
    if (!request || request->addBuffer(stream_, buffer.get()) != 0) {
      close();
      return make_error(ErrorCode::kUnavailable, "libcamera " + source_.uri + ": cannot create requests");
    }
    const auto& plane = buffer->planes()[0];
    const int fd = plane.fd.get();
    if (!mapped_.contains(fd)) {
      std::size_t length = 0;
      for (const auto& p : buffer->planes()) {
        if (p.fd.get() == fd) length = std::max<std::size_t>(length, p.offset + p.length);
      }
      void* m = ::mmap(nullptr, length, PROT_READ, MAP_SHARED, fd, 0);
      if (m == MAP_FAILED) {
        close();
        return make_error(ErrorCode::kUnavailable, "libcamera " + source_.uri + ": cannot map a buffer");
      }
      mapped_[fd] = {m, length};
    }
    requests_.push_back(std::move(request));
  }
  if (source_.fps_override > 0) fps_ = source_.fps_override;
  camera_->requestCompleted.connect(this, &LibcameraSource::on_complete);
  libcamera::ControlList controls;
  if (source_.fps_override > 0) {
    const int64_t us = static_cast<int64_t>(1e6 / source_.fps_override);
    controls.set(libcamera::controls::FrameDurationLimits, libcamera::Span<const int64_t, 2>({us, us}));
  }
  if (camera_->start(&controls) != 0) {
    close();
    return make_error(ErrorCode::kUnavailable, "libcamera " + source_.uri + ": cannot start");
  }
  started_ = true;
  for (auto& r : requests_) camera_->queueRequest(r.get());
  return ok();
}

void LibcameraSource::on_complete(libcamera::Request* request) {
  if (request->status() == libcamera::Request::RequestCancelled) return;
  {
    std::lock_guard lock(mu_);
    completed_.push_back(request);
  }
  ready_.notify_one();
}

Result<Frame> LibcameraSource::read() {
  if (!started_) return make_error(ErrorCode::kUnavailable, describe() + " is not open");
  libcamera::Request* request = nullptr;
  {
    std::unique_lock lock(mu_);
    if (!ready_.wait_for(lock, std::chrono::seconds(2), [&] { return !completed_.empty(); })) {
      return make_error(ErrorCode::kUnavailable, describe() + ": no frame for 2 s");
    }
    request = completed_.front();
    completed_.pop_front();
  }
  Frame frame;
  libcamera::FrameBuffer* buffer = request->findBuffer(stream_);
  const auto& plane = buffer->planes()[0];
  const auto& [base, length] = mapped_.at(plane.fd.get());
  auto* data = static_cast<uint8_t*>(base) + plane.offset;
  if (bgr_) {
    cv::Mat(height_, width_, CV_8UC3, data, static_cast<std::size_t>(stride_)).copyTo(frame.image);
  } else {
    cv::cvtColor(cv::Mat(height_, width_, CV_8UC2, data, static_cast<std::size_t>(stride_)), frame.image, cv::COLOR_YUV2BGR_YUYV);
  }
  std::optional<MonoTime> sensor;
  if (auto ts = request->metadata().get(libcamera::controls::SensorTimestamp)) {
    sensor = MonoTime{std::chrono::duration_cast<MonoTime::duration>(std::chrono::nanoseconds(*ts))};
  }
  stamp_from_device(frame, sensor, clock_);
  frame.index = index_++;
  request->reuse(libcamera::Request::ReuseBuffers);
  camera_->queueRequest(request);
  return frame;
}

void LibcameraSource::close() {
  if (camera_) {
    if (started_) camera_->stop();
    started_ = false;
    camera_->requestCompleted.disconnect(this);
  }
  {
    std::lock_guard lock(mu_);
    completed_.clear();
  }
  requests_.clear();
  for (auto& [fd, m] : mapped_) ::munmap(m.first, m.second);
  mapped_.clear();
  if (allocator_ && stream_) allocator_->free(stream_);
  allocator_.reset();
  stream_ = nullptr;
  if (camera_) camera_->release();
  camera_.reset();
  if (manager_) manager_->stop();
  manager_.reset();
}

}  // namespace livemap::edge
