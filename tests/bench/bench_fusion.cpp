// livemap-bench fusion: Wildtrack's seven real calibrations over its 12 m x 36 m square, real
// pedestrian trajectories (BIWI ETH and Hotel) walked through it, each camera's detections
// (tests/sim) run through the real edge tracker (the camera's georeferencing table and Kalman
// filter), its ObjectStates fused by hub/fusion; scored on the ground plane at 1 m against the
// simulator's truth, beside each single camera's own tracks on the same scene.
//
// Three scenes in one run: a clean one for the tracking figures, one with a clock offset
// injected on one camera and a position bias on another for the camera checks, and a street
// through the square's east side with signal-controlled traffic for the counts (each camera's
// edge tracker and segment meter on a count line; the hub's segment fusion of two views
// against the vehicles that crossed it).
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/log.hpp"
#include "common/dds/link.hpp"
#include "common/geometry/crs.hpp"
#include "common/geometry/lut.hpp"
#include "common/geometry/raycast.hpp"
#include "common/tracking/assignment.hpp"
#include "common/tracking/clear_mot.hpp"
#include "edge/app/coverage.hpp"
#include "edge/app/street_pipeline.hpp"
#include "edge/measure/segment_meter.hpp"
#include "hub/live/live_map.hpp"
#include "edge/calib/calib.hpp"
#include "edge/tracking/tracker.hpp"
#include "hub/fusion/fusion.hpp"
#include "tests/bench/bench.hpp"
#include "edge/sim/scene.hpp"
#include "tests/support/support.hpp"

