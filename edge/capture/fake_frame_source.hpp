// A frame source for tests: synthetic frames on demand, with scripted failures.
#pragma once

#include <atomic>
#include <chrono>
#include <thread>

#include <opencv2/core.hpp>

#include "edge/capture/frame_source.hpp"

namespace livemap::edge {

class FakeFrameSource final : public FrameSource {
 public:
  struct Script {
    int width = 64, height = 48;
    double fps = 100;
    uint64_t frames_before_failure = UINT64_MAX;  // read() fails after this many frames
    int failed_opens = 0;                         // open() fails this many times first
    double stall_s = 0;                           // the failing read() first hangs this long (a stuck camera)
  };
  FakeFrameSource(Script script, const Clock& clock) : script_(script), clock_(clock) {}

  Status open() override {
    ++opens_;
    if (failed_opens_so_far_ < script_.failed_opens) {
      ++failed_opens_so_far_;
      return make_error(ErrorCode::kUnavailable, "fake source refuses to open");
    }
    open_ = true;
    served_since_open_ = 0;
    return ok();
  }
  Result<Frame> read() override {
    if (!open_) return make_error(ErrorCode::kUnavailable, "fake source is closed");
    if (served_since_open_ >= script_.frames_before_failure) {
      if (script_.stall_s > 0) {
        std::this_thread::sleep_for(std::chrono::duration<double>(script_.stall_s));
        ++stalls_;
      }
      return make_error(ErrorCode::kUnavailable, "fake source failed");
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(1.0 / script_.fps));
    Frame f;
    f.image = cv::Mat(script_.height, script_.width, CV_8UC3, cv::Scalar(static_cast<double>(index_ % 256), 0, 0));
    f.t_capture = clock_.utc_now();
    f.t_capture_mono = clock_.mono_now();
    f.index = index_++;
    ++served_since_open_;
    return f;
  }
  void close() override { open_ = false; }
  double fps() const override { return script_.fps; }
  std::string describe() const override { return "fake"; }
  int opens() const { return opens_.load(); }
  int stalls() const { return stalls_.load(); }

 private:
  Script script_;
  const Clock& clock_;
  bool open_ = false;
  uint64_t index_ = 0;
  uint64_t served_since_open_ = 0;
  int failed_opens_so_far_ = 0;
  std::atomic<int> opens_{0};
  std::atomic<int> stalls_{0};
};

}  // namespace livemap::edge
