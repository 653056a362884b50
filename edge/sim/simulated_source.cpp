#include "edge/sim/simulated_source.hpp"

#include <chrono>
#include <cmath>
#include <functional>
#include <thread>

#include <fmt/format.h>

namespace livemap::edge::sim {
namespace {

bool same_site(const config::SiteConfig& a, const config::SiteConfig& b) {
  if (a.crs_epsg != b.crs_epsg || a.origin_in_crs.size() != b.origin_in_crs.size()) return false;
  for (std::size_t i = 0; i < a.origin_in_crs.size(); ++i) {
    if (std::fabs(a.origin_in_crs[i] - b.origin_in_crs[i]) > 1e-6) return false;
  }
  return true;
}

}  // namespace

Result<std::unique_ptr<SimulatedSource>> SimulatedSource::create(const config::CameraConfig& camera, const Clock& clock) {
  if (camera.source.kind != config::SourceKind::kSimulated) return make_error(ErrorCode::kInvalidArgument, "source.kind is not simulated");
  auto scenario = livemap::sim::Scenario::load(camera.source.scenario);
  if (!scenario) return std::move(scenario).error().with_context("source.scenario");
  if (!same_site(camera.site, (*scenario)->config.site)) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("source.scenario {}: its site (EPSG:{}) is not the camera's site (EPSG:{}); both must name the same CRS and origin",
                                  camera.source.scenario.string(), (*scenario)->config.site.crs_epsg, camera.site.crs_epsg));
  }
  auto model = geo::CameraModel::from_config(camera);
  if (!model) return std::move(model).error().with_context("camera " + camera.id);
  const auto& d = (*scenario)->config.detection;
  livemap::sim::ViewOptions options;
  options.miss_rate = d.miss_rate;
  options.pixel_noise_px = d.pixel_noise_px;
  options.pixel_noise_share = d.pixel_noise_share;
  options.false_alarms_per_frame = d.false_alarms_per_frame;
  livemap::sim::View view(camera.id, *model, options);
  return std::unique_ptr<SimulatedSource>(new SimulatedSource(camera, clock, std::move(*scenario), std::move(view)));
}

SimulatedSource::SimulatedSource(const config::CameraConfig& camera, const Clock& clock, std::unique_ptr<livemap::sim::Scenario> scenario,
                                 livemap::sim::View view)
    : camera_(camera), clock_(clock), scenario_(std::move(scenario)), view_(std::move(view)) {
  view_.set_surface(scenario_->ground.get(), scenario_->caster.get());
  fps_ = camera.source.fps_override > 0 ? camera.source.fps_override : 10.0;
  rng_.seed(std::hash<std::string>{}(camera.id));
  // False alarms stand near where the optical axis meets the ground.
  const auto& cam = view_.camera();
  const geo::Ray axis = cam.ray_through({cam.width() / 2.0, cam.height() * 0.6});
  Eigen::Vector3d centre = cam.centre_in_site() + axis.direction * 30;
  if (scenario_->caster) {
    if (auto hit = scenario_->caster->cast(axis, 300); hit.hit()) centre = hit.point;
  }
  false_alarm_area_ = {Eigen::Vector2d(centre.x() - 25, centre.y() - 25), Eigen::Vector2d(centre.x() + 25, centre.y() + 25)};
}

std::string SimulatedSource::describe() const {
  return fmt::format("simulated scenario {} ({}, {} segments)", scenario_->config.name, camera_.source.scenario.string(),
                     scenario_->network->segments().size());
}

Status SimulatedSource::open() {
  epoch_ = livemap::sim::scenario_epoch(camera_.source.epoch_unix_s, clock_.utc_now());
  next_frame_ = -1;
  return ok();
}

Result<Frame> SimulatedSource::read() {
  const double period = 1.0 / fps_;
  const UtcTime now = clock_.utc_now();
  const double since_epoch = std::chrono::duration<double>(now - epoch_).count();
  // The next frame on the epoch's grid; a late reader skips the frames it missed.
  const auto due = static_cast<int64_t>(std::ceil(since_epoch / period - 1e-9));
  uint32_t dropped = 0;
  if (next_frame_ < 0 || due > next_frame_) {
    if (next_frame_ >= 0) dropped = static_cast<uint32_t>(due - next_frame_);
    next_frame_ = due;
  }
  const UtcTime t = epoch_ + from_seconds(static_cast<double>(next_frame_) * period);
  if (t > now) std::this_thread::sleep_for(t - now);
  ++next_frame_;
  if (!scenario_->advance_to(t, epoch_)) {
    return make_error(ErrorCode::kUnavailable, fmt::format("the scenario starts at {} (epoch less warmup_s); it is {}",
                                                           (epoch_ - from_seconds(scenario_->config.warmup_s)).iso8601(), t.iso8601()));
  }
  const double sim_t = scenario_->network->time();
  std::vector<livemap::sim::Walker> walkers;
  const Eigen::Vector3d c = view_.camera().centre_in_site();
  const double max_range = camera_.georef.max_range_m;
  for (const auto& a : scenario_->network->agents()) {
    if ((a.xy - Eigen::Vector2d(c.x(), c.y())).norm() > max_range) continue;
    livemap::sim::Walker w;
    w.id = a.id;
    w.object_class = a.object_class;
    w.height_m = a.height_m;
    w.length_m = a.length_m;
    w.width_m = a.width_m;
    const Eigen::Vector2d dir(std::cos(a.heading_rad), std::sin(a.heading_rad));
    w.t = {sim_t - 0.1, sim_t};
    w.xy = {a.xy - dir * std::max(a.speed_mps * 0.1, 1e-3), a.xy};
    walkers.push_back(std::move(w));
  }
  last_ = view_.detect(view_.sightings(walkers, sim_t), false_alarm_area_, rng_);
  Frame f;
  f.index = index_++;
  f.dropped_before = dropped;
  const MonoTime mono_now = clock_.mono_now();
  const UtcTime utc_now = clock_.utc_now();
  f.t_capture = t;
  f.t_capture_mono = mono_now - std::chrono::duration_cast<MonoTime::duration>(utc_now - t);
  last_index_ = f.index;
  return f;
}

std::vector<Detection> SimulatedSource::detections_of(uint64_t frame_index) const {
  return frame_index == last_index_ ? last_ : std::vector<Detection>{};
}

}  // namespace livemap::edge::sim
