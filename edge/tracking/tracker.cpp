#include "edge/tracking/tracker.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Dense>

#include "common/tracking/assignment.hpp"

namespace livemap::edge {
namespace {

// splitmix64's finaliser: a bijection of 64-bit values.
uint64_t mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

constexpr double kInitialSpeedSd = 3.0;  // m/s, a new track's velocity before its second fix

// Fastest plausible motion of a class (m/s); the config's limit for vehicles and the unknown.
double speed_limit(ObjectClass c, double configured) {
  switch (c) {
    case ObjectClass::kPerson: return std::min(configured, 7.0);
    case ObjectClass::kBicycle: return std::min(configured, 20.0);
    default: return configured;
  }
}

}  // namespace

ObjectClass Track::object_class() const {
  std::size_t best = 0;
  for (std::size_t i = 1; i < class_votes.size(); ++i) {
    if (class_votes[i] > class_votes[best]) best = i;
  }
  if (class_votes[best] > 0) return static_cast<ObjectClass>(best);
  const auto h = height_m.value(), w = width_m.value();
  if (!h || !w) return ObjectClass::kUnknown;
  if (*h >= 1.0 && *h <= 2.4 && *w <= 1.3) return ObjectClass::kPerson;
  if (*w > 1.6) return ObjectClass::kCar;
  return ObjectClass::kUnknown;
}

Eigen::Vector2d Track::velocity() const {
  const double f = filter_speed_mps();
  if (f < 1e-9) return Eigen::Vector2d::Zero();
  return x.tail<2>() * (speed_mps() / f);
}

double Track::heading_deg() const {
  if (filter_speed_mps() < 1e-6) return 0;
  double h = std::atan2(x[2], x[3]) * 180.0 / M_PI;
  return h < 0 ? h + 360 : h;
}

Tracker::Tracker(const config::TrackingConfig& config, const geo::GeoLut& lut, const geo::CameraModel* camera, double nominal_fps)
    : config_(config), lut_(lut), camera_(camera), nominal_dt_(nominal_fps > 0 ? 1.0 / nominal_fps : 0.1) {
  std::random_device rd;
  id_key_ = (static_cast<uint64_t>(rd()) << 32) ^ rd();
}

uint64_t Tracker::next_id() {
  // Distinct counters give distinct ids; 0 is skipped (it means "none" on the wire).
  for (;;) {
    const uint64_t id = mix64(id_key_ + ++id_counter_ * 0x9e3779b97f4a7c15ULL);
    if (id != 0) return id;
  }
}

std::optional<GroundFix> Tracker::measure(const Detection& d) const {
  const double u = d.box.left + d.box.width / 2 - 0.5, v = d.box.top + d.box.height - 0.5;  // pixel-centre coordinates
  const auto foot = lut_.lookup(u, v);
  if (!foot) return std::nullopt;
  // Jacobian of the ground position with respect to the pixel, by central differences.
  const double h = 1.0;
  const auto pu0 = lut_.lookup(u - h, v), pu1 = lut_.lookup(u + h, v);
  const auto pv0 = lut_.lookup(u, v - h), pv1 = lut_.lookup(u, v + h);
  Eigen::Matrix2d j = Eigen::Matrix2d::Zero();
  if (pu0 && pu1) j.col(0) = ((*pu1 - *pu0) / (2 * h)).head<2>();
  if (pv0 && pv1) j.col(1) = ((*pv1 - *pv0) / (2 * h)).head<2>();
  const double s = config_.pixel_noise_px, m = config_.min_position_noise_m;
  GroundFix out{d, foot->head<2>(), (*foot)[2], s * s * j * j.transpose() + m * m * Eigen::Matrix2d::Identity()};
  return out;
}

void Tracker::predict(Track& t, double dt) const {
  if (dt <= 0) return;
  Eigen::Matrix4d f = Eigen::Matrix4d::Identity();
  f(0, 2) = f(1, 3) = dt;
  const double q = config_.acceleration_mps2 * config_.acceleration_mps2;
  Eigen::Matrix4d qm = Eigen::Matrix4d::Zero();
  const double dt2 = dt * dt, dt3 = dt2 * dt, dt4 = dt3 * dt;
  for (int a = 0; a < 2; ++a) {
    qm(a, a) = q * dt4 / 4;
    qm(a, a + 2) = qm(a + 2, a) = q * dt3 / 2;
    qm(a + 2, a + 2) = q * dt2;
  }
  t.x = f * t.x;
  t.p = f * t.p * f.transpose() + qm;
}

void Tracker::correct(Track& t, const Measurement& m, double t_s, UtcTime utc) {
  Eigen::Matrix<double, 2, 4> hm = Eigen::Matrix<double, 2, 4>::Zero();
  hm(0, 0) = hm(1, 1) = 1;
  auto update = [&](const Eigen::Vector2d& z, const Eigen::Matrix2d& r) {
    const Eigen::Vector2d innovation = z - hm * t.x;
    const Eigen::Matrix2d s = hm * t.p * hm.transpose() + r;
    const Eigen::Matrix<double, 4, 2> k = t.p * hm.transpose() * s.inverse();
    t.x += k * innovation;
    t.p = (Eigen::Matrix4d::Identity() - k * hm) * t.p;
    t.p = 0.5 * (t.p + t.p.transpose());
  };
  if (t.frames_since_match > 0 && t.hits > 1) {
    // Found again after a gap: the prediction coasted on a velocity nothing confirmed. Start
    // again from the filter as it was at the last match and re-run the gap on virtual
    // observations along the straight line from the last fix to this one (OC-SORT's ORU).
    const int steps = t.frames_since_match + 1;
    const double dt = (t_s - t.t_last_match) / steps;
    t.x = t.x_at_match;
    t.p = t.p_at_match;
    for (int k = 1; k < steps; ++k) {
      predict(t, dt);
      update(t.last_fix + (m.z - t.last_fix) * (static_cast<double>(k) / steps), m.r);
    }
    predict(t, dt);
  }
  update(m.z, m.r);
  record_match(t, m, t_s, utc);
}

void Tracker::record_match(Track& t, const Measurement& m, double t_s, UtcTime utc) {
  t.z = m.elevation;
  if (t.hits == 0) t.first_fix = m.z;
  t.travelled_m = std::max(t.travelled_m, (m.z - t.first_fix).norm());
  t.last_fix = m.z;
  t.x_at_match = t.x;
  t.p_at_match = t.p;
  const Detection& d = m.detection;
  t.box = d.box;
  t.confidence = d.confidence;
  blend_appearance(t.appearance, d.appearance, 0.2);
  if (d.object_class != ObjectClass::kUnknown) t.class_votes[static_cast<std::size_t>(d.object_class)] += d.confidence;
  if (camera_) {
    if (auto g = geo::measure_object_at(*camera_, Eigen::Vector3d(m.z.x(), m.z.y(), m.elevation), d.box)) {
      if (g->height_m > 0 && std::isfinite(g->height_m)) t.height_m.push(g->height_m);
      if (g->width_m > 0 && std::isfinite(g->width_m)) t.width_m.push(g->width_m);
    }
  }
  if (t.hits >= 2) t.speed_window.push(t.filter_speed_mps());  // not the two-point start
  ++t.hits;
  if (t.frames_since_match > 0) {  // found again: every track starts on a match
    t.t_resumed = t_s;
    t.resumed_gap_s = t_s - t.t_last_match;
  }
  t.gap_frames = t.frames_since_match;
  t.frames_since_match = 0;
  t.t_last_match = t_s;
  t.utc_last_match = utc;
  t.matched_this_frame = true;
  if (t.status != TrackStatus::kConfirmed && t.hits >= config_.confirm_hits) t.status = TrackStatus::kConfirmed;
  if (t.status == TrackStatus::kLost) t.status = TrackStatus::kConfirmed;
}

double Tracker::cost(const Track& t, const Measurement& m, Round round, double t_s) const {
  constexpr double inf = std::numeric_limits<double>::infinity();
  const ObjectClass dc = m.detection.object_class, tc = t.object_class();
  if (!classes_compatible(dc, tc)) return inf;
  const double elapsed = std::max(t_s - t.t_last_match, nominal_dt_);
  const double limit = speed_limit(dc != ObjectClass::kUnknown ? dc : tc, config_.max_speed_mps);
  const double noise_m = 3 * std::sqrt(m.r.trace());
  const Eigen::Matrix2d s = t.p.topLeftCorner<2, 2>() + m.r;
  const Eigen::Vector2d d = m.z - t.position();
  const double look = appearance_distance(t.appearance, m.detection.appearance);
  // A tentative track past its second fix has a velocity: it is compared by prediction.
  if (round == Round::kTwoPoint && t.hits > 1) round = Round::kPredicted;
  switch (round) {
    case Round::kTwoPoint: {
      // Before a velocity is known: anything reachable at the speed limit, plus noise.
      if (d.norm() > limit * elapsed + 3 * std::sqrt(s.trace())) return inf;
      return d.squaredNorm() / (s.trace() + 1e-9) + std::log(s.determinant() + 1e-12);
    }
    case Round::kPredicted: {
      const double d2 = d.dot(s.ldlt().solve(d));
      // The jump from the last fix must also be physically possible.
      if (d2 > config_.gate_chi2 || (m.z - t.last_fix).norm() > limit * elapsed + noise_m) return inf;
      // A lost track found again must also look like itself.
      if (t.status == TrackStatus::kLost && config_.appearance_weight > 0) {
        if (look > config_.appearance_gate) return inf;
        return d2 + std::log(s.determinant() + 1e-12) + config_.appearance_weight * look;
      }
      return d2 + std::log(s.determinant() + 1e-12);
    }
    case Round::kLastFix: {
      // Where it was last seen, not where its prediction drifted to (a walker who stopped
      // behind an occluder reappears where it vanished).
      const double from_last = (m.z - t.last_fix).norm();
      const double radius = config_.recovery_radius_m + noise_m;
      if (config_.recovery_radius_m <= 0 || from_last > radius || from_last > limit * elapsed + noise_m) return inf;
      if (config_.appearance_weight > 0 && look > config_.appearance_gate) return inf;
      return from_last / radius + config_.appearance_weight * look;
    }
  }
  return inf;
}

void Tracker::associate(const std::vector<Track*>& candidates, const std::vector<Measurement>& measurements,
                        const std::vector<int>& eligible, std::vector<char>& used, Round round, double t_s, UtcTime utc) {
  if (candidates.empty()) return;
  std::vector<int> free;
  for (int j : eligible) {
    if (!used[static_cast<std::size_t>(j)]) free.push_back(j);
  }
  if (free.empty()) return;
  Eigen::MatrixXd c(static_cast<Eigen::Index>(candidates.size()), static_cast<Eigen::Index>(free.size()));
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    for (std::size_t jj = 0; jj < free.size(); ++jj) {
      c(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(jj)) =
          cost(*candidates[i], measurements[static_cast<std::size_t>(free[jj])], round, t_s);
    }
  }
  for (const auto& [i, jj] : track::solve_assignment(c)) {
    Track& t = *candidates[static_cast<std::size_t>(i)];
    const std::size_t j = static_cast<std::size_t>(free[static_cast<std::size_t>(jj)]);
    const Measurement& m = measurements[j];
    if (round == Round::kTwoPoint && t.hits == 1) {
      // Two-point initialisation: velocity from the two fixes, position from the newer one.
      const double dt = std::max(t_s - t.t_last_match, 1e-3);
      const Eigen::Vector2d v = (m.z - t.position()) / dt;
      t.x << m.z, v;
      t.p.setZero();
      t.p.topLeftCorner<2, 2>() = m.r;
      t.p.bottomRightCorner<2, 2>() = 2 * m.r / (dt * dt) + Eigen::Matrix2d::Identity() * (config_.acceleration_mps2 * dt) *
                                                                  (config_.acceleration_mps2 * dt);
      t.p.topRightCorner<2, 2>() = m.r / dt;
      t.p.bottomLeftCorner<2, 2>() = m.r / dt;
      record_match(t, m, t_s, utc);
    } else {
      correct(t, m, t_s, utc);
    }
    used[j] = 1;
  }
}

