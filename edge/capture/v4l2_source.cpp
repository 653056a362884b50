#include "edge/capture/v4l2_source.hpp"

#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace livemap::edge {
namespace {

int xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do {
    r = ::ioctl(fd, request, arg);
  } while (r == -1 && errno == EINTR);
  return r;
}

std::string fourcc_text(uint32_t f) {
  return fmt::format("{:c}{:c}{:c}{:c}", static_cast<char>(f & 0xff), static_cast<char>((f >> 8) & 0xff), static_cast<char>((f >> 16) & 0xff),
                     static_cast<char>((f >> 24) & 0xff));
}

bool offers(int fd, uint32_t fourcc) {
  v4l2_fmtdesc d{};
  d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  for (d.index = 0; xioctl(fd, VIDIOC_ENUM_FMT, &d) == 0; ++d.index) {
    if (d.pixelformat == fourcc) return true;
  }
  return false;
}

}  // namespace

V4l2Source::V4l2Source(config::SourceConfig source, const Clock& clock) : source_(std::move(source)), clock_(clock) {}

std::string V4l2Source::describe() const {
  if (fd_ < 0) return "v4l2 " + source_.uri;
  return fmt::format("v4l2 {} ({}, {}x{} {})", source_.uri, card_, width_, height_, fourcc_text(fourcc_));
}

Status V4l2Source::fail(const std::string& what, int err) {
  const std::string message = fmt::format("v4l2 {}: {}: {}", source_.uri, what, std::strerror(err));
  close();
  return make_error(err == ENOENT || err == ENODEV ? ErrorCode::kNotFound : ErrorCode::kUnavailable, message);
}

Status V4l2Source::open() {
  close();
  fd_ = ::open(source_.uri.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) return fail("cannot open", errno);
  struct stat st{};
  if (::fstat(fd_, &st) != 0 || !S_ISCHR(st.st_mode)) {
    close();
    return make_error(ErrorCode::kInvalidArgument, "v4l2 " + source_.uri + ": not a character device");
  }
  v4l2_capability cap{};
  if (xioctl(fd_, VIDIOC_QUERYCAP, &cap) != 0) {
    const int err = errno;
    close();
    return make_error(ErrorCode::kInvalidArgument, fmt::format("v4l2 {}: not a V4L2 device ({})", source_.uri, std::strerror(err)));
  }
  const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  card_ = reinterpret_cast<const char*>(cap.card);
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING)) {
    close();
    return make_error(ErrorCode::kInvalidArgument, fmt::format("v4l2 {} ({}): no video capture with streaming I/O", source_.uri, card_));
  }
  // Pixel format: YUYV (no decoding cost beyond a conversion) unless MJPEG is asked for or the
  // only one offered.
  uint32_t want = V4L2_PIX_FMT_YUYV;
  if (source_.format == config::PixelFormat::kMjpeg) want = V4L2_PIX_FMT_MJPEG;
  if (source_.format == config::PixelFormat::kAuto && !offers(fd_, V4L2_PIX_FMT_YUYV) && offers(fd_, V4L2_PIX_FMT_MJPEG)) want = V4L2_PIX_FMT_MJPEG;
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.width = static_cast<uint32_t>(source_.width);
  fmt.fmt.pix.height = static_cast<uint32_t>(source_.height);
  fmt.fmt.pix.pixelformat = want;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (xioctl(fd_, VIDIOC_S_FMT, &fmt) != 0) return fail("VIDIOC_S_FMT " + fourcc_text(want), errno);
  fourcc_ = fmt.fmt.pix.pixelformat;
  if (fourcc_ != V4L2_PIX_FMT_YUYV && fourcc_ != V4L2_PIX_FMT_MJPEG) {
    const std::string got = fourcc_text(fourcc_);
    close();
    return make_error(ErrorCode::kInvalidArgument, fmt::format("v4l2 {}: the driver offers {} instead of {}; livemap reads YUYV and MJPEG",
                                                               source_.uri, got, fourcc_text(want)));
  }
  width_ = static_cast<int>(fmt.fmt.pix.width);
  height_ = static_cast<int>(fmt.fmt.pix.height);
  bytes_per_line_ = fmt.fmt.pix.bytesperline;
  if (source_.width > 0 && (width_ != source_.width || height_ != source_.height)) {
    close();
    return make_error(ErrorCode::kInvalidArgument, fmt::format("v4l2 {}: asked for {}x{}, the driver gives {}x{}: the calibration would not fit",
                                                               source_.uri, source_.width, source_.height, width_, height_));
  }
  // Frame rate: the override if the driver takes it, else what it reports.
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (source_.fps_override > 0) {
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator = static_cast<uint32_t>(source_.fps_override * 1000);
    xioctl(fd_, VIDIOC_S_PARM, &parm);  // drivers without frame-rate control refuse; not fatal
  }
  fps_ = source_.fps_override > 0 ? source_.fps_override : 30;
  if (xioctl(fd_, VIDIOC_G_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0) {
    fps_ = static_cast<double>(parm.parm.capture.timeperframe.denominator) / parm.parm.capture.timeperframe.numerator;
  }

  v4l2_requestbuffers req{};
  req.count = static_cast<uint32_t>(source_.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (xioctl(fd_, VIDIOC_REQBUFS, &req) != 0) return fail("VIDIOC_REQBUFS", errno);
  if (req.count < 2) return fail("VIDIOC_REQBUFS: fewer than two buffers", ENOMEM);
  for (uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (xioctl(fd_, VIDIOC_QUERYBUF, &b) != 0) return fail("VIDIOC_QUERYBUF", errno);
    void* p = ::mmap(nullptr, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, b.m.offset);
    if (p == MAP_FAILED) return fail("mmap", errno);
    buffers_.push_back({p, b.length});
    if (xioctl(fd_, VIDIOC_QBUF, &b) != 0) return fail("VIDIOC_QBUF", errno);
  }
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_STREAMON, &type) != 0) return fail("VIDIOC_STREAMON", errno);
  streaming_ = true;
  last_sequence_ = -1;
  return ok();
}

