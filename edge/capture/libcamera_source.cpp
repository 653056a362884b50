#include "edge/capture/libcamera_source.hpp"

#include <fcntl.h>
#include <linux/media.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <filesystem>

#include <fmt/format.h>
#include <libcamera/libcamera.h>
#include <opencv2/imgproc.hpp>

#include "common/core/log.hpp"

namespace livemap::edge {

namespace {

// libcamera runs a signed IPA module (vimc's, the Raspberry Pi's) on a thread of this process
// by default. That thread is stopped only by stopping the camera, which cannot be done once
// its device is gone (see close()), and destroying a running IPA proxy ends the process
// (std::terminate on the joinable thread). Isolated in libcamera's proxy worker process, the
// IPA goes with its pipeline. Set before main(), while the process has one thread (setenv is
// not thread-safe); a value the environment already gives is kept.
[[maybe_unused]] const bool kIpaIsolated = [] { return ::setenv("LIBCAMERA_IPA_FORCE_ISOLATION", "1", 0) == 0; }();

}  // namespace

LibcameraSource::LibcameraSource(config::SourceConfig source, const Clock& clock) : source_(std::move(source)), clock_(clock) {}

LibcameraSource::~LibcameraSource() { close(); }

std::string LibcameraSource::describe() const {
  return camera_ ? fmt::format("libcamera {} ({}x{} {})", source_.uri, width_, height_, bgr_ ? "BGR888" : "YUYV")
                 : "libcamera " + source_.uri;
}

void LibcameraSource::watch_media_devices() {
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev", ec)) {
    if (e.path().filename().string().rfind("media", 0) != 0) continue;
    const int fd = ::open(e.path().c_str(), O_RDONLY | O_CLOEXEC);
    if (fd >= 0) media_fds_.push_back(fd);
  }
}

bool LibcameraSource::media_device_lost() const {
  for (const int fd : media_fds_) {
    media_device_info info{};
    if (::ioctl(fd, MEDIA_IOC_DEVICE_INFO, &info) < 0 && (errno == ENODEV || errno == EIO)) return true;
  }
  return false;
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
  watch_media_devices();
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
  last_sequence_.reset();
  failed_buffers_ = 0;
  {
    std::lock_guard lock(mu_);
    disconnected_ = false;
  }
  camera_->requestCompleted.connect(this, &LibcameraSource::on_complete);
  camera_->disconnected.connect(this, &LibcameraSource::on_disconnected);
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

void LibcameraSource::on_disconnected() {
  {
    std::lock_guard lock(mu_);
    disconnected_ = true;
  }
  ready_.notify_one();
}

Result<Frame> LibcameraSource::read() {
  if (!started_) return make_error(ErrorCode::kUnavailable, describe() + " is not open");
  libcamera::Request* request = nullptr;
  libcamera::FrameBuffer* buffer = nullptr;
  for (;;) {
    {
      // Waiting in slices, to notice a device that went away without libcamera saying so.
      std::unique_lock lock(mu_);
      const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(2);
      while (completed_.empty() && !disconnected_) {
        if (std::chrono::steady_clock::now() >= until) return make_error(ErrorCode::kUnavailable, describe() + ": no frame for 2 s");
        ready_.wait_for(lock, std::chrono::milliseconds(200), [&] { return !completed_.empty() || disconnected_; });
        if (completed_.empty() && !disconnected_ && media_device_lost()) {
          device_lost_ = true;
          return make_error(ErrorCode::kUnavailable, describe() + ": the camera's media device went away");
        }
      }
      if (disconnected_) return make_error(ErrorCode::kUnavailable, describe() + ": the camera was disconnected");
      request = completed_.front();
      completed_.pop_front();
    }
    buffer = request->findBuffer(stream_);
    if (buffer && buffer->metadata().status == libcamera::FrameMetadata::FrameSuccess) break;
    // A buffer the pipeline could not fill: a drop, and the request goes back at once.
    ++failed_buffers_;
    request->reuse(libcamera::Request::ReuseBuffers);
    camera_->queueRequest(request);
  }
  Frame frame;
  const uint32_t sequence = buffer->metadata().sequence;
  if (last_sequence_ && sequence > *last_sequence_ + 1) frame.dropped_before = sequence - *last_sequence_ - 1;
  frame.dropped_before = std::max(frame.dropped_before, failed_buffers_);
  failed_buffers_ = 0;
  last_sequence_ = sequence;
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
  // Stopping a camera whose device is gone aborts the process in libcamera 0.0.3: the
  // pipeline cannot stop streaming (ENODEV), so its queued requests never complete and
  // PipelineHandler::stop() asserts. Pipelines without hotplug (vimc, the CSI pipelines)
  // never tell the camera it was disconnected, so the source checks the media devices itself
  // and leaves such a camera to be torn down with its manager.
  const bool gone = started_ && (device_lost_ || media_device_lost());
  if (gone) {
    log::component("edge.capture")->warn("libcamera {}: the camera's device went away while streaming; not stopping its pipeline", source_.uri);
  }
  if (camera_) {
    if (started_ && !gone) camera_->stop();
    started_ = false;
    camera_->requestCompleted.disconnect(this);
    camera_->disconnected.disconnect(this);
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
  if (camera_ && !gone) camera_->release();
  camera_.reset();
  if (manager_) manager_->stop();
  manager_.reset();
  for (const int fd : media_fds_) ::close(fd);
  media_fds_.clear();
  device_lost_ = false;
}

}  // namespace livemap::edge
