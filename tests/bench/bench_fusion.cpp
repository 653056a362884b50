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
#include <chrono>
#include <cstdio>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/log.hpp"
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
#include "tests/sim/scene.hpp"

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
};

// Runs a scene for `seconds`, starting `start_s` into the trajectories.
RunResult run_scene(Scene& scene, double start_s, double seconds, uint64_t seed) {
  RunResult r;
  r.single.resize(scene.cams.size());
  hub::fusion::Fusion fusion({}, seed);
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
      const auto seen = c.view->sightings(scene.walkers, t_frame);
      c.tracker->update(c.view->detect(seen, kSquare, rng), t_frame, utc);
      for (const auto& t : c.tracker->tracks()) {
        if (!t.reportable() || t.frames_since_match > 0) continue;
        auto ls = c.last_sent.find(t.id);
        if (ls != c.last_sent.end() && t_frame - ls->second < 0.2 - 1e-9) continue;  // 5 Hz per track
        c.last_sent[t.id] = t_frame;
        ObjectState o = edge::to_object_state(t, c.view->id(), utc + from_seconds(c.offset_s), "");
        o.position_in_site_m.x += c.bias.x();
        o.position_in_site_m.y += c.bias.y();
        c.latest[t.id] = {o, t_frame};
        fusion.observe(o, utc);
        ++r.object_states;
      }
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
    std::vector<Truth> truth;
    std::map<int64_t, int> views;
    for (const auto& c : scene.cams) {
      for (const auto& s : c.view->sightings(scene.walkers, t)) {
        if (s.hidden <= 0.5) ++views[s.walker];
      }
    }
    // The trajectories start and end inside the square, where real walkers would have walked
    // in and out: a walker in its first second, or gone for less than a second, is a region
    // that is not scored (no miss, and no false positive for a track on it), as MOTChallenge
    // treats its ignore regions.
    std::vector<Eigen::Vector2d> ignore;
    constexpr double kSettle = 1.0;
    for (const auto& w : scene.walkers) {
      if (t >= w.t.front() && t - w.t.front() < kSettle) {
        ignore.push_back(w.position(t));
        continue;
      }
      if (t > w.t.back() && t - w.t.back() < kSettle) ignore.push_back(w.xy.back());
      if (!w.active(t)) continue;
      const Eigen::Vector2d p = w.position(t);
      if (kSquare.contains(p)) truth.push_back({p, w.id, views[w.id]});
    }
    // Estimates just outside the square are neither scored nor false (the area's edge is fuzzy
    // by the position error), nor are those on an ignored walker.
    auto in_scope = [&](const Eigen::Vector2d& p) {
      bool near_truth = false;
      for (const auto& tr : truth) near_truth |= (tr.p - p).norm() <= kMatchM;
      if (near_truth) return kSquare.contains(p, kMatchM);
      for (const auto& q : ignore) {
        if ((q - p).norm() <= kMatchM) return false;
      }
      return kSquare.contains(p);
    };
    std::vector<std::pair<int64_t, Eigen::Vector2d>> fused;
    for (const auto& o : fusion.objects()) {
      if (in_scope(o.position)) fused.emplace_back(static_cast<int64_t>(o.id >> 1), o.position);
    }
    r.fused.add(frame, truth, fused);
    // Duplicates: fused objects left unmatched next to a matched person seen by two cameras or more.
    {
      std::vector<Eigen::Vector2d> ps;
      for (const auto& [id, p] : fused) ps.push_back(p);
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
        ++r.overlap_objects;
        if (!used[j] && m.truth_to[*nearest] >= 0) ++r.duplicates;
      }
    }
    for (std::size_t i = 0; i < scene.cams.size(); ++i) {
      Cam& c = scene.cams[i];
      std::vector<std::pair<int64_t, Eigen::Vector2d>> est;
      for (auto it = c.latest.begin(); it != c.latest.end();) {
        const auto& [o, sent] = it->second;
        if (t - sent > 0.7) {
          it = c.latest.erase(it);
          continue;
        }
        // The camera's own track, predicted to this instant like the fused objects are.
        const double dt = t - sent;
        const Eigen::Vector2d p(o.position_in_site_m.x + o.velocity_in_site_mps.x * dt, o.position_in_site_m.y + o.velocity_in_site_mps.y * dt);
        if (in_scope(p)) est.emplace_back(static_cast<int64_t>(it->first >> 1), p);
        ++it;
      }
      r.single[i].add(frame, truth, est);
    }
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
  RunResult r = run_scene(*clean, o.start_s, o.seconds, o.seed);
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
  RunResult rf = run_scene(*faulty, o.start_s, o.check_seconds, o.seed + 1);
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
      {"fusion", {{"born", r.stats.born}, {"merged", r.stats.merged}, {"handovers", r.stats.handovers}, {"released", r.stats.released},
                  {"mean_update_ms", r.updates > 0 ? r.fusion_ms / static_cast<double>(r.updates) : 0.0}}},
  };
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  return 0;
}

}  // namespace livemap::bench
