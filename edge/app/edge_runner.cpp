#include "edge/app/edge_runner.hpp"

#include <cmath>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "common/core/version.hpp"

namespace livemap::edge {

void FrameStats::on_frame(MonoTime t, uint32_t dropped_before) {
  ++frames_total_;
  drops_total_ += dropped_before;
  last_frame_ = t;
  if (!window_start_) {
    window_start_ = t;
    frames_at_window_start_ = frames_total_ - 1;
  }
}

double FrameStats::take_fps(MonoTime now) {
  if (!window_start_) return 0;
  const double dt = std::chrono::duration<double>(now - *window_start_).count();
  const uint64_t frames = frames_total_ - frames_at_window_start_;
  // A slow source (a sky camera's stills every few seconds) has fewer frames than heartbeats:
  // keep counting until the window holds a few frames, or 60 s have passed.
  if (frames < 3 && dt < 60 && last_fps_ >= 0) return last_fps_;
  last_fps_ = dt > 0 ? static_cast<double>(frames) / dt : 0;
  window_start_ = now;
  frames_at_window_start_ = frames_total_;
  return last_fps_;
}

EdgeRunner::EdgeRunner(config::CameraConfig config, std::unique_ptr<FrameSource> source, RecordPublisher& publisher,
                       const Clock& clock, Backoff backoff, const Outbox* outbox, ReliableSink reliable)
    : config_(std::move(config)),
      source_(std::move(source)),
      feed_(dynamic_cast<const DetectionFeed*>(source_.get())),
      publisher_(publisher),
      clock_(clock),
      backoff_(backoff),
      outbox_(outbox),
      reliable_(std::move(reliable)),
      log_(log::component("edge.runner")) {}

Status EdgeRunner::configure_sky() {
  if (config_.role != config::CameraRole::kSky) return ok();
  auto stage = SkyStage::create(config_);
  if (!stage) return std::move(stage).error().with_context("sky camera " + config_.id);
  sky_ = std::move(*stage);
  log_->info("sky analysis: {}, every {} s, windows of {} s", sky_->analyzer().classifier().describe(), config_.sky.analysis_period_s,
             config_.sky.window_s);
  return ok();
}

Status EdgeRunner::configure_street(std::unique_ptr<Georeferencing> georef) {
  if (config_.role != config::CameraRole::kStreet) return ok();
  const double fps = config_.source.fps_override > 0 ? config_.source.fps_override : 10.0;
  auto pipeline = StreetPipeline::create(config_, *georef, fps);
  if (!pipeline) return std::move(pipeline).error();
  georef_ = std::move(georef);
  street_ = std::move(*pipeline);
  street_fps_ = fps;
  log_->info("street pipeline: {}", street_->describe());
  const auto t0 = std::chrono::steady_clock::now();
  coverage_ = ground_coverage(*georef_, CoverageOptions{.min_person_px = config_.georef.coverage_min_person_px});
  log_->info("ground coverage: {} points, {:.0f} m² ({:.0f} m² seen where a person is at least {:.0f} px tall), in {:.0f} ms",
             coverage_.ring.size(), coverage_.area_m2, coverage_.filled_area_m2, config_.georef.coverage_min_person_px,
             std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  return ok();
}

void EdgeRunner::on_frame(const Frame& frame) {
  if (street_) {
    std::vector<Detection> given;
    if (feed_) given = feed_->detections_of(frame.index);
    auto out = street_->process(frame, feed_ ? &given : nullptr);
    for (const auto& o : out.objects) {
      if (auto st = publisher_.publish(o); !st) log_->debug("ObjectState not sent: {}", st.error().message);
    }
    for (auto& r : out.reliable) {
      if (!reliable_) break;
      if (auto st = reliable_(r); !st) log_->error("record not stored: {}", st.error().message);
    }
    return;
  }
  if (!sky_) return;
  auto obs = sky_->on_frame(frame);
  if (!obs) {
    log_->warn("sky analysis of frame {}: {}", frame.index, obs.error().message);
    return;
  }
  if (!*obs || !reliable_) return;
  ReliableRecord r = std::move(**obs);
  if (auto st = reliable_(r); !st) log_->error("SkyObservation not stored: {}", st.error().message);
}

void EdgeRunner::attach(Appliance* appliance, ServiceNotifier* notifier, std::string thermal_zone) {
  appliance_ = appliance;
  notifier_ = notifier;
  thermal_zone_ = std::move(thermal_zone);
}

EdgeRunner::~EdgeRunner() { stop(); }

Status EdgeRunner::start() {
  std::lock_guard lock(mu_);
  if (started_) return make_error(ErrorCode::kInternal, "EdgeRunner started twice");
  started_ = true;
  stopping_ = false;
  t_started_ = clock_.mono_now();
  link_seen_ = t_started_;
  capture_thread_ = std::thread([this] { capture_loop(); });
  health_thread_ = std::thread([this] { health_loop(); });
  return ok();
}

void EdgeRunner::stop() {
  {
    std::lock_guard lock(mu_);
    if (!started_ || stopping_) return;
    stopping_ = true;
    state_ = EdgeState::kStopping;
  }
  wake_.notify_all();
  if (capture_thread_.joinable()) capture_thread_.join();
  if (health_thread_.joinable()) health_thread_.join();
  if (auto st = publisher_.publish(health()); !st) log_->warn("final heartbeat not sent: {}", st.error().message);
  source_->close();
  log_->info("stopped");
}

bool EdgeRunner::wait_or_stop(Duration d) {
  std::unique_lock lock(mu_);
  return !wake_.wait_for(lock, d, [this] { return stopping_; });
}

void EdgeRunner::capture_loop() {
  Duration delay{0};
  bool opened = false;
  for (;;) {
    {
      std::lock_guard lock(mu_);
      if (stopping_) return;
    }
    // A source that cannot open, fails or ends: report, wait (doubling), open again.
    auto back_off = [&](const std::string& why) {
      delay = backoff_.next(delay);
      {
        std::lock_guard lock(mu_);
        state_ = EdgeState::kNoSource;
        ++reconnects_;
      }
      log_->warn("{}; reopening in {} ms", why, std::chrono::duration_cast<std::chrono::milliseconds>(delay).count());
      return wait_or_stop(delay);
    };
    if (!opened) {
      if (auto st = source_->open(); !st) {
        if (!back_off(st.error().message)) return;
        continue;
      }
      opened = true;
      log_->info("capturing from {} at {:.2f} fps", source_->describe(), source_->fps());
      source_fps_.store(source_->fps());
      if (street_ && std::fabs(street_fps_ - source_->fps()) > 0.01 && source_->fps() > 0) {
        // The pipeline's time constants (frames to maturity, nominal frame interval) follow
        // the rate the source really delivers.
        if (auto p = StreetPipeline::create(config_, *georef_, source_->fps())) {
          street_ = std::move(*p);
          street_fps_ = source_->fps();
        }
      }
    }
    auto frame = source_->read();
    if (!frame) {
      source_->close();
      opened = false;
      if (!back_off(frame.error().message)) return;
      continue;
    }
    delay = Duration{0};
    {
      std::lock_guard lock(mu_);
      stats_.on_frame(frame->t_capture_mono, frame->dropped_before);
      if (state_ != EdgeState::kStopping) state_ = EdgeState::kRunning;
    }
    if (appliance_ && appliance_->snapshot().has_illuminator && !frame->image.empty() &&
        (!last_brightness_ || frame->t_capture_mono - *last_brightness_ >= std::chrono::seconds(1))) {
      // Scene brightness for the illuminator, once a second: mean luma of the frame.
      last_brightness_ = frame->t_capture_mono;
      const cv::Scalar m = cv::mean(frame->image);
      const double luma = frame->image.channels() >= 3 ? 0.114 * m[0] + 0.587 * m[1] + 0.299 * m[2] : m[0];
      appliance_->on_brightness(frame->t_capture_mono, luma);
    }
    on_frame(*frame);
  }
}

void EdgeRunner::health_loop() {
  const auto period = from_seconds(config_.health.period_s);
  // Supervision runs more often than heartbeats: the LED and the hub link follow within
  // 250 ms, and the watchdog is pinged at least twice per interval.
  Duration tick = std::min<Duration>(period, std::chrono::milliseconds(250));
  if (notifier_ && notifier_->watchdog_interval()) tick = std::min<Duration>(tick, *notifier_->watchdog_interval() / 2);
  MonoTime next_heartbeat = clock_.mono_now() + period;
  publish_camera_info_if_changed();
  for (;;) {
    if (!wait_or_stop(tick)) return;
    const MonoTime now = clock_.mono_now();
    supervise(now);
    publish_camera_info_if_changed();
    if (now < next_heartbeat) continue;
    next_heartbeat = std::max(next_heartbeat + period, now);
    {
      std::lock_guard lock(mu_);
      fps_ = stats_.take_fps(now);
    }
    if (auto st = publisher_.publish(health()); !st) log_->warn("heartbeat not sent: {}", st.error().message);
  }
}

void EdgeRunner::supervise(MonoTime now) {
  const bool connected = publisher_.hub_connected();
  EdgeState state;
  std::optional<MonoTime> last_frame;
  {
    std::lock_guard lock(mu_);
    state = state_;
    last_frame = stats_.last_frame();
    if (connected) {
      link_seen_ = now;
      if (link_lost_) {
        link_lost_ = false;
        ++hub_outages_;
        last_outage_s_ = static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::seconds>(now - link_lost_since_).count());
        const uint64_t held = outbox_ ? outbox_->stats().depth : 0;
        log_->info("hub link back after {} s (outage {}); {} records held in the outbox are being sent", last_outage_s_, hub_outages_, held);
      }
    } else if (!link_lost_ && now - link_seen_ >= from_seconds(config_.appliance.hub_link_grace_s)) {
      link_lost_ = true;
      link_lost_since_ = link_seen_;
      log_->warn("hub link lost: no hub on DDS for {:.0f} s; measuring on, records are held in the outbox",
                 std::chrono::duration<double>(now - link_seen_).count());
    }
  }
  if (appliance_) appliance_->set_status(state, !link_lost_);
  if (!notifier_) return;
  // READY once capture delivers frames (DDS was started before the runner); the watchdog is
  // pinged only while frames keep coming, so a stalled capture gets the unit restarted.
  const Duration gap = from_seconds(config_.appliance.watchdog_frame_gap_s);
  const bool frames_flow = last_frame && now - *last_frame < gap;
  // The status line (systemctl status, and the update health check, which waits for "hub link
  // up") follows the hub link from READY on.
  const auto status_text = [&] {
    return fmt::format("capturing camera {} from {}; hub link {}", config_.id, source_->describe(), connected ? "up" : "down");
  };
  if (frames_flow && !ready_sent_) {
    ready_sent_ = true;
    status_link_ = connected;
    notifier_->ready(status_text());
    log_->info("ready: frames are flowing");
  } else if (ready_sent_ && connected != status_link_) {
    status_link_ = connected;
    notifier_->status(status_text());
  }
  if (frames_flow) notifier_->watchdog();
}

CameraInfo EdgeRunner::camera_info() const {
  const double source = source_fps_.load();
  const double fps = source > 0 ? source : (config_.source.fps_override > 0 ? config_.source.fps_override : 0.0);
  return make_camera_info(config_.id, georef_.get(), coverage_, config_.image.width, config_.image.height, fps, clock_.utc_now());
}

void EdgeRunner::publish_camera_info_if_changed() {
  CameraInfo info = camera_info();
  if (info.geometry_hash == info_sent_hash_ && std::fabs(info.fps - info_sent_fps_) < 1e-3) return;
  if (auto st = publisher_.publish(info); !st) {
    if (!info_warned_) log_->warn("CameraInfo not sent: {}", st.error().message);
    info_warned_ = true;
    return;
  }
  info_warned_ = false;
  info_sent_hash_ = info.geometry_hash;
  info_sent_fps_ = info.fps;
  log_->info("CameraInfo sent: {} coverage points, {:.0f} m², {:.2f} fps", info.coverage_in_site_m.size(), info.coverage_area_m2, info.fps);
}

EdgeHealth EdgeRunner::health() const {
  std::lock_guard lock(mu_);
  EdgeHealth h;
  h.camera_id = config_.id;
  h.t_sent = clock_.utc_now();
  h.state = state_;
  h.fps = fps_;
  h.frames_total = stats_.frames_total();
  h.drops_total = stats_.drops_total();
  h.uptime_s = static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::seconds>(clock_.mono_now() - t_started_).count());
  h.temperature_c = read_temperature_c(thermal_zone_);
  const KernelClock kc = read_kernel_clock();
  h.clock_sync = kc.sync;
  h.clock_max_error_ms = kc.max_error_ms;
  if (appliance_) {
    const Appliance::Snapshot a = appliance_->snapshot();
    h.tamper = a.tamper;
    h.tamper_changed = a.tamper_changed;
    h.tamper_events = a.tamper_events;
    h.illuminator_on = a.illuminator_on;
  }
  h.hub_outages = hub_outages_;
  h.last_outage_s = last_outage_s_;
  if (outbox_) {
    const OutboxStats o = outbox_->stats();
    h.outbox_depth = static_cast<uint32_t>(std::min<uint64_t>(o.depth, UINT32_MAX));
    h.last_seq = o.last_seq;
    h.outbox_floor_seq = o.floor_seq;
  }
  h.source_reconnects = reconnects_;
  h.software_version = kVersion;
  h.board = config_.board;
  return h;
}

}  // namespace livemap::edge
