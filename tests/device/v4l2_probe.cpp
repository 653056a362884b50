// Runs inside the test VM (tests/device/run_vivid_test.sh): captures from the vivid driver
// through livemap's V4L2 backend and prints one line "V4L2-PROBE {json}" with what it saw.
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "edge/capture/v4l2_source.hpp"

int main(int argc, char** argv) {
  using namespace livemap;
  const std::string device = argc > 1 ? argv[1] : "/dev/video0";
  const int frames = argc > 2 ? std::stoi(argv[2]) : 30;
  SystemClock clock;
  nlohmann::json out = {{"device", device}};
  for (const auto format : {config::PixelFormat::kYuyv, config::PixelFormat::kMjpeg}) {
    config::SourceConfig c{.kind = config::SourceKind::kV4l2, .uri = device, .format = format, .width = 640, .height = 480};
    edge::V4l2Source src(c, clock);
    const std::string name = format == config::PixelFormat::kYuyv ? "yuyv" : "mjpeg";
    nlohmann::json r;
    if (auto st = src.open(); !st) {
      r["error"] = st.error().message;
      out[name] = r;
      continue;
    }
    r["describe"] = src.describe();
    int good = 0, increasing = 0;
    uint32_t dropped = 0;
    double first_mean = -1, mean_change = 0;
    MonoTime previous{};
    for (int i = 0; i < frames; ++i) {
      auto f = src.read();
      if (!f) {
        r["read_error"] = f.error().message;
        break;
      }
      if (f->image.cols == 640 && f->image.rows == 480 && f->image.type() == CV_8UC3) ++good;
      if (i > 0 && f->t_capture_mono > previous) ++increasing;
      previous = f->t_capture_mono;
      dropped += f->dropped_before;
      const double m = cv::mean(f->image)[0] + cv::mean(f->image)[1] + cv::mean(f->image)[2];
      if (first_mean < 0) first_mean = m;
      mean_change = std::max(mean_change, std::abs(m - first_mean));
      if (i == 0) r["first_frame_nonblack"] = m > 30;
    }
    r["frames_ok"] = good;
    r["stamps_increasing"] = increasing;
    r["dropped"] = dropped;
    r["fps"] = src.fps();
    out[name] = r;
    src.close();
  }
  std::printf("V4L2-PROBE %s\n", out.dump().c_str());
  std::fflush(stdout);
  return 0;
}
