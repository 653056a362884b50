// Runs inside the test VM (tests/device/run_vimc_test.sh): livemap's libcamera source
// against the kernel's vimc driver through Debian's libcamera (its vimc pipeline handler and
// IPA). Prints one line "LIBCAMERA-PROBE {json}" with what it saw:
//   cameras     what libcamera enumerates, and the VideoRecording sizes of the camera
//   refusal     the source's answer to an unknown camera id (it lists the cameras found)
//   capture     SECONDS of frames through LibcameraSource: count, size, sensor stamps
//               strictly increasing, drops (sequence gaps and failed buffers)
//   restart     close and open again, a second run of frames
//   recovery    the edge runner (its real back-off) on the source while the vimc device is
//               unbound from its driver for UNBOUND_S seconds and bound again: when the runner
//               saw the loss, and how long after the rebind it captured again
//   libcamera_probe CAMERA_ID SECONDS UNBOUND_S MIN_WIDTH
#include <algorithm>
#include <fstream>
#include <string>
#include <thread>

#include <libcamera/libcamera.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "edge/app/edge_runner.hpp"
#include "edge/capture/libcamera_source.hpp"

namespace {

using namespace livemap;
using nlohmann::json;

class HealthPublisher final : public RecordPublisher {
 public:
  Status publish(const EdgeHealth&) override { return ok(); }
  Status publish(const ObjectState&) override { return ok(); }
  Status publish(const SegmentObservation&) override { return ok(); }
  Status publish(const SkyObservation&) override { return ok(); }
  Status publish(const MovableObjectEvent&) override { return ok(); }
  Status publish(const CameraInfo&) override { return ok(); }
  bool hub_connected() const override { return true; }
};

// The cameras libcamera enumerates, with the VideoRecording sizes of `id`; `chosen` is the
// smallest BGR888 size at least `min_width` wide that the pipeline accepts as it is (vimc's
// handler aligns sizes to its scaler's constraints, so not every listed size validates
// unchanged).
json enumerate(const std::string& id, int min_width, libcamera::Size& chosen) {
  json out = json::array();
  libcamera::CameraManager manager;
  if (manager.start() != 0) return out;
  for (const auto& camera : manager.cameras()) {
    json c = {{"id", camera->id()}};
    if (camera->id() == id && camera->acquire() == 0) {
      if (auto cfg = camera->generateConfiguration({libcamera::StreamRole::VideoRecording}); cfg && !cfg->empty()) {
        const auto& formats = cfg->at(0).formats();
        json sizes = json::object();
        for (const auto& pf : formats.pixelformats()) {
          json list = json::array();
          for (const auto& s : formats.sizes(pf)) list.push_back(s.toString());
          sizes[pf.toString()] = list;
        }
        c["video_recording"] = {{"default", cfg->at(0).toString()}, {"sizes", sizes}};
        std::vector<libcamera::Size> candidates = formats.sizes(libcamera::formats::BGR888);
        std::sort(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) { return a.width * a.height < b.width * b.height; });
        for (const auto& size : candidates) {
          if (static_cast<int>(size.width) < min_width) continue;
          cfg->at(0).pixelFormat = libcamera::formats::BGR888;
          cfg->at(0).size = size;
          if (cfg->validate() == libcamera::CameraConfiguration::Valid) {
            chosen = size;
            break;
          }
        }
        c["accepted_as_is"] = chosen.toString();
      }
      camera->release();
    }
    out.push_back(c);
  }
  manager.stop();
  return out;
}

// Frames for `seconds` through an open source.
json capture(edge::LibcameraSource& src, double seconds, int width, int height) {
  json r;
  int frames = 0, right_size = 0, increasing = 0;
  uint64_t dropped = 0;
  double first_sum = -1;
  MonoTime first{}, previous{};
  std::vector<double> intervals_ms;
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < until) {
    auto f = src.read();
    if (!f) {
      r["read_error"] = f.error().message;
      break;
    }
    if (f->image.cols == width && f->image.rows == height && f->image.type() == CV_8UC3) ++right_size;
    if (frames == 0) {
      first = f->t_capture_mono;
      const auto m = cv::mean(f->image);
      first_sum = m[0] + m[1] + m[2];
    } else {
      if (f->t_capture_mono > previous) ++increasing;
      intervals_ms.push_back(std::chrono::duration<double, std::milli>(f->t_capture_mono - previous).count());
    }
    previous = f->t_capture_mono;
    dropped += f->dropped_before;
    ++frames;
  }
  r["frames"] = frames;
  r["right_size"] = right_size;
  r["stamps_increasing"] = increasing;  // of frames - 1
  r["dropped"] = dropped;
  // vimc numbers only the frames it could hand over, so a frame made while no buffer was
  // queued leaves no sequence gap: the sensor stamps' spacing shows it instead.
  if (!intervals_ms.empty()) {
    std::vector<double> sorted = intervals_ms;
    std::sort(sorted.begin(), sorted.end());
    const double median = sorted[sorted.size() / 2];
    r["interval_median_ms"] = median;
    r["interval_max_ms"] = sorted.back();
    r["intervals_over_1_5_median"] = std::count_if(sorted.begin(), sorted.end(), [&](double v) { return v > 1.5 * median; });
  }
  r["first_frame_nonblack"] = first_sum > 30;
  r["span_s"] = std::chrono::duration<double>(previous - first).count();
  r["fps"] = frames > 1 ? (frames - 1) / std::chrono::duration<double>(previous - first).count() : 0.0;
  return r;
}

