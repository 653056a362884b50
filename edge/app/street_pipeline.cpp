#include "edge/app/street_pipeline.hpp"

#include <chrono>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

namespace livemap::edge {
namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

double seconds(MonoTime t) { return std::chrono::duration<double>(t.time_since_epoch()).count(); }

}  // namespace

ObjectState to_object_state(const Track& t, const std::string& camera_id, UtcTime t_capture, const std::string& segment_id) {
  ObjectState o;
  o.camera_id = camera_id;
  o.track_id = t.id;
  o.t_capture = t_capture;
  o.object_class = t.object_class();
  o.position_in_site_m = {t.x[0], t.x[1], t.z};
  const Eigen::Vector2d v = t.velocity();
  o.velocity_in_site_mps = {v.x(), v.y()};
  o.heading_deg = t.heading_deg();
  o.height_m = t.height_m.value().value_or(0);
  o.width_m = t.width_m.value().value_or(0);
  o.length_m = o.width_m;  // one camera cannot see depth; the footprint is taken as square
  o.confidence = std::clamp(t.confidence, 0.0, 1.0);
  o.segment_id = segment_id;
  o.position_sd = error_ellipse(t.p(0, 0), t.p(0, 1), t.p(1, 1));
  return o;
}

StreetPipeline::StreetPipeline(const config::CameraConfig& camera, const Georeferencing& georef, double fps,
                               std::unique_ptr<Detector> detector)
    : camera_(camera),
      georef_(georef),
      fps_(fps),
      detector_(std::move(detector)),
      background_(camera.background, cv::Size(camera.image.width, camera.image.height), fps),
      size_prior_(georef.has_pose ? &georef.camera : nullptr, georef.lut, cv::Size(camera.image.width, camera.image.height)),
      tracker_(camera.tracking, georef.lut, georef.has_pose ? &georef.camera : nullptr, fps),
      meter_(camera),
      wire_ids_(camera.privacy.max_track_id_age_s) {}

Result<std::unique_ptr<StreetPipeline>> StreetPipeline::create(const config::CameraConfig& camera, const Georeferencing& georef,
                                                               double fps) {
  // A count line must cross ground this camera sees: some point along it maps into the image.
  for (std::size_t i = 0; i < camera.count_lines.size(); ++i) {
    const auto& l = camera.count_lines[i].line_in_site;
    const Eigen::Vector2d a(l[0][0], l[0][1]), b(l[1][0], l[1][1]);
    bool seen = false;
    for (int k = 0; k <= 32 && !seen; ++k) seen = georef.pixel_of(a + (b - a) * (k / 32.0)).has_value();
    if (!seen) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("camera {}: count_lines[{}].line ({}): from ({}, {}) to ({}, {}) m it crosses no ground this camera sees "
                                    "(it maps outside the {}x{} image, behind the camera or beyond the horizon)",
                                    camera.id, i, camera.count_lines[i].id, a.x(), a.y(), b.x(), b.y(), camera.image.width, camera.image.height));
    }
  }
  auto detector = make_detector(camera.detector, cv::Size(camera.image.width, camera.image.height));
  if (!detector) return std::move(detector).error().with_context("camera " + camera.id);
  return std::unique_ptr<StreetPipeline>(new StreetPipeline(camera, georef, fps, std::move(*detector)));
}

std::string StreetPipeline::describe() const {
  return fmt::format("{}; background at {}x{}; {} segments, {} count lines", detector_->describe(), background_.working_size().width,
                     background_.working_size().height, camera_.segments.size(), camera_.count_lines.size());
}

MovableObjectEvent StreetPipeline::to_event(const MovableRegion& r) const {
  MovableObjectEvent e;
  e.camera_id = camera_.id;
  e.object_id = r.object_id;
  e.kind = r.kind;
  e.t_event = r.t_event;
  e.t_first_seen = r.t_first_seen;
  e.t_last_seen = r.t_event;
  // The footprint: the ground points under the region's lower outline (the part of an
  // object that touches the ground), as a convex polygon in the site frame.
  std::vector<cv::Point2f> ground;
  const auto& lut = georef_.lut;
  for (int i = 0; i <= 8; ++i) {
    const double u = r.box.x + (r.box.width - 1) * i / 8.0;
    // The lowest outline point in this column.
    double lowest = -1;
    for (std::size_t k = 0; k < r.outline.size(); ++k) {
      const auto& a = r.outline[k];
      const auto& b = r.outline[(k + 1) % r.outline.size()];
      if ((a.x - u) * (b.x - u) > 0 || a.x == b.x) continue;
      const double y = a.y + (b.y - a.y) * (u - a.x) / static_cast<double>(b.x - a.x);
      lowest = std::max(lowest, y);
    }
    if (lowest < 0) continue;
    if (auto p = lut.lookup(u, lowest - 1)) ground.emplace_back(static_cast<float>((*p)[0]), static_cast<float>((*p)[1]));
  }
  std::vector<cv::Point2f> hull;
  if (ground.size() >= 3) cv::convexHull(ground, hull);
  if (hull.size() < 3 && !ground.empty()) {
    // A line (seen edge-on): give it a 0.5 m depth away from the camera.
    cv::Point2f a = ground.front(), b = ground.back();
    const auto c = georef_.has_pose ? georef_.camera.centre_in_site() : Eigen::Vector3d(a.x, a.y - 1, 0);
    Eigen::Vector2d away(((a + b) / 2).x - c.x(), ((a + b) / 2).y - c.y());
    if (away.norm() < 1e-9) away = {0, 1};
    away = away.normalized() * 0.5;
    hull = {a, b, {b.x + static_cast<float>(away.x()), b.y + static_cast<float>(away.y())},
            {a.x + static_cast<float>(away.x()), a.y + static_cast<float>(away.y())}};
  }
  for (const auto& p : hull) e.footprint_in_site_m.push_back({p.x, p.y});
  return e;
}