Result<Frame> V4l2Source::read() {
  if (fd_ < 0 || !streaming_) return make_error(ErrorCode::kUnavailable, describe() + " is not open");
  pollfd p{fd_, POLLIN, 0};
  int r;
  do {
    r = ::poll(&p, 1, 2000);
  } while (r < 0 && errno == EINTR);
  if (r == 0) return make_error(ErrorCode::kUnavailable, describe() + ": no frame for 2 s");
  if (r < 0 || (p.revents & (POLLERR | POLLHUP | POLLNVAL))) {
    return make_error(ErrorCode::kUnavailable, describe() + ": the device failed or went away");
  }
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  if (xioctl(fd_, VIDIOC_DQBUF, &b) != 0) {
    return make_error(ErrorCode::kUnavailable, fmt::format("{}: VIDIOC_DQBUF: {}", describe(), std::strerror(errno)));
  }
  Frame frame;
  std::optional<MonoTime> driver;
  if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC && (b.timestamp.tv_sec || b.timestamp.tv_usec)) {
    const auto since = std::chrono::seconds(b.timestamp.tv_sec) + std::chrono::microseconds(b.timestamp.tv_usec);
    driver = MonoTime{std::chrono::duration_cast<MonoTime::duration>(since)};
  }
  stamp_from_device(frame, driver, clock_);
  if (last_sequence_ >= 0 && static_cast<int64_t>(b.sequence) > last_sequence_ + 1) {
    frame.dropped_before = static_cast<uint32_t>(static_cast<int64_t>(b.sequence) - last_sequence_ - 1);
  }
  last_sequence_ = b.sequence;
  const Buffer& buf = buffers_.at(b.index);
  bool converted = true;
  if (fourcc_ == V4L2_PIX_FMT_YUYV) {
    const cv::Mat yuyv(height_, width_, CV_8UC2, buf.start, bytes_per_line_);
    cv::cvtColor(yuyv, frame.image, cv::COLOR_YUV2BGR_YUYV);
  } else {
    const cv::Mat jpeg(1, static_cast<int>(b.bytesused), CV_8U, buf.start);
    frame.image = cv::imdecode(jpeg, cv::IMREAD_COLOR);
    converted = !frame.image.empty() && frame.image.cols == width_ && frame.image.rows == height_;
  }
  if (xioctl(fd_, VIDIOC_QBUF, &b) != 0) {
    return make_error(ErrorCode::kUnavailable, fmt::format("{}: VIDIOC_QBUF: {}", describe(), std::strerror(errno)));
  }
  if (!converted) return make_error(ErrorCode::kUnavailable, describe() + ": a corrupt MJPEG frame");
  frame.index = index_++;
  return frame;
}

void V4l2Source::close() {
  if (fd_ < 0) return;
  if (streaming_) {
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    xioctl(fd_, VIDIOC_STREAMOFF, &type);
    streaming_ = false;
  }
  for (auto& b : buffers_) ::munmap(b.start, b.length);
  buffers_.clear();
  v4l2_requestbuffers req{};
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  xioctl(fd_, VIDIOC_REQBUFS, &req);  // count 0 frees the driver's buffers
  ::close(fd_);
  fd_ = -1;
}

}  // namespace livemap::edge