// The vimc platform device's driver binding (sysfs), as unplugging the camera would.
bool write_sysfs(const std::string& file, const std::string& value) {
  std::ofstream f(file);
  f << value;
  f.flush();
  return static_cast<bool>(f);
}

json recovery(const config::SourceConfig& source, double unbound_s) {
  using namespace std::chrono;
  json r;
  SystemClock clock;
  HealthPublisher publisher;
  config::CameraConfig camera;
  camera.id = "vimc";
  camera.board = "x86-generic";
  camera.health.period_s = 0.2;
  const edge::Backoff backoff;  // the runner's defaults, as livemap-edge runs it
  auto src = std::make_unique<edge::LibcameraSource>(source, clock);
  edge::EdgeRunner runner(camera, std::move(src), publisher, clock, backoff);
  if (auto st = runner.start(); !st) {
    r["error"] = st.error().message;
    return r;
  }
  auto wait_for = [&](auto pred, duration<double> limit) {
    const auto until = steady_clock::now() + limit;
    while (steady_clock::now() < until) {
      if (pred(runner.health())) return true;
      std::this_thread::sleep_for(milliseconds(20));
    }
    return false;
  };
  const bool running = wait_for([](const EdgeHealth& h) { return h.state == EdgeState::kRunning && h.frames_total > 10; }, seconds(30));
  r["running_before"] = running;
  const auto before = runner.health();
  const auto t_unbind = steady_clock::now();
  r["unbind_written"] = write_sysfs("/sys/bus/platform/drivers/vimc/unbind", "vimc.0");
  const bool lost = wait_for([](const EdgeHealth& h) { return h.state == EdgeState::kNoSource; }, seconds(10));
  r["loss_seen_ms"] = lost ? duration<double, std::milli>(steady_clock::now() - t_unbind).count() : -1.0;
  std::this_thread::sleep_until(t_unbind + duration<double>(unbound_s));
  const auto at_rebind = runner.health();
  const auto t_rebind = steady_clock::now();
  r["bind_written"] = write_sysfs("/sys/bus/platform/drivers/vimc/bind", "vimc.0");
  // The runner is between attempts: the next comes within its current delay, the one after
  // the reconnects it has made so far.
  Duration delay{0};
  for (uint32_t i = 0; i < at_rebind.source_reconnects - before.source_reconnects; ++i) delay = backoff.next(delay);
  r["reconnects_while_unbound"] = at_rebind.source_reconnects - before.source_reconnects;
  r["backoff_delay_ms"] = duration_cast<milliseconds>(delay).count();
  const uint64_t frames_at_rebind = at_rebind.frames_total;
  const bool back = wait_for([&](const EdgeHealth& h) { return h.state == EdgeState::kRunning && h.frames_total > frames_at_rebind + 5; },
                             seconds(60));
  r["recovered_ms"] = back ? duration<double, std::milli>(steady_clock::now() - t_rebind).count() : -1.0;
  r["frames_total"] = runner.health().frames_total;
  runner.stop();
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string id = argc > 1 ? argv[1] : "platform/vimc.0 Sensor B";
  const double seconds = argc > 2 ? std::stod(argv[2]) : 30;
  const double unbound_s = argc > 3 ? std::stod(argv[3]) : 3;
  const int min_width = argc > 4 ? std::stoi(argv[4]) : 640;
  SystemClock clock;
  json out = {{"camera", id}};
  libcamera::Size size;
  out["cameras"] = enumerate(id, min_width, size);
  const int width = static_cast<int>(size.width), height = static_cast<int>(size.height);
  out["size"] = {width, height};
  {
    config::SourceConfig bogus{.kind = config::SourceKind::kLibcamera, .uri = "no-such-camera"};
    edge::LibcameraSource src(bogus, clock);
    auto st = src.open();
    out["refusal"] = st ? std::string("opened") : st.error().message;
  }
  const config::SourceConfig source{.kind = config::SourceKind::kLibcamera, .uri = id, .width = width, .height = height};
  {
    edge::LibcameraSource src(source, clock);
    if (auto st = src.open(); !st) {
      out["open_error"] = st.error().message;
    } else {
      out["describe"] = src.describe();
      out["capture"] = capture(src, seconds, width, height);
      src.close();
      if (auto again = src.open(); !again) {
        out["restart"] = {{"open_error", again.error().message}};
      } else {
        out["restart"] = capture(src, 3, width, height);
      }
      src.close();
    }
  }
  out["recovery"] = recovery(source, unbound_s);
  std::printf("LIBCAMERA-PROBE %s\n", out.dump().c_str());
  std::fflush(stdout);
  return 0;
}