FrameOutput StreetPipeline::process(const Frame& frame, const std::vector<Detection>* given) {
  FrameOutput out;
  const double t_s = seconds(frame.t_capture_mono);
  const double dt = last_t_ ? std::clamp(t_s - *last_t_, 0.0, 5.0 / fps_) : 1.0 / fps_;
  last_t_ = t_s;

  auto t0 = std::chrono::steady_clock::now();
  if (given) {
    ++frames_;
    detections_ = *given;
    if (camera_.detector.check_size) size_prior_.apply(detections_, &dropped_by_size_);
    times_.background = times_.detect = 0;
    return track_and_measure(frame, t_s, dt, true, std::move(out));
  }
  std::vector<cv::Rect> tracked;
  for (const auto& b : tracker_.moving_boxes()) {
    tracked.emplace_back(static_cast<int>(b.left), static_cast<int>(b.top), static_cast<int>(b.width + 1), static_cast<int>(b.height + 1));
  }
  background_.update(frame.image, tracked, frame.t_capture);
  for (const auto& r : background_.take_events()) {
    auto e = to_event(r);
    if (e.footprint_in_site_m.size() >= 3) out.reliable.emplace_back(std::move(e));
  }
  times_.background = ms_since(t0);

  const bool run_detector = frames_ % static_cast<uint64_t>(std::max(1, camera_.detector.inference_interval)) == 0;
  ++frames_;
  t0 = std::chrono::steady_clock::now();
  if (run_detector) {
    auto found = detector_->detect({frame.image, background_.foreground()});
    detections_ = found ? std::move(*found) : std::vector<Detection>{};
    if (camera_.detector.check_size) size_prior_.apply(detections_, &dropped_by_size_);
    if (camera_.tracking.appearance_weight > 0) {
      for (auto& d : detections_) {
        if (d.confidence >= camera_.tracking.low_score) d.appearance = describe_appearance(frame.image, d.box);
      }
    }
  }
  times_.detect = run_detector ? ms_since(t0) : 0;
  return track_and_measure(frame, t_s, dt, run_detector, std::move(out));
}

FrameOutput StreetPipeline::track_and_measure(const Frame& frame, double t_s, double dt, bool run_detector, FrameOutput out) {
  auto t0 = std::chrono::steady_clock::now();
  auto fixes = run_detector ? tracker_.georeference(detections_) : std::vector<GroundFix>{};
  times_.georeference = ms_since(t0);

  t0 = std::chrono::steady_clock::now();
  tracker_.update(std::move(fixes), t_s, frame.t_capture, !run_detector);
  times_.track = ms_since(t0);

  t0 = std::chrono::steady_clock::now();
  for (auto& o : meter_.take_windows(frame.t_capture)) out.reliable.emplace_back(std::move(o));
  meter_.observe(tracker_.tracks(), frame.t_capture, dt);
  if (camera_.measure.object_state_hz > 0) {
    const double period = 1.0 / camera_.measure.object_state_hz;
    for (const auto& t : tracker_.tracks()) {
      if (t.status != TrackStatus::kConfirmed || !t.reportable()) continue;
      auto [it, fresh] = last_sent_.try_emplace(t.id, -1e300);
      if (!fresh && t_s - it->second < period - 1e-6) continue;
      const double previous = it->second;
      it->second = t_s;
      ObjectState o = to_object_state(t, camera_.id, frame.t_capture, meter_.segment_at(t.position()));
      if (!fresh) o.fix_gap_s = t.gap_bridged_since(previous);
      o.track_id = wire_ids_.wire_id(t.id, t_s);  // the tracker's id stays on the unit
      out.objects.push_back(std::move(o));
    }
    if (last_sent_.size() > tracker_.tracks().size() * 2 + 64) {
      std::unordered_map<uint64_t, double> keep;
      std::unordered_set<uint64_t> live;
      for (const auto& t : tracker_.tracks()) {
        live.insert(t.id);
        if (auto it = last_sent_.find(t.id); it != last_sent_.end()) keep.insert(*it);
      }
      last_sent_.swap(keep);
      wire_ids_.retain(live);
    }
  }
  times_.measure = ms_since(t0);
  return out;
}

FrameOutput StreetPipeline::finish(UtcTime now) {
  FrameOutput out;
  for (auto& o : meter_.take_windows(now, true)) out.reliable.emplace_back(std::move(o));
  return out;
}

}  // namespace livemap::edge