std::vector<GroundFix> Tracker::georeference(const std::vector<Detection>& detections) const {
  std::vector<GroundFix> out;
  out.reserve(detections.size());
  for (const auto& d : detections) {
    if (auto m = measure(d)) out.push_back(*m);
  }
  return out;
}

void Tracker::start_track(const Measurement& m, double t_s, UtcTime utc) {
  Track t;
  t.id = next_id();
  ++started_;
  t.x << m.z, 0, 0;
  t.p.setZero();
  t.p.topLeftCorner<2, 2>() = m.r;
  t.p(2, 2) = t.p(3, 3) = kInitialSpeedSd * kInitialSpeedSd;
  t.height_m = geo::MedianWindow(static_cast<std::size_t>(config_.size_window));
  t.width_m = geo::MedianWindow(static_cast<std::size_t>(config_.size_window));
  t.speed_window = geo::MedianWindow(static_cast<std::size_t>(config_.size_window));
  t.t_first = t_s;
  t.utc_first = utc;
  record_match(t, m, t_s, utc);
  if (config_.confirm_hits <= 1) t.status = TrackStatus::kConfirmed;
  tracks_.push_back(std::move(t));
}

void Tracker::update(std::vector<GroundFix> measurements, double t_s, UtcTime utc, bool predict_only) {
  const double dt = t_last_ < 0 ? 0 : t_s - t_last_;
  t_last_ = t_s;
  for (auto& t : tracks_) {
    predict(t, dt);
    t.matched_this_frame = false;
    t.gap_frames = 0;
  }
  if (!predict_only) {
    // Confident and weak detections (ByteTrack); those below low_score take no part.
    std::vector<int> high, low;
    for (int j = 0; j < static_cast<int>(measurements.size()); ++j) {
      const double score = measurements[static_cast<std::size_t>(j)].detection.confidence;
      if (score >= config_.high_score) {
        high.push_back(j);
      } else if (score >= config_.low_score) {
        low.push_back(j);
      }
    }
    std::vector<char> used(measurements.size(), 0);
    auto with_status = [&](TrackStatus status) {
      std::vector<Track*> out;
      for (auto& t : tracks_) {
        if (t.status == status && !t.matched_this_frame) out.push_back(&t);
      }
      return out;
    };
    // Confirmed tracks take the confident detections first, then the weak ones; lost tracks
    // the confident ones left, by prediction and then by where they were last seen; then
    // tentative tracks. What confident detections are left start tracks.
    associate(with_status(TrackStatus::kConfirmed), measurements, high, used, Round::kPredicted, t_s, utc);
    associate(with_status(TrackStatus::kConfirmed), measurements, low, used, Round::kPredicted, t_s, utc);
    associate(with_status(TrackStatus::kLost), measurements, high, used, Round::kPredicted, t_s, utc);
    associate(with_status(TrackStatus::kLost), measurements, high, used, Round::kLastFix, t_s, utc);
    associate(with_status(TrackStatus::kTentative), measurements, high, used, Round::kTwoPoint, t_s, utc);
    for (int j : high) {
      if (!used[static_cast<std::size_t>(j)]) start_track(measurements[static_cast<std::size_t>(j)], t_s, utc);
    }
  }
  // Tracks confirmed on this frame may continue one that was lost or ended.
  if (config_.stitch_s > 0) {
    for (auto& t : tracks_) {
      if (t.matched_this_frame && t.status == TrackStatus::kConfirmed && t.hits == std::max(1, config_.confirm_hits) && t.root_id == 0) stitch(t);
    }
  }
  // Lifecycle: unmatched tentative tracks die after one missed detection frame; confirmed ones
  // coast as lost until max_coast_s, and are remembered stitch_s longer.
  for (auto& t : tracks_) {
    if (t.matched_this_frame || predict_only) continue;
    ++t.frames_since_match;
    if (t.status == TrackStatus::kConfirmed) t.status = TrackStatus::kLost;
  }
  std::erase_if(tracks_, [&](const Track& t) {
    if (t.status == TrackStatus::kTentative) return t.frames_since_match > 1;
    if (t.superseded) return true;
    if (t_s - t.t_last_match <= config_.max_coast_s) return false;
    if (config_.stitch_s > 0) ended_.push_back({t.root(), t.last_fix, t.x_at_match.tail<2>(), t.t_last_match, t.object_class(), t.appearance});
    return true;
  });
  std::erase_if(ended_, [&](const Ended& e) { return t_s - e.t_last_match > config_.max_coast_s + config_.stitch_s; });
}

