// The edge unit's lifecycle: configure (constructor, no threads), start (capture and health
// threads), stop (final STOPPING heartbeat, threads joined). Perception stages plug into the
// capture loop; for now each frame updates the frame statistics.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>

#include "common/config/livemap_config.hpp"
#include "common/core/service_notifier.hpp"
#include "common/core/log.hpp"
#include "common/core/time.hpp"
#include "common/records/ports.hpp"
#include "edge/capture/frame_source.hpp"
#include "edge/app/coverage.hpp"
#include "edge/app/georeferencing.hpp"
#include "edge/app/sky_stage.hpp"
#include "edge/app/street_pipeline.hpp"
#include "edge/appliance/appliance.hpp"
#include "edge/outbox/outbox.hpp"

namespace livemap::edge {

// Reconnect delays: doubling from `initial` up to `max`, reset after a good frame.
struct Backoff {
  Duration initial = std::chrono::milliseconds(500);
  Duration max = std::chrono::seconds(30);
  Duration next(Duration previous) const {
    if (previous.count() == 0) return initial;
    return std::min(max, previous * 2);
  }
};

// Frame-rate bookkeeping, separate from the threads so it can be tested with a FakeClock.
class FrameStats {
 public:
  void on_frame(MonoTime t, uint32_t dropped_before);
  // Frames per second since the window started; the window is reset once it holds at least
  // three frames or 60 s (until then the previous figure is returned).
  double take_fps(MonoTime now);
  uint64_t frames_total() const { return frames_total_; }
  uint64_t drops_total() const { return drops_total_; }
  std::optional<MonoTime> last_frame() const { return last_frame_; }

 private:
  uint64_t frames_total_ = 0;
  uint64_t drops_total_ = 0;
  uint64_t frames_at_window_start_ = 0;
  double last_fps_ = -1;  // none yet
  std::optional<MonoTime> window_start_;
  std::optional<MonoTime> last_frame_;
};

class EdgeRunner {
 public:
  // Where reliable records (sky and segment observations, movable events) go: the outbox
  // sender in the edge process, a vector in tests.
  using ReliableSink = std::function<Status(ReliableRecord&)>;

  // `outbox` (may be null) is only read, for the heartbeat's depth and sequence numbers.
  EdgeRunner(config::CameraConfig config, std::unique_ptr<FrameSource> source, RecordPublisher& publisher,
             const Clock& clock, Backoff backoff = {}, const Outbox* outbox = nullptr, ReliableSink reliable = {});
  // The sky stage of a role: sky camera; fails on a broken sky config (mask, model).
  Status configure_sky();
  // The perception pipeline of a role: street camera, on the georeferencing prepared at
  // start; fails on a broken detector config (model, mask). Without it, frames are only counted.
  Status configure_street(std::unique_ptr<Georeferencing> georef);
  // The unit's board (LED, tamper switch, illuminator; may be null), the service manager to
  // tell READY / WATCHDOG (may be null) and the board's thermal zone file (may be empty).
  // Before start().
  void attach(Appliance* appliance, ServiceNotifier* notifier, std::string thermal_zone);
  ~EdgeRunner();
  Status start();
  void stop();

  // The heartbeat as it would be sent now.
  EdgeHealth health() const;
  // The camera's geometry as it would be sent now (CameraInfo).
  CameraInfo camera_info() const;

 private:
  void capture_loop();
  void on_frame(const Frame& frame);
  void health_loop();
  // Every health tick: the hub link's state, the LED pattern, READY and the watchdog ping.
  void supervise(MonoTime now);
  bool wait_or_stop(Duration d);  // false when stopping
  // Sends CameraInfo when it differs from the last one sent (at start, a new frame rate).
  void publish_camera_info_if_changed();

  config::CameraConfig config_;
  std::unique_ptr<FrameSource> source_;
  const DetectionFeed* feed_ = nullptr;  // the source, when it gives each frame's detections
  RecordPublisher& publisher_;
  const Clock& clock_;
  Backoff backoff_;
  const Outbox* outbox_;
  ReliableSink reliable_;
  std::unique_ptr<SkyStage> sky_;
  std::unique_ptr<Georeferencing> georef_;
  std::unique_ptr<StreetPipeline> street_;
  double street_fps_ = 0;
  GroundCoverage coverage_;              // from the georeferencing, at configure_street
  std::atomic<double> source_fps_{0};    // the rate the source delivers (the capture thread sets it)
  uint64_t info_sent_hash_ = 0;          // health thread: the last CameraInfo sent (geometry, fps)
  double info_sent_fps_ = -1;
  bool info_warned_ = false;
  Appliance* appliance_ = nullptr;
  ServiceNotifier* notifier_ = nullptr;
  std::string thermal_zone_;
  log::Logger log_;

  mutable std::mutex mu_;
  std::condition_variable wake_;
  bool stopping_ = false;
  bool started_ = false;
  FrameStats stats_;
  EdgeState state_ = EdgeState::kBooting;
  double fps_ = 0;
  uint32_t reconnects_ = 0;
  MonoTime t_started_{};
  // The hub link (supervise(), health thread).
  bool link_lost_ = false;
  MonoTime link_seen_{};
  MonoTime link_lost_since_{};
  uint32_t hub_outages_ = 0;
  uint32_t last_outage_s_ = 0;
  bool ready_sent_ = false;
  bool status_link_ = false;  // the hub link the last status line gave
  std::optional<MonoTime> last_brightness_;

  std::thread capture_thread_;
  std::thread health_thread_;
};

}  // namespace livemap::edge
