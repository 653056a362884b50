#include "edge/capture/video_file_source.hpp"
#include "edge/capture/image_directory_source.hpp"
#include "common/core/features.hpp"
#include "edge/capture/v4l2_source.hpp"
#if LIVEMAP_HAVE_LIBCAMERA
#include "edge/capture/libcamera_source.hpp"
#endif

#include <cmath>
#include <filesystem>
#include <thread>

#include <fmt/format.h>

namespace livemap::edge {

VideoFileSource::VideoFileSource(config::SourceConfig source, const Clock& clock)
    : source_(std::move(source)), clock_(clock) {}

std::string VideoFileSource::describe() const {
  return fmt::format("{} {}", is_file() ? "file" : "url", source_.uri);
}

Status VideoFileSource::open() {
  close();
  if (is_file() && !std::filesystem::exists(source_.uri)) {
    return make_error(ErrorCode::kNotFound, "video file " + source_.uri + " does not exist");
  }
  if (!capture_.open(source_.uri, cv::CAP_FFMPEG) || !capture_.isOpened()) {
    return make_error(ErrorCode::kUnavailable, "cannot open " + describe());
  }
  const double header_fps = capture_.get(cv::CAP_PROP_FPS);
  fps_ = source_.fps_override > 0 ? source_.fps_override
                                  : (std::isfinite(header_fps) && header_fps > 0 ? header_fps : 25.0);
  next_index_ = 0;
  t_start_ = clock_.mono_now();
  utc_start_ = clock_.utc_now();
  index_at_start_ = 0;
  media_frames_ = 0;
  return ok();
}

void VideoFileSource::close() {
  if (capture_.isOpened()) capture_.release();
}

Result<Frame> VideoFileSource::read() {
  if (!capture_.isOpened()) return make_error(ErrorCode::kUnavailable, describe() + " is not open");
  Frame frame;
  if (is_file() && source_.real_time) {
    const auto period = std::chrono::duration<double>(1.0 / fps_);
    auto due = [&](uint64_t index) {
      return t_start_ + std::chrono::duration_cast<Duration>(period * static_cast<double>(index - index_at_start_));
    };
    // Behind by more than one period: skip frames without decoding them.
    while (clock_.mono_now() > due(next_index_ + 1)) {
      if (!capture_.grab()) return make_error(ErrorCode::kUnavailable, describe() + " ended");
      ++next_index_;
      ++frame.dropped_before;
    }
    std::this_thread::sleep_until(due(next_index_));
  }
  if (!capture_.read(frame.image) || frame.image.empty()) {
    if (is_file() && source_.loop && next_index_ > 0) {
      // Start again without reporting a failure.
      capture_.set(cv::CAP_PROP_POS_FRAMES, 0);
      index_at_start_ = 0;
      next_index_ = 0;
      if (source_.real_time) t_start_ = clock_.mono_now();
      if (!capture_.read(frame.image) || frame.image.empty()) {
        return make_error(ErrorCode::kUnavailable, describe() + " cannot be rewound");
      }
    } else {
      return make_error(ErrorCode::kUnavailable, describe() + (is_file() ? " ended" : " stopped delivering frames"));
    }
  }
  if (is_file() && !source_.real_time) {
    // Decoded as fast as possible: frames are stamped with the video's own time line (from
    // the open, one period per frame, rewinds included) so speeds and windows stay true.
    const auto at = from_seconds(static_cast<double>(media_frames_) / fps_);
    frame.t_capture = utc_start_ + at;
    frame.t_capture_mono = t_start_ + at;
  } else {
    frame.t_capture = clock_.utc_now();
    frame.t_capture_mono = clock_.mono_now();
  }
  media_frames_ += 1 + frame.dropped_before;
  frame.index = next_index_++;
  return frame;
}

void stamp_from_device(Frame& frame, std::optional<MonoTime> device_stamp, const Clock& clock) {
  const MonoTime now_mono = clock.mono_now();
  const UtcTime now_utc = clock.utc_now();
  MonoTime stamp = now_mono;
  if (device_stamp && *device_stamp <= now_mono && now_mono - *device_stamp < std::chrono::seconds(5)) stamp = *device_stamp;
  frame.t_capture_mono = stamp;
  frame.t_capture = now_utc - std::chrono::duration_cast<Duration>(now_mono - stamp);
}

Result<std::unique_ptr<FrameSource>> make_frame_source(const config::SourceConfig& source, const Clock& clock) {
  switch (source.kind) {
    case config::SourceKind::kFile:
    case config::SourceKind::kUrl:
      return std::unique_ptr<FrameSource>(std::make_unique<VideoFileSource>(source, clock));
    case config::SourceKind::kImages:
      return std::unique_ptr<FrameSource>(std::make_unique<ImageDirectorySource>(source, clock));
    case config::SourceKind::kV4l2:
      return std::unique_ptr<FrameSource>(std::make_unique<V4l2Source>(source, clock));
    case config::SourceKind::kLibcamera:
#if LIVEMAP_HAVE_LIBCAMERA
      return std::unique_ptr<FrameSource>(std::make_unique<LibcameraSource>(source, clock));
#else
      return make_error(ErrorCode::kUnavailable, "source kind libcamera: this livemap-edge was built without libcamera (install libcamera-dev and rebuild); use kind v4l2, file or url");
#endif
    case config::SourceKind::kSimulated:
      return make_error(ErrorCode::kInvalidArgument, "source kind simulated: made from the whole camera config (edge/sim, SimulatedSource), not here");
  }
  return make_error(ErrorCode::kInvalidArgument, "unknown source kind");
}

}  // namespace livemap::edge
