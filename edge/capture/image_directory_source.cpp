#include "edge/capture/image_directory_source.hpp"

#include <algorithm>
#include <thread>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

namespace livemap::edge {

ImageDirectorySource::ImageDirectorySource(config::SourceConfig source, const Clock& clock)
    : source_(std::move(source)), clock_(clock), fps_(source_.fps_override > 0 ? source_.fps_override : 1.0) {}

std::string ImageDirectorySource::describe() const { return "images " + source_.uri; }

Status ImageDirectorySource::open() {
  std::error_code ec;
  if (!std::filesystem::is_directory(source_.uri, ec)) {
    return make_error(ErrorCode::kNotFound, "image directory " + source_.uri + " does not exist");
  }
  files_.clear();
  for (const auto& e : std::filesystem::directory_iterator(source_.uri, ec)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg")) files_.push_back(e.path());
  }
  if (ec) return make_error(ErrorCode::kIo, "listing " + source_.uri + ": " + ec.message());
  if (files_.empty()) return make_error(ErrorCode::kNotFound, "image directory " + source_.uri + " holds no PNG or JPEG image");
  std::sort(files_.begin(), files_.end());
  next_ = 0;
  index_ = 0;
  t_start_ = clock_.mono_now();
  return ok();
}

Result<Frame> ImageDirectorySource::read() {
  if (files_.empty()) return make_error(ErrorCode::kUnavailable, describe() + " is not open");
  if (next_ >= files_.size()) {
    if (!source_.loop) return make_error(ErrorCode::kUnavailable, describe() + " ended");
    next_ = 0;
  }
  if (source_.real_time) {
    const auto due = t_start_ + from_seconds(index_ / fps_);
    std::this_thread::sleep_until(due);
  }
  Frame frame;
  const auto& file = files_[next_++];
  frame.image = cv::imread(file.string(), cv::IMREAD_COLOR);
  if (frame.image.empty()) return make_error(ErrorCode::kUnavailable, file.string() + ": not a readable image");
  frame.t_capture = clock_.utc_now();
  frame.t_capture_mono = clock_.mono_now();
  frame.index = index_++;
  return frame;
}

}  // namespace livemap::edge