void Tracker::stitch(Track& t) {
  // Where each candidate would be when this track began, from its last fix and velocity; the
  // nearest within reach is its predecessor. Reach: the recovery radius, plus a fifth of the
  // distance its own speed covers in the gap (it may have slowed). Both moving, they must head
  // the same way (within about 35°): a vehicle on the other carriageway is not a fragment.
  const ObjectClass tc = t.object_class();
  const Eigen::Vector2d v_new = t.x.tail<2>();
  auto reachable = [&](const Eigen::Vector2d& last_fix, const Eigen::Vector2d& v, double t_last, ObjectClass c,
                       const Appearance& look) -> std::optional<double> {
    if (config_.appearance_weight > 0 && appearance_distance(look, t.appearance) > config_.appearance_gate) return std::nullopt;
    const double gap = t.t_first - t_last;
    if (gap < 0 || gap > config_.max_coast_s + config_.stitch_s) return std::nullopt;
    if (!classes_compatible(c, tc)) return std::nullopt;
    if ((t.first_fix - last_fix).norm() > speed_limit(c != ObjectClass::kUnknown ? c : tc, config_.max_speed_mps) * std::max(gap, nominal_dt_) + 1.0) {
      return std::nullopt;
    }
    if (v.norm() > 1.0 && v_new.norm() > 1.0 && v.dot(v_new) < 0.8 * v.norm() * v_new.norm()) return std::nullopt;
    const double d = (t.first_fix - (last_fix + v * gap)).norm();
    if (d > std::max(config_.recovery_radius_m, 0.5) + 0.2 * v.norm() * gap + 0.5) return std::nullopt;
    return d;
  };
  double best = std::numeric_limits<double>::infinity();
  uint64_t root = 0;
  std::ptrdiff_t ended_at = -1;
  Track* lost = nullptr;
  for (std::size_t i = 0; i < ended_.size(); ++i) {
    const Ended& e = ended_[i];
    if (auto d = reachable(e.last_fix, e.velocity, e.t_last_match, e.object_class, e.appearance); d && *d < best) {
      best = *d, root = e.root, ended_at = static_cast<std::ptrdiff_t>(i), lost = nullptr;
    }
  }
  for (auto& other : tracks_) {
    if (&other == &t || other.status != TrackStatus::kLost || other.matched_this_frame) continue;
    if (auto d = reachable(other.last_fix, other.x_at_match.tail<2>(), other.t_last_match, other.object_class(), other.appearance);
        d && *d < best) {
      best = *d, root = other.root(), ended_at = -1, lost = &other;
    }
  }
  if (root == 0) return;
  t.root_id = root;
  ++stitched_;
  if (ended_at >= 0) ended_.erase(ended_.begin() + ended_at);
  // A lost track that is continued is ended: the new one carries it on.
  if (lost) lost->superseded = true;
}

std::vector<geo::BoxPx> Tracker::moving_boxes(double min_travel_m, double min_speed_mps) const {
  std::vector<geo::BoxPx> out;
  for (const auto& t : tracks_) {
    if (t.frames_since_match > 2) continue;
    if (t.travelled_m >= min_travel_m || (t.hits > 1 && t.speed_mps() >= min_speed_mps)) out.push_back(t.box);
  }
  return out;
}

}  // namespace livemap::edge