namespace livemap::bench {
namespace {

using nlohmann::json;

const char* const kWildtrack[] = {"CVLab1", "CVLab2", "CVLab3", "CVLab4", "IDIAP1", "IDIAP2", "IDIAP3"};
const sim::Area kSquare{{-3.0, -9.0}, {9.0, 27.0}};  // Wildtrack's annotated ground area
constexpr double kMatchM = 1.0;

struct Cam {
  std::unique_ptr<sim::View> view;
  geo::GeoLut lut;
  edge::GroundCoverage coverage;                     // what its CameraInfo would carry
  std::unique_ptr<edge::Tracker> tracker;
  double fps = 10, phase_s = 0, offset_s = 0;
  Eigen::Vector2d bias = Eigen::Vector2d::Zero();
  std::map<uint64_t, double> last_sent;              // track → scene time of its last ObjectState
  std::map<uint64_t, std::pair<ObjectState, double>> latest;  // track → last ObjectState, scene time sent
  int64_t next_frame = 0;
  double next_t() const { return phase_s + static_cast<double>(next_frame) / fps; }
};

struct Scene {
  std::vector<sim::Walker> walkers;
  std::vector<Cam> cams;
};

Result<Scene> make_scene(const std::filesystem::path& data, const std::vector<double>& offsets_s, const std::vector<Eigen::Vector2d>& biases) {
  Scene s;
  const auto traj = data / "calib-opentraj";
  auto eth = sim::load_obsmat(traj / "ETH-seq_eth/obsmat.txt", 100'000);
  if (!eth) return std::move(eth).error();
  auto hotel = sim::load_obsmat(traj / "ETH-seq_hotel/obsmat.txt", 200'000);
  if (!hotel) return std::move(hotel).error();
  // ETH (21 m x 16.5 m) centred in the square's north half, Hotel (7.7 m x 14.6 m) in its south half.
  sim::place(*eth, {3.0, 15.0});
  sim::place(*hotel, {3.0, 0.0});
  s.walkers = std::move(*eth);
  s.walkers.insert(s.walkers.end(), hotel->begin(), hotel->end());
  const auto calib = traj / "Wildtrack/calibrations";
  const config::TrackingConfig tracking;  // the shipped defaults
  for (std::size_t i = 0; i < std::size(kWildtrack); ++i) {
    auto model = calib::import_opencv_xml(calib / fmt::format("intrinsic_zero/intr_{}.xml", kWildtrack[i]),
                                          calib / fmt::format("extrinsic/extr_{}.xml", kWildtrack[i]), 1920, 1080, 0.01);
    if (!model) return std::move(model).error();
    Cam c;
    c.view = std::make_unique<sim::View>(std::string("wt-") + kWildtrack[i], *model);
    const geo::SurfaceCast cast = [](std::span<const geo::Ray> rays, std::span<geo::CastResult> out) {
      for (std::size_t k = 0; k < rays.size(); ++k) out[k] = geo::cast_plane(rays[k], 0.0, 80.0);
    };
    c.lut = geo::GeoLut::build(*model, cast, 0);
    {
      // The coverage its edge would send in CameraInfo, from the same table.
      edge::Georeferencing g;
      g.camera = *model;
      g.lut = c.lut;
      c.coverage = edge::ground_coverage(g);
    }
    // Frame rates and phases differ between cameras, as on real poles.
    c.fps = 10.0 + 2.5 * static_cast<double>(i % 3);
    c.phase_s = 0.013 * static_cast<double>(i);
    c.offset_s = i < offsets_s.size() ? offsets_s[i] : 0;
    c.bias = i < biases.size() ? biases[i] : Eigen::Vector2d::Zero();
    s.cams.push_back(std::move(c));
  }
  for (auto& c : s.cams) c.tracker = std::make_unique<edge::Tracker>(tracking, c.lut, &c.view->camera(), c.fps);
  return s;
}

struct Truth {
  Eigen::Vector2d p;
  int64_t id;
  int views;  // cameras that see it (foot in the image, at most half hidden)
};

// Per-frame matching at 1 m for the duplicate and position figures.
struct FrameMatch {
  std::vector<int> truth_to;  // index into the estimates, -1: none
};
FrameMatch match(const std::vector<Truth>& truth, const std::vector<Eigen::Vector2d>& est) {
  Eigen::MatrixXd cost = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(truth.size()), static_cast<Eigen::Index>(est.size()),
                                                   std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < truth.size(); ++i) {
    for (std::size_t j = 0; j < est.size(); ++j) {
      const double d = (truth[i].p - est[j]).norm();
      if (d <= kMatchM) cost(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = d;
    }
  }
  FrameMatch m{std::vector<int>(truth.size(), -1)};
  for (const auto& [i, j] : track::solve_assignment(cost)) m.truth_to[static_cast<std::size_t>(i)] = j;
  return m;
}

struct Score {
  std::vector<track::TrackPoint> ref, trk;
  std::vector<Eigen::Vector2d> ref_p, trk_p;
  double overlap_se = 0;
  int64_t overlap_n = 0;
  std::map<std::pair<int64_t, int64_t>, double> overlap_error;  // (frame, walker) → error, in overlaps
  void add(int64_t frame, const std::vector<Truth>& truth, const std::vector<std::pair<int64_t, Eigen::Vector2d>>& est) {
    for (const auto& t : truth) ref.push_back({frame, t.id}), ref_p.push_back(t.p);
    std::vector<Eigen::Vector2d> ps;
    for (const auto& [id, p] : est) trk.push_back({frame, id}), trk_p.push_back(p), ps.push_back(p);
    const FrameMatch m = match(truth, ps);
    for (std::size_t i = 0; i < truth.size(); ++i) {
      if (truth[i].views >= 2 && m.truth_to[i] >= 0) {
        const double e = (truth[i].p - ps[static_cast<std::size_t>(m.truth_to[i])]).norm();
        overlap_se += e * e;
        ++overlap_n;
        overlap_error[{frame, truth[i].id}] = e;
      }
    }
  }
  track::MotScore mot() const {
    return track::score_tracks(ref, trk, [&](std::size_t i, std::size_t j) { return (ref_p[i] - trk_p[j]).norm(); }, kMatchM);
  }
  double overlap_rmse() const { return overlap_n > 0 ? std::sqrt(overlap_se / static_cast<double>(overlap_n)) : 0; }
};

// RMSE of `a` and of `b` over the people and instants in overlaps that both matched.
std::pair<double, double> paired_rmse(const Score& a, const Score& b) {
  double sa = 0, sb = 0;
  int64_t n = 0;
  for (const auto& [key, ea] : a.overlap_error) {
    auto it = b.overlap_error.find(key);
    if (it == b.overlap_error.end()) continue;
    sa += ea * ea;
    sb += it->second * it->second;
    ++n;
  }
  if (n == 0) return {0, 0};
  return {std::sqrt(sa / static_cast<double>(n)), std::sqrt(sb / static_cast<double>(n))};
}

struct RunResult {
  Score fused;
  std::vector<Score> single;
  int64_t duplicates = 0, overlap_objects = 0;
  std::vector<hub::fusion::CameraCheck> checks;
  hub::fusion::FusionStats stats;
  std::map<std::string, hub::fusion::CoverageCheck> coverage;
  std::map<std::string, hub::fusion::CameraInputStats> input;
  uint64_t object_states = 0;
  double fusion_ms = 0;
  int64_t updates = 0;
  double camera_late_max_ms = 0;  // over DDS: how late a camera process ran behind its frames
};

// What is scored at one instant: the walkers in the square (with how many cameras see each)
// and the people there who are not scored.
struct Instant {
  std::vector<Truth> truth;
  // The trajectories start and end inside the square, where real walkers would have walked
  // in and out: a walker in its first second, or gone for less than a second, is not scored
  // (no miss); nor is a walker outside the square. They are still people a track may follow.
  std::vector<Eigen::Vector2d> unscored;
  // Which estimates are scored, as MOTChallenge treats its distractors and ignore regions:
  // the estimates are first matched at kMatchM to every person there, scored or not, and
  // those matched to an unscored person are dropped (neither a hit nor a false positive: they
  // are right about someone). Of the rest, those just outside the square are not scored
  // either (its edge is fuzzy by the position error), nor those on an unscored person that
  // another estimate took.
  std::vector<char> in_scope(const std::vector<Eigen::Vector2d>& est) const {
    std::vector<Truth> everyone = truth;
    for (const auto& q : unscored) everyone.push_back({q, -1, 0});
    std::vector<char> keep(est.size(), 1);
    const FrameMatch m = match(everyone, est);
    for (std::size_t i = truth.size(); i < everyone.size(); ++i) {
      if (m.truth_to[i] >= 0) keep[static_cast<std::size_t>(m.truth_to[i])] = 0;
    }
    for (std::size_t j = 0; j < est.size(); ++j) {
      if (!keep[j]) continue;
      const Eigen::Vector2d& p = est[j];
      bool near_truth = false;
      for (const auto& tr : truth) near_truth |= (tr.p - p).norm() <= kMatchM;
      if (near_truth) {
        keep[j] = kSquare.contains(p, kMatchM);
        continue;
      }
      for (const auto& q : unscored) keep[j] &= (q - p).norm() > kMatchM;
      keep[j] &= kSquare.contains(p);
    }
    return keep;
  }
};

Instant scene_instant(const Scene& scene, double t) {
  Instant in;
  std::map<int64_t, int> views;
  for (const auto& c : scene.cams) {
    for (const auto& s : c.view->sightings(scene.walkers, t)) {
      if (s.hidden <= 0.5) ++views[s.walker];
    }
  }
  constexpr double kSettle = 1.0;
  for (const auto& w : scene.walkers) {
    if (t > w.t.back() && t - w.t.back() < kSettle) in.unscored.push_back(w.xy.back());
    if (!w.active(t)) continue;
    const Eigen::Vector2d p = w.position(t);
    if (t - w.t.front() < kSettle || !kSquare.contains(p)) {
      in.unscored.push_back(p);
    } else {
      in.truth.push_back({p, w.id, views[w.id]});
    }
  }
  return in;
}

// Duplicates: fused objects left unmatched next to a matched person seen by two cameras or more.
void count_duplicates(const std::vector<Truth>& truth, const std::vector<Eigen::Vector2d>& ps, int64_t& duplicates, int64_t& overlap_objects) {
  const FrameMatch m = match(truth, ps);
  std::vector<char> used(ps.size(), 0);
  for (int j : m.truth_to) {
    if (j >= 0) used[static_cast<std::size_t>(j)] = 1;
  }
  for (std::size_t j = 0; j < ps.size(); ++j) {
    std::optional<std::size_t> nearest;
    for (std::size_t i = 0; i < truth.size(); ++i) {
      if ((truth[i].p - ps[j]).norm() <= 1.5 && (!nearest || (truth[i].p - ps[j]).norm() < (truth[*nearest].p - ps[j]).norm())) nearest = i;
    }
    if (!nearest || truth[*nearest].views < 2) continue;
    ++overlap_objects;
    if (!used[j] && m.truth_to[*nearest] >= 0) ++duplicates;
  }
}

// The estimates at one instant that are scored (Instant::in_scope).
std::vector<std::pair<int64_t, Eigen::Vector2d>> scored(const Instant& in, const std::vector<std::pair<int64_t, Eigen::Vector2d>>& est) {
  std::vector<Eigen::Vector2d> ps;
  for (const auto& e : est) ps.push_back(e.second);
  const std::vector<char> keep = in.in_scope(ps);
  std::vector<std::pair<int64_t, Eigen::Vector2d>> out;
  for (std::size_t j = 0; j < est.size(); ++j) {
    if (keep[j]) out.push_back(est[j]);
  }
  return out;
}

// A camera's own tracks at scene time t, each predicted from its last ObjectState (sent at
// most 0.7 s ago) as the fused objects are.
std::vector<std::pair<int64_t, Eigen::Vector2d>> single_estimates(Cam& c, double t, const Instant& in) {
  std::vector<std::pair<int64_t, Eigen::Vector2d>> est;
  for (auto it = c.latest.begin(); it != c.latest.end();) {
    const auto& [o, sent] = it->second;
    if (t - sent > 0.7) {
      it = c.latest.erase(it);
      continue;
    }
    const double dt = t - sent;
    est.emplace_back(static_cast<int64_t>(it->first >> 1),
                     Eigen::Vector2d(o.position_in_site_m.x + o.velocity_in_site_mps.x * dt, o.position_in_site_m.y + o.velocity_in_site_mps.y * dt));
    ++it;
  }
  return scored(in, est);
}

// One camera's frame at scene time t_frame (wall-clock stamp `utc`): detections through its
// edge tracker, and the ObjectStates an edge would send (5 Hz per track), with the camera's
// injected clock offset and position bias. Each is passed to `send`.
template <class Send>
void camera_frame(Cam& c, const std::vector<sim::Walker>& walkers, double t_frame, UtcTime utc, std::mt19937_64& rng, Send&& send) {
  const auto seen = c.view->sightings(walkers, t_frame);
  c.tracker->update(c.view->detect(seen, kSquare, rng), t_frame, utc);
  for (const auto& t : c.tracker->tracks()) {
    if (!t.reportable() || t.frames_since_match > 0) continue;
    auto ls = c.last_sent.find(t.id);
    if (ls != c.last_sent.end() && t_frame - ls->second < 0.2 - 1e-9) continue;  // 5 Hz per track
    const double fix_gap_s = ls != c.last_sent.end() ? t.gap_bridged_since(ls->second) : 0.0;
    c.last_sent[t.id] = t_frame;
    ObjectState o = edge::to_object_state(t, c.view->id(), utc + from_seconds(c.offset_s), "");
    o.fix_gap_s = fix_gap_s;  // as the edge's pipeline marks it
    o.position_in_site_m.x += c.bias.x();
    o.position_in_site_m.y += c.bias.y();
    c.latest[t.id] = {o, t_frame};
    send(o);
  }
}

// Runs a scene for `seconds`, starting `start_s` into the trajectories.
RunResult run_scene(Scene& scene, double start_s, double seconds, uint64_t seed, const FusionOptions& knobs) {
  RunResult r;
  r.single.resize(scene.cams.size());
  hub::fusion::FusionConfig fusion_config;
  fusion_config.reassociate_gap = from_seconds(knobs.reassociate_gap_s);
  fusion_config.current_intervals = knobs.current_intervals;
  fusion_config.confirm_overlap = from_seconds(knobs.confirm_overlap_s);
  fusion_config.confirm_beside = from_seconds(knobs.confirm_beside_s);
  hub::fusion::Fusion fusion(fusion_config, seed);
  for (const auto& c : scene.cams) {
    std::vector<Eigen::Vector2d> ring;
    for (const Vec2& v : c.coverage.ring) ring.emplace_back(v.x, v.y);
    fusion.set_coverage(c.view->id(), std::move(ring));
  }
  std::mt19937_64 rng(seed);
  const UtcTime t0 = UtcTime::from_ms(1'800'000'000'000);
  constexpr double kUpdate = 0.1;  // the hub's fusion rate
  const double end = start_s + seconds;
  double next_update = start_s + kUpdate;
  for (auto& c : scene.cams) c.next_frame = static_cast<int64_t>(std::ceil((start_s - c.phase_s) * c.fps));
  int64_t frame = 0;
  for (;;) {
    // The next event: a camera's frame or the hub's update.
    std::size_t ci = 0;
    for (std::size_t i = 1; i < scene.cams.size(); ++i) {
      if (scene.cams[i].next_t() < scene.cams[ci].next_t()) ci = i;
    }
    const double t_frame = scene.cams[ci].next_t();
    if (std::min(t_frame, next_update) > end) break;
    if (t_frame <= next_update) {
      Cam& c = scene.cams[ci];
      ++c.next_frame;
      const UtcTime utc = t0 + from_seconds(t_frame);
      camera_frame(c, scene.walkers, t_frame, utc, rng, [&](const ObjectState& o) {
        fusion.observe(o, utc);
        ++r.object_states;
      });
      continue;
    }
    // The hub's update, then the scoring of this instant.
    const double t = next_update;
    next_update += kUpdate;
    const UtcTime now = t0 + from_seconds(t);
    const auto f0 = std::chrono::steady_clock::now();
    fusion.update(now);
    r.fusion_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - f0).count();
    ++r.updates;
    ++frame;
    const Instant in = scene_instant(scene, t);
    std::vector<std::pair<int64_t, Eigen::Vector2d>> all;
    for (const auto& o : fusion.objects()) all.emplace_back(static_cast<int64_t>(o.id >> 1), o.position);
    const auto fused = scored(in, all);
    std::vector<Eigen::Vector2d> ps;
    for (const auto& e : fused) ps.push_back(e.second);
    r.fused.add(frame, in.truth, fused);
    count_duplicates(in.truth, ps, r.duplicates, r.overlap_objects);
    for (std::size_t i = 0; i < scene.cams.size(); ++i) r.single[i].add(frame, in.truth, single_estimates(scene.cams[i], t, in));
  }
  r.checks = fusion.camera_checks();
  r.stats = fusion.stats();
  r.coverage = fusion.coverage_checks();
  r.input = fusion.input_stats();
  return r;
}

// The counting scene: cars on a northbound lane at x = 7.5 m through the square, a signal
// just north of it (25 s red, 35 s green) so that queues stand in the cameras' views, and a
// count line across the lane at y = 9 m feeding segment "road-n".
struct CountResult {
  std::vector<std::string> cameras;        // the two with the nearest view of the count line
  int64_t truth = 0, fused = 0, summed = 0;
  std::vector<int64_t> single;             // per chosen camera
  int windows = 0;
  double window_mae = 0;                   // fused count per window against the truth
  std::size_t vehicles = 0;
};

CountResult run_count_scene(Scene& scene, double seconds, uint64_t seed) {
  const Eigen::Vector2d line_a(5.5, 9), line_b(9.5, 9);
  const sim::Road road{.from = {7.5, -40}, .to = {7.5, 60}, .flow_vph = 500, .speed_mps = 11, .signal_at_m = 64};
  const std::vector<sim::Walker> cars = sim::drive(road, seconds, seed, 500'000);
  CountResult r;
  r.vehicles = cars.size();
  // The two cameras nearest the count line's middle that see it.
  std::vector<std::pair<double, std::size_t>> near;
  for (std::size_t i = 0; i < scene.cams.size(); ++i) {
    const geo::CameraModel& cam = scene.cams[i].view->camera();
    const auto px = cam.project({7.5, 9, 0});
    if (!px || px->x() < 0 || px->y() < 0 || px->x() >= cam.width() || px->y() >= cam.height()) continue;
    near.emplace_back((cam.centre_in_site() - Eigen::Vector3d(7.5, 9, 0)).norm(), i);
  }
  std::sort(near.begin(), near.end());
  if (near.size() < 2) return r;
  config::CameraConfig cfg;
  cfg.segments = {{.id = "road-n", .polygon_in_site = {{5.5, -5}, {9.5, -5}, {9.5, 23}, {5.5, 23}}}};
  cfg.count_lines = {{.id = "line-n", .segment = "road-n", .line_in_site = {{line_a.x(), line_a.y()}, {line_b.x(), line_b.y()}}}};
  struct Counter {
    Cam* cam;
    std::unique_ptr<edge::Tracker> tracker;
    std::unique_ptr<edge::SegmentMeter> meter;
    std::map<int64_t, SegmentObservation> windows;  // by window start
    int64_t next_frame = 0;
  };
  std::vector<Counter> counters;
  const config::TrackingConfig tracking;
  for (std::size_t k = 0; k < 2; ++k) {
    Cam& c = scene.cams[near[k].second];
    cfg.id = c.view->id();
    r.cameras.push_back(cfg.id);
    counters.push_back({&c, std::make_unique<edge::Tracker>(tracking, c.lut, &c.view->camera(), c.fps),
                        std::make_unique<edge::SegmentMeter>(cfg), {}, 0});
  }
  std::mt19937_64 rng(seed);
  const UtcTime t0 = UtcTime::from_ms(1'800'000'000'000);  // a multiple of the 60 s window
  auto keep = [](Counter& k, std::vector<SegmentObservation> obs) {
    for (auto& o : obs) k.windows[o.window_start.ms()] = o;
  };
  for (;;) {
    std::size_t ci = 0;
    auto next_t = [](const Counter& k) { return k.cam->phase_s + static_cast<double>(k.next_frame) / k.cam->fps; };
    if (next_t(counters[1]) < next_t(counters[0])) ci = 1;
    Counter& k = counters[ci];
    const double t = next_t(k);
    if (t >= seconds) break;
    ++k.next_frame;
    const UtcTime utc = t0 + from_seconds(t);
    k.tracker->update(k.cam->view->detect(k.cam->view->sightings(cars, t), kSquare, rng), t, utc);
    k.meter->observe(k.tracker->tracks(), utc, 1.0 / k.cam->fps);
    keep(k, k.meter->take_windows(utc));
  }
  for (auto& k : counters) keep(k, k.meter->take_windows(t0 + from_seconds(seconds), true));
  // The truth: cars that crossed the line, per window of their crossing.
  std::map<int64_t, int64_t> truth;
  for (const auto& w : cars) {
    const double tc = sim::crossing_time(w, line_a, line_b);
    if (tc < 0 || tc >= seconds) continue;
    const int64_t ms = t0.ms() + static_cast<int64_t>(std::floor(tc / 60.0)) * 60'000;
    ++truth[ms];
  }
  std::set<int64_t> starts;
  for (const auto& [ms, n] : truth) starts.insert(ms);
  for (const auto& k : counters) {
    for (const auto& [ms, o] : k.windows) starts.insert(ms);
  }
  r.single.assign(2, 0);
  double abs_sum = 0;
  for (const int64_t ms : starts) {
    std::vector<std::pair<SegmentObservation, UtcTime>> obs;
    for (std::size_t i = 0; i < 2; ++i) {
      auto it = counters[i].windows.find(ms);
      if (it == counters[i].windows.end()) continue;
      const int64_t cars_counted = it->second.counts_by_class[static_cast<std::size_t>(ObjectClass::kCar)];
      r.single[i] += cars_counted;
      r.summed += cars_counted;
      obs.emplace_back(it->second, it->second.window_start + it->second.window);
    }
    const int64_t expected = truth.count(ms) ? truth[ms] : 0;
    int64_t fused = 0;
    if (!obs.empty()) fused = static_cast<int64_t>(hub::fuse("road-n", obs).counts_by_class[static_cast<std::size_t>(ObjectClass::kCar)]);
    r.fused += fused;
    r.truth += expected;
    abs_sum += static_cast<double>(std::llabs(fused - expected));
    ++r.windows;
  }
  r.window_mae = r.windows > 0 ? abs_sum / r.windows : 0;
  return r;
}

// --- The scene over DDS: one edge process per camera, a real livemap-hub ------------------

json score_to_json(const Score& s) {
  json ref = json::array(), trk = json::array(), err = json::array();
  for (std::size_t i = 0; i < s.ref.size(); ++i) ref.push_back({s.ref[i].frame, s.ref[i].id, s.ref_p[i].x(), s.ref_p[i].y()});
  for (std::size_t i = 0; i < s.trk.size(); ++i) trk.push_back({s.trk[i].frame, s.trk[i].id, s.trk_p[i].x(), s.trk_p[i].y()});
  for (const auto& [key, e] : s.overlap_error) err.push_back({key.first, key.second, e});
  return {{"ref", ref}, {"trk", trk}, {"overlap_error", err}, {"overlap_se", s.overlap_se}, {"overlap_n", s.overlap_n}};
}

Score score_from_json(const json& j) {
  Score s;
  for (const auto& r : j.at("ref")) s.ref.push_back({r[0].get<int64_t>(), r[1].get<int64_t>()}), s.ref_p.emplace_back(r[2].get<double>(), r[3].get<double>());
  for (const auto& r : j.at("trk")) s.trk.push_back({r[0].get<int64_t>(), r[1].get<int64_t>()}), s.trk_p.emplace_back(r[2].get<double>(), r[3].get<double>());
  for (const auto& r : j.at("overlap_error")) s.overlap_error[{r[0].get<int64_t>(), r[1].get<int64_t>()}] = r[2].get<double>();
  s.overlap_se = j.at("overlap_se").get<double>();
  s.overlap_n = j.at("overlap_n").get<int64_t>();
  return s;
}

// "2026-12-18T16:00:00.123Z" → ms since the epoch; nullopt when it is not that form.
std::optional<int64_t> parse_utc_ms(const std::string& s) {
  std::tm tm{};
  int ms = 0;
  if (std::sscanf(s.c_str(), "%4d-%2d-%2dT%2d:%2d:%2d.%3dZ", &tm.tm_year, &tm.tm_mon, &tm.tm_mday, &tm.tm_hour, &tm.tm_min, &tm.tm_sec, &ms) != 7) {
    return std::nullopt;
  }
  tm.tm_year -= 1900;
  tm.tm_mon -= 1;
  return static_cast<int64_t>(timegm(&tm)) * 1000 + ms;
}

// The site the hub is given: Wildtrack's ground frame placed at EPFL in the Swiss grid.
const config::SiteConfig kWildtrackSite{.name = "wildtrack", .crs_epsg = 2056, .origin_in_crs = {2533100, 1152500, 0}};


// The scene with each camera an edge process (`livemap-bench fusion-camera`) publishing over
// loopback DDS through the edge's own link, a real livemap-hub fusing them, and the fused
// objects read from /api/v1/objects as a city client would, in real time.
Result<RunResult> run_scene_dds(const Scene& scene, const std::filesystem::path& data, double start_s, double seconds, uint64_t seed,
                                const FusionOptions& knobs) {
  ensure_loopback_dds();
  RunResult r;
  r.single.resize(scene.cams.size());
  const int domain = test::unique_domain_id();
  test::TempDir dir;
  const uint16_t port = test::free_port();
  {
    std::ofstream cfg(dir / "hub.yaml");
    cfg << "id: hub-wildtrack\nsite: {name: wildtrack, crs_epsg: 2056, origin: [2533100, 1152500, 0]}\n"
        << "http: {bind_address: 127.0.0.1, port: " << port << ", threads: 2, anonymous_scope: objects, rate_limit_per_s: 0}\n"
        << "database: {path: " << (dir / "hub.sqlite3").string() << "}\ncameras:\n";
    for (const Cam& c : scene.cams) {
      const Eigen::Vector3d centre = c.view->camera().centre_in_site();
      cfg << "  - {id: " << c.view->id() << ", position: [" << centre.x() << ", " << centre.y() << "]}\n";
    }
    cfg << "ingest: {max_objects_per_camera: 400}\ndds: {domain_id: " << domain << "}\nlog_level: warn\n"
        << "fusion: {reassociate_gap_s: " << knobs.reassociate_gap_s << ", current_intervals: " << knobs.current_intervals
        << ", confirm_overlap_s: " << knobs.confirm_overlap_s << ", confirm_beside_s: " << knobs.confirm_beside_s << "}\n";
  }
  test::Process hub(self_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  if (!test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, std::chrono::seconds(20))) {
    return make_error(ErrorCode::kUnavailable, "the hub did not start: " + test::read_file(dir / "hub.log"));
  }
  // Scene time start_s happens at t0 (wall clock), far enough ahead for every camera process
  // to build its georeferencing table and find the hub.
  const int64_t t0_ms = SystemClock().utc_now().ms() + 8000;
  std::vector<std::unique_ptr<test::Process>> cams;
  for (std::size_t i = 0; i < scene.cams.size(); ++i) {
    cams.push_back(std::make_unique<test::Process>(
        self_dir() / "livemap-bench",
        std::vector<std::string>{"fusion-camera", "--data", data.string(), "--camera", std::to_string(i), "--domain", std::to_string(domain),
                                 "--t0-ms", std::to_string(t0_ms), "--start", fmt::format("{}", start_s), "--seconds", fmt::format("{}", seconds),
                                 "--seed", std::to_string(seed * 31 + i), "--offset-s", fmt::format("{}", scene.cams[i].offset_s),
                                 "--bias-x", fmt::format("{}", scene.cams[i].bias.x()), "--bias-y", fmt::format("{}", scene.cams[i].bias.y()),
                                 "--out", (dir / fmt::format("cam-{}.json", i)).string()},
        dir / fmt::format("cam-{}.log", i)));
  }
  auto projection = geometry::SiteProjection::create(kWildtrackSite);
  if (!projection) return std::move(projection).error();
  const auto lo = projection->to_lonlat(kSquare.min - Eigen::Vector2d(20, 20));
  const auto hi = projection->to_lonlat(kSquare.max + Eigen::Vector2d(20, 20));
  if (!lo || !hi) return make_error(ErrorCode::kInternal, "projecting the square");
  const std::string target = fmt::format("/api/v1/objects?bbox={:.7f},{:.7f},{:.7f},{:.7f}", std::min(lo->x(), hi->x()), std::min(lo->y(), hi->y()),
                                         std::max(lo->x(), hi->x()), std::max(lo->y(), hi->y()));
  // Every update of the hub's map (0.1 s) is scored once, at the time of its estimate.
  int64_t last_frame = 0;
  const auto end = std::chrono::system_clock::time_point(std::chrono::milliseconds(t0_ms)) + from_seconds(seconds);
  while (std::chrono::system_clock::now() < end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    const auto res = test::http_get(port, target);
    if (res.status != 200) continue;
    const json body = json::parse(res.body, nullptr, false);
    if (body.is_discarded() || !body.contains("features")) continue;
    std::vector<std::pair<int64_t, Eigen::Vector2d>> fused;
    std::vector<Eigen::Vector2d> ps;
    std::optional<int64_t> t_ms;
    for (const auto& f : body["features"]) {
      t_ms = parse_utc_ms(f["properties"].value("t", ""));
      const auto& c = f["geometry"]["coordinates"];
      const auto p = projection->to_site({c[0].get<double>(), c[1].get<double>()});
      if (!p) continue;
      fused.emplace_back(static_cast<int64_t>(std::stoull(f.value("id", "0"), nullptr, 16) >> 1), *p);
    }
    if (!t_ms || *t_ms <= t0_ms) continue;
    const double t = start_s + static_cast<double>(*t_ms - t0_ms) / 1000.0;
    const int64_t frame = std::llround((t - start_s) / 0.1);
    // One update per frame of the grid: a hub that fell behind runs its next updates closer
    // together, and two on one frame would score its people twice.
    if (frame <= last_frame) continue;
    last_frame = frame;
    const Instant in = scene_instant(scene, t);
    const auto kept = scored(in, fused);
    for (const auto& e : kept) ps.push_back(e.second);
    r.fused.add(frame, in.truth, kept);
    count_duplicates(in.truth, ps, r.duplicates, r.overlap_objects);
  }
  for (std::size_t i = 0; i < cams.size(); ++i) {
    const auto rc = cams[i]->wait(std::chrono::seconds(30));
    const json out = json::parse(test::read_file(dir / fmt::format("cam-{}.json", i)), nullptr, false);
    if (rc != 0 || out.is_discarded()) {
      return make_error(ErrorCode::kInternal, fmt::format("camera process {} failed: {}", i, test::read_file(dir / fmt::format("cam-{}.log", i))));
    }
    r.single[i] = score_from_json(out["score"]);
    r.object_states += out.value("object_states", uint64_t{0});
    r.camera_late_max_ms = std::max(r.camera_late_max_ms, out.value("late_max_ms", 0.0));
  }
  // The camera checks, coverage recall and refusals as the hub serves them.
  const json cameras = json::parse(test::http_get(port, "/api/v1/cameras").body, nullptr, false);
  if (cameras.is_discarded()) return make_error(ErrorCode::kInternal, "reading /api/v1/cameras");
  for (const auto& c : cameras["cameras"]) {
    const json& f = c["fusion"];
    if (!f.is_object()) continue;
    const std::string id = c.value("id", "");
    hub::fusion::CameraCheck k;
    k.camera_id = id;
    k.pairs = f.value("co_observations", uint64_t{0});
    k.estimated = f.value("estimated", false);
    k.clock_offset_ms = f.value("clock_offset_ms", 0.0);
    if (f["bias_m"].is_array()) k.bias_m = {f["bias_m"][0].get<double>(), f["bias_m"][1].get<double>()};
    k.offset_flagged = f.value("offset_flagged", false);
    k.bias_flagged = f.value("bias_flagged", false);
    r.checks.push_back(k);
    if (f["coverage_recall"].is_number()) {
      const double expected = f.value("coverage_expected_s", 0.0);
      r.coverage[id] = {.expected = expected, .seen = expected * f["coverage_recall"].get<double>()};
    }
    r.input[id].outside_coverage = f.value("refused_outside_coverage", uint64_t{0});
  }
  r.fusion_ms = test::metric(port, "livemap_fusion_update_seconds_total") * 1000.0;
  r.updates = static_cast<int64_t>(test::metric(port, "livemap_fusion_updates_total"));
  r.stats.born = static_cast<uint64_t>(test::metric(port, "livemap_fusion_objects_born_total"));
  r.stats.merged = static_cast<uint64_t>(test::metric(port, "livemap_fusion_objects_merged_total"));
  r.stats.handovers = static_cast<uint64_t>(test::metric(port, "livemap_fusion_handovers_total"));
  r.stats.released = static_cast<uint64_t>(test::metric(port, "livemap_fusion_tracks_moved_total"));
  hub.signal(SIGTERM);
  (void)hub.wait(std::chrono::seconds(10));
  return r;
}

}  // namespace

// One camera of the scene as an edge process: its view, georeferencing table and edge
// tracker, its ObjectStates and CameraInfo out through the edge's DDS link in real time, and
// its own tracks scored on the scene's 0.1 s grid (written to --out for the scorer).
int run_fusion_camera(const FusionCameraOptions& o) {
  ensure_loopback_dds();
  std::vector<double> offsets(static_cast<std::size_t>(o.camera) + 1, 0.0);
  std::vector<Eigen::Vector2d> biases(static_cast<std::size_t>(o.camera) + 1, Eigen::Vector2d::Zero());
  offsets[static_cast<std::size_t>(o.camera)] = o.offset_s;
  biases[static_cast<std::size_t>(o.camera)] = {o.bias_x, o.bias_y};
  auto scene = make_scene(o.data, offsets, biases);
  if (!scene || static_cast<std::size_t>(o.camera) >= scene->cams.size()) {
    std::fprintf(stderr, "livemap-bench fusion-camera: %s\n", scene ? "no such camera" : scene.error().message.c_str());
    return 1;
  }
  Cam& c = scene->cams[static_cast<std::size_t>(o.camera)];
  auto link = dds::EdgeLink::open({.domain_id = o.domain}, c.view->id(), [](const HubAck&) {});
  if (!link || !(*link)->start()) {
    std::fprintf(stderr, "livemap-bench fusion-camera: %s\n", link ? "starting the link" : link.error().message.c_str());
    return 1;
  }
  (void)test::eventually([&] { return (*link)->hub_connected(); }, std::chrono::seconds(20), std::chrono::milliseconds(50));
  SystemClock clock;
  {
    edge::Georeferencing g;
    g.camera = c.view->camera();
    g.lut = c.lut;
    (void)(*link)->publish(edge::make_camera_info(c.view->id(), &g, c.coverage, c.view->camera().width(), c.view->camera().height(), c.fps, clock.utc_now()));
  }
  const auto t0 = std::chrono::system_clock::time_point(std::chrono::milliseconds(o.t0_ms));
  auto wall = [&](double t) { return t0 + std::chrono::duration_cast<std::chrono::system_clock::duration>(std::chrono::duration<double>(t - o.start_s)); };
  std::mt19937_64 rng(o.seed);
  Score score;
  uint64_t sent = 0;
  double late_max_ms = 0;
  const double end = o.start_s + o.seconds;
  // Frames the process is too late for (it started after t0) are skipped, as a camera would.
  c.next_frame = static_cast<int64_t>(std::ceil((o.start_s - c.phase_s) * c.fps));
  while (std::chrono::system_clock::now() > wall(c.next_t())) ++c.next_frame;
  int64_t grid = 1;
  for (;;) {
    const double t_frame = c.next_t(), t_grid = o.start_s + 0.1 * static_cast<double>(grid);
    const double t = std::min(t_frame, t_grid);
    if (t > end) break;
    std::this_thread::sleep_until(wall(t));
    late_max_ms = std::max(late_max_ms, std::chrono::duration<double, std::milli>(std::chrono::system_clock::now() - wall(t)).count());
    if (t_frame <= t_grid) {
      ++c.next_frame;
      const UtcTime utc = UtcTime::from_ms(o.t0_ms) + from_seconds(t_frame - o.start_s);
      camera_frame(c, scene->walkers, t_frame, utc, rng, [&](const ObjectState& s) {
        if ((*link)->publish(s)) ++sent;
      });
      continue;
    }
    ++grid;
    const Instant in = scene_instant(*scene, t_grid);
    score.add(grid - 1, in.truth, single_estimates(c, t_grid, in));
  }
  (*link)->flush();
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  (*link)->stop();
  std::ofstream out(o.out);
  out << json{{"camera", c.view->id()}, {"object_states", sent}, {"late_max_ms", late_max_ms}, {"score", score_to_json(score)}}.dump();
  return out ? 0 : 1;
}

namespace {

json mot_json(const track::MotScore& s) {
  return {{"mota", s.mota}, {"idf1", s.idf1}, {"motp_m", s.motp}, {"fp", s.false_positives}, {"fn", s.misses},
          {"id_switches", s.id_switches}, {"reference_ids", s.reference_ids}, {"track_ids", s.track_ids}};
}

}  // namespace

int run_fusion(const FusionOptions& o) {
  auto clean = make_scene(o.data, {}, {});
  if (!clean) {
    std::fprintf(stderr, "livemap-bench fusion: %s\n", clean.error().message.c_str());
    return 1;
  }
  const bool dds = o.link == "dds";
  auto run = [&](Scene& scene, double seconds, uint64_t seed) -> Result<RunResult> {
    if (dds) return run_scene_dds(scene, o.data, o.start_s, seconds, seed, o);
    return run_scene(scene, o.start_s, seconds, seed, o);
  };
  auto clean_run = run(*clean, o.seconds, o.seed);
  if (!clean_run) {
    std::fprintf(stderr, "livemap-bench fusion: %s\n", clean_run.error().message.c_str());
    return 1;
  }
  RunResult& r = *clean_run;
  std::size_t best = 0;
  std::vector<track::MotScore> singles;
  for (std::size_t i = 0; i < r.single.size(); ++i) {
    singles.push_back(r.single[i].mot());
    if (singles[i].mota > singles[best].mota) best = i;
  }
  // Position: over the people and instants in overlaps that the fused objects and the camera
  // both matched, against the best camera (by MOTA) and against every camera.
  const auto [fused_rmse, best_rmse] = paired_rmse(r.fused, r.single[best]);
  double worst_ratio = 0;
  std::vector<double> paired_ratio;
  for (const auto& sc : r.single) {
    const auto [f, c] = paired_rmse(r.fused, sc);
    paired_ratio.push_back(c > 0 ? f / c : 0);
    worst_ratio = std::max(worst_ratio, paired_ratio.back());
  }
  const track::MotScore fused = r.fused.mot();

  // The checks: 200 ms on the second camera's clock, 0.5 m on the fourth's positions.
  const double offset_s = 0.2;
  const Eigen::Vector2d bias(0.3, 0.4);
  auto faulty = make_scene(o.data, {0, offset_s}, {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero(), bias});
  if (!faulty) {
    std::fprintf(stderr, "livemap-bench fusion: %s\n", faulty.error().message.c_str());
    return 1;
  }
  auto faulty_run = run(*faulty, o.check_seconds, o.seed + 1);
  if (!faulty_run) {
    std::fprintf(stderr, "livemap-bench fusion: %s\n", faulty_run.error().message.c_str());
    return 1;
  }
  const RunResult& rf = *faulty_run;
  const std::string offset_cam = faulty->cams[1].view->id(), bias_cam = faulty->cams[3].view->id();
  double offset_err = -1, bias_err = -1;
  json checks = json::array();
  for (const auto& c : rf.checks) {
    if (c.camera_id == offset_cam) offset_err = std::fabs(c.clock_offset_ms - offset_s * 1000);
    if (c.camera_id == bias_cam) bias_err = (c.bias_m - bias).norm();
    checks.push_back({{"camera", c.camera_id}, {"pairs", c.pairs}, {"clock_offset_ms", c.clock_offset_ms}, {"bias_m", {c.bias_m.x(), c.bias_m.y()}},
                      {"offset_flagged", c.offset_flagged}, {"bias_flagged", c.bias_flagged}});
  }
  const track::MotScore fused_faulty = rf.fused.mot();

  // Counting: a fresh scene's cameras, vehicles only.
  auto street = make_scene(o.data, {}, {});
  if (!street) return 1;
  const CountResult cr = run_count_scene(*street, o.count_seconds, o.seed + 2);
  auto rel = [&](int64_t n) { return cr.truth > 0 ? std::fabs(static_cast<double>(n - cr.truth)) / static_cast<double>(cr.truth) : -1.0; };
  json count_single = json::object();
  for (std::size_t i = 0; i < cr.cameras.size(); ++i) count_single[cr.cameras[i]] = {{"count", cr.single[i]}, {"error", rel(cr.single[i])}};

  json single = json::array();
  for (std::size_t i = 0; i < singles.size(); ++i) {
    json s = mot_json(singles[i]);
    s["camera"] = clean->cams[i].view->id();
    s["overlap_rmse_m"] = r.single[i].overlap_rmse();
    s["fused_rmse_ratio_paired"] = paired_ratio[i];
    const std::string& id = clean->cams[i].view->id();
    s["coverage_points"] = clean->cams[i].coverage.ring.size();
    s["coverage_area_m2"] = clean->cams[i].coverage.area_m2;
    const auto cov = r.coverage.find(id);
    s["coverage_recall"] = cov != r.coverage.end() && cov->second.expected > 0 ? json(cov->second.seen / cov->second.expected) : json(nullptr);
    const auto in = r.input.find(id);
    s["refused_outside_coverage"] = in != r.input.end() ? in->second.outside_coverage : 0;
    single.push_back(s);
  }
  json out = {
      {"bench", "fusion"},
      {"seconds", o.seconds},
      {"link", o.link},
      {"reassociate_gap_s", o.reassociate_gap_s},
      {"current_intervals", o.current_intervals},
      {"confirm_overlap_s", o.confirm_overlap_s},
      {"confirm_beside_s", o.confirm_beside_s},
      {"cameras", clean->cams.size()},
      {"object_states", r.object_states},
      {"duplicate_fraction", r.overlap_objects > 0 ? static_cast<double>(r.duplicates) / static_cast<double>(r.overlap_objects) : 0.0},
      {"fused_mota", fused.mota},
      {"fused_idf1", fused.idf1},
      {"best_single_camera", clean->cams[best].view->id()},
      {"best_single_mota", singles[best].mota},
      {"best_single_idf1", singles[best].idf1},
      {"fused_overlap_rmse_m", fused_rmse},
      {"best_single_overlap_rmse_m", best_rmse},
      {"rmse_ratio_vs_best_single", best_rmse > 0 ? fused_rmse / best_rmse : 0.0},
      {"rmse_ratio_worst_camera", worst_ratio},
      {"count_error_two_cameras", rel(cr.fused)},
      {"count", {{"seconds", o.count_seconds}, {"vehicles", cr.vehicles}, {"truth", cr.truth}, {"fused", cr.fused},
                 {"windows", cr.windows}, {"window_mae", cr.window_mae}, {"single", count_single},
                 {"summed_error", rel(cr.summed)}}},
      {"clock_offset_error_ms", offset_err},
      {"bias_error_m", bias_err},
      {"check_seconds", o.check_seconds},
      {"fused", mot_json(fused)},
      {"fused_with_faults", mot_json(fused_faulty)},
      {"single", single},
      {"checks", checks},
      {"fusion", {{"mean_update_ms", r.updates > 0 ? r.fusion_ms / static_cast<double>(r.updates) : 0.0}}},
  };
  if (dds) out["camera_late_max_ms"] = r.camera_late_max_ms;  // the camera processes keeping real time
  out["fusion"]["born"] = r.stats.born;  // over DDS from the hub's /metrics
  out["fusion"]["merged"] = r.stats.merged;
  out["fusion"]["handovers"] = r.stats.handovers;
  out["fusion"]["released"] = r.stats.released;
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  return 0;
}

}  // namespace livemap::bench
