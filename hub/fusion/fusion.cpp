#include "hub/fusion/fusion.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "common/geometry/polygon.hpp"
#include "common/tracking/assignment.hpp"

namespace livemap::hub::fusion {
namespace {

double seconds(Duration d) { return std::chrono::duration<double>(d).count(); }

// Classes that can be one object: a person, a two-wheeler, a four-wheeler; unknown is any.
int class_group(ObjectClass c) {
  switch (c) {
    case ObjectClass::kPerson: return 1;
    case ObjectClass::kBicycle:
    case ObjectClass::kMotorcycle: return 2;
    case ObjectClass::kCar:
    case ObjectClass::kBus:
    case ObjectClass::kTruck: return 3;
    case ObjectClass::kUnknown: return 0;
  }
  return 0;
}
bool compatible(ObjectClass a, ObjectClass b) {
  const int ga = class_group(a), gb = class_group(b);
  return ga == 0 || gb == 0 || ga == gb;
}

uint64_t mix64(uint64_t x) {  // splitmix64's finaliser: a bijection
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

constexpr double kCell = 6.0;  // m, the spatial hash of objects for candidate search
// More objects than this in one 6 m cell (5.5 per m², past the densest crowd) is a flood of
// invented tracks, not people: such a cell is not searched for associations or merges (its
// tracks start objects of their own), so one sender cannot make an update quadratic.
constexpr std::size_t kMaxPerCell = 200;
std::pair<int64_t, int64_t> cell_of(const Eigen::Vector2d& p) {
  return {static_cast<int64_t>(std::floor(p.x() / kCell)), static_cast<int64_t>(std::floor(p.y() / kCell))};
}

double mahalanobis2(const Eigen::Vector2d& d, const Eigen::Matrix2d& s) { return d.dot(s.ldlt().solve(d)); }

}  // namespace

Fusion::Fusion(FusionConfig config, std::optional<uint64_t> id_seed) : config_(config) {
  if (id_seed) {
    id_key_ = *id_seed;
  } else {
    std::random_device rd;
    id_key_ = (static_cast<uint64_t>(rd()) << 32) ^ rd();
  }
}

uint64_t Fusion::new_id() {
  for (;;) {
    const uint64_t id = mix64(id_key_ + 0x9e3779b97f4a7c15ULL * ++id_counter_);
    if (id != 0 && !objects_.count(id)) return id;
  }
}

bool Fusion::observe(const ObjectState& s, UtcTime now) {
  CameraInputStats& in = input_[s.camera_id];
  ++in.samples;
  const LocalKey key{s.camera_id, s.track_id};
  Eigen::Matrix2d P;
  if (s.position_sd) {
    const auto c = covariance(*s.position_sd);
    P << c[0], c[1], c[1], c[2];
  } else {
    P = Eigen::Matrix2d::Identity() * config_.unknown_position_sd_m * config_.unknown_position_sd_m;
  }
  P = P * config_.covariance_scale + Eigen::Matrix2d::Identity() * 0.05 * 0.05;  // no fix is better than 5 cm
  const Eigen::Vector2d p(s.position_in_site_m.x, s.position_in_site_m.y);
  if (auto c = coverage_.find(s.camera_id); c != coverage_.end()) {
    const double m = config_.coverage_margin_m;
    const Coverage& cov = c->second;
    const bool near_box = p.x() >= cov.lo.x() - m && p.x() <= cov.hi.x() + m && p.y() >= cov.lo.y() - m && p.y() <= cov.hi.y() + m;
    if (!near_box || geo::signed_distance_to_ring(p, cov.ring) > m) {
      ++in.outside_coverage;
      return false;
    }
  }
  auto it = index_.find(key);
  if (it == index_.end()) {
    it = index_.emplace(key, locals_.size()).first;
    Local& l = locals_.emplace_back();
    l.camera = s.camera_id;
    l.track = s.track_id;
    l.first = now;
  } else {
    const Local& l = locals_[it->second];
    if (s.t_capture < l.t_raw) {
      ++in.backwards;
      return false;
    }
    if (s.t_capture == l.t_raw) {
      if ((p - l.p).norm() > 0.5) ++in.duplicate_track_ids;
      return false;  // a repeat, or a second object under one id: either way not a new fix
    }
  }
  Local& l = locals_[it->second];
  if (config_.current_intervals > 0) {
    Cadence& c = cadence_[s.camera_id];
    if (l.t_raw != UtcTime{}) {
      // Intervals up to a second are the edge's sampling; a longer one is a gap.
      if (const double dt = seconds(s.t_capture - l.t_raw); dt > 0 && dt <= 1.0) {
        c.intervals[c.n++ % c.intervals.size()] = dt;
        if (c.n % 4 == 1 || c.n < c.intervals.size()) {
          std::array<double, 31> v = c.intervals;
          const std::size_t k = std::min(c.n, v.size());
          std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k / 2), v.begin() + static_cast<std::ptrdiff_t>(k));
          c.median = from_seconds(v[k / 2]);
        }
      }
    }
    l.current_for = c.median > Duration::zero() ? std::min(config_.stale_after, std::chrono::duration_cast<Duration>(c.median * config_.current_intervals))
                                                : config_.stale_after;
  } else {
    l.current_for = config_.stale_after;
  }
  // Half a millisecond of slack: the wire carries the gap in whole milliseconds.
  if (config_.reassociate_gap > Duration::zero() && l.object != 0 && s.fix_gap_s > 0 &&
      from_seconds(s.fix_gap_s) >= config_.reassociate_gap - std::chrono::microseconds(500)) {
    // Its edge found it again after a gap: whether it is still the person of its object is
    // for the assignment to decide, with the velocity weighed as a new track's.
    l.object = 0;
    l.proposals = 0;
    l.first = now;
    ++in.reassociated;
  }
  l.last = s;
  l.p = p;
  l.v = {s.velocity_in_site_mps.x, s.velocity_in_site_mps.y};
  l.P = P;
  l.t_raw = s.t_capture;
  l.heard = now;
  return true;
}

void Fusion::set_coverage(const std::string& camera, std::vector<Eigen::Vector2d> ring) {
  coverage_index_stale_ = true;
  if (ring.size() < 3) {
    coverage_.erase(camera);
    return;
  }
  Coverage c{std::move(ring), {}, {}};
  c.lo = c.hi = c.ring.front();
  for (const auto& v : c.ring) {
    c.lo = c.lo.cwiseMin(v);
    c.hi = c.hi.cwiseMax(v);
  }
  coverage_[camera] = std::move(c);
}

namespace {

int64_t coverage_cell(int64_t ix, int64_t iy) { return (ix << 32) ^ (iy & 0xffffffff); }

}  // namespace

void Fusion::index_coverage() {
  coverage_cells_.clear();
  coverage_large_.clear();
  coverage_list_.assign(coverage_.begin(), coverage_.end());
  for (uint32_t k = 0; k < coverage_list_.size(); ++k) {
    const Coverage& c = coverage_list_[k].second;
    const auto x0 = static_cast<int64_t>(std::floor(c.lo.x() / kCoverageCell)), x1 = static_cast<int64_t>(std::floor(c.hi.x() / kCoverageCell));
    const auto y0 = static_cast<int64_t>(std::floor(c.lo.y() / kCoverageCell)), y1 = static_cast<int64_t>(std::floor(c.hi.y() / kCoverageCell));
    if ((x1 - x0 + 1) * (y1 - y0 + 1) > kMaxCoverageCells) {
      coverage_large_.push_back(k);
      continue;
    }
    for (int64_t ix = x0; ix <= x1; ++ix) {
      for (int64_t iy = y0; iy <= y1; ++iy) coverage_cells_[coverage_cell(ix, iy)].push_back(k);
    }
  }
  coverage_index_stale_ = false;
}

void Fusion::expected_cameras(const Eigen::Vector2d& p, std::vector<std::string>& out) const {
  out.clear();
  auto test = [&](uint32_t k) {
    const auto& [camera, c] = coverage_list_[k];
    if (p.x() < c.lo.x() || p.x() > c.hi.x() || p.y() < c.lo.y() || p.y() > c.hi.y()) return;
    if (geo::signed_distance_to_ring(p, c.ring) <= -config_.coverage_inner_m) out.push_back(camera);
  };
  for (uint32_t k : coverage_large_) test(k);
  const auto cell = coverage_cells_.find(coverage_cell(static_cast<int64_t>(std::floor(p.x() / kCoverageCell)),
                                                       static_cast<int64_t>(std::floor(p.y() / kCoverageCell))));
  if (cell != coverage_cells_.end()) {
    for (uint32_t k : cell->second) test(k);
  }
  std::sort(out.begin(), out.end());
}

bool Fusion::confirmed_single(const Object& o, const std::string& camera, UtcTime now) {
  const Duration age = now - o.t_first;
  if (age < config_.confirm_single) return false;
  if (age >= config_.confirm_overlap) return true;
  expected_cameras(o.p, expected_scratch_);
  for (const std::string& c : expected_scratch_) {
    if (c != camera) return false;
  }
  return true;
}

bool Fusion::confirmed_beside(const Object& o, const std::map<std::pair<int64_t, int64_t>, std::vector<uint64_t>>& grid, UtcTime now) const {
  if (now - o.t_first >= config_.confirm_beside || config_.beside_m <= 0) return true;
  const auto [cx, cy] = cell_of(o.p);
  const int64_t reach = static_cast<int64_t>(std::ceil(config_.beside_m / kCell));
  for (int64_t dx = -reach; dx <= reach; ++dx) {
    for (int64_t dy = -reach; dy <= reach; ++dy) {
      auto g = grid.find({cx + dx, cy + dy});
      if (g == grid.end() || g->second.size() > kMaxPerCell) continue;
      for (uint64_t id : g->second) {
        const Object& other = objects_.at(id);
        if (other.id != o.id && other.t_first < o.t_first && (other.p - o.p).norm() <= config_.beside_m) return false;
      }
    }
  }
  return true;
}

void Fusion::forget(const std::string& camera, uint64_t track) {
  auto it = index_.find({camera, track});
  if (it == index_.end()) return;
  Local& l = locals_[it->second];
  l.heard = UtcTime{};  // long quiet: neither live nor kept at the next update
  l.object = 0;
  index_.erase(it);
}

double Fusion::clock_offset_ms(const std::string& camera) const {
  auto it = check_index_.find(camera);
  if (it == check_index_.end() || check_x_.size() == 0) return 0;
  const auto i = static_cast<Eigen::Index>(it->second);
  if (3 * i + 2 >= check_x_.size() || check_pairs_[static_cast<std::size_t>(i)] < static_cast<uint64_t>(config_.min_check_pairs)) return 0;
  return check_x_[3 * i + 2] * 1000.0;
}

UtcTime Fusion::corrected(const Local& l) const {
  if (!config_.correct_clock_offsets) return l.t_raw;
  return l.t_raw - from_seconds(clock_offset_ms(l.camera) / 1000.0);
}

double Fusion::velocity_var(const Local& l) const {
  const double young = config_.young_velocity_sd_mps * std::exp(-seconds(l.heard - l.first) / std::max(1e-3, seconds(config_.young_velocity_tau)));
  return config_.velocity_sd_mps * config_.velocity_sd_mps + young * young;
}

void Fusion::predict(const Local& l, UtcTime t, Eigen::Vector2d& p, Eigen::Matrix2d& P) const {
  const double dt = seconds(t - corrected(l));
  p = l.p + l.v * dt;
  const double sa = 0.5 * config_.process_accel_mps2 * dt * dt;
  P = l.P + Eigen::Matrix2d::Identity() * (velocity_var(l) * dt * dt + sa * sa);
}

bool Fusion::combine(const std::vector<std::size_t>& members, UtcTime t, Eigen::Vector2d& p, Eigen::Matrix2d& P, Eigen::Vector2d& v,
                     double& vv, std::optional<std::size_t> skip) const {
  double inv_trace_sum = 0, inv_vv_sum = 0;
  std::vector<std::pair<Eigen::Vector2d, Eigen::Matrix2d>> predicted;
  std::vector<std::size_t> used;
  for (std::size_t m : members) {
    if (skip && m == *skip) continue;
    Eigen::Vector2d pm;
    Eigen::Matrix2d Pm;
    predict(locals_[m], t, pm, Pm);
    predicted.emplace_back(pm, Pm);
    used.push_back(m);
    inv_trace_sum += 1.0 / Pm.trace();
    inv_vv_sum += 1.0 / velocity_var(locals_[m]);
  }
  if (predicted.empty()) return false;
  Eigen::Matrix2d info = Eigen::Matrix2d::Zero();
  Eigen::Vector2d info_p = Eigen::Vector2d::Zero();
  v.setZero();
  double v_info = 0;
  for (std::size_t k = 0; k < predicted.size(); ++k) {
    const auto& [pm, Pm] = predicted[k];
    const double w = (1.0 / Pm.trace()) / inv_trace_sum;
    const Eigen::Matrix2d inv = Pm.inverse();
    info += w * inv;
    info_p += w * inv * pm;
    // The velocity by covariance intersection too, on its own variance: a young track's
    // start-up transient weighs little beside a settled one.
    const double vk = velocity_var(locals_[used[k]]);
    const double wv = (1.0 / vk) / inv_vv_sum;
    v += wv * locals_[used[k]].v;
    v_info += wv / vk;
  }
  vv = 1.0 / v_info;
  P = info.inverse();
  p = P * info_p;
  return true;
}

void Fusion::estimate(Object& o, UtcTime now) {
  std::vector<std::size_t>& live = o.used;
  live.clear();
  for (std::size_t m : o.members) {
    if (current(locals_[m], now)) live.push_back(m);
  }
  // Robust to one wrong track: while the member that fits the rest worst lies beyond the
  // position gate from them, it is left out of the estimate (it stays bound until the
  // association moves it); of two that disagree, the one bound longer is kept.
  while (live.size() >= 2) {
    double worst = -1;
    std::size_t at = 0;
    for (std::size_t k = 0; k < live.size(); ++k) {
      const Local& l = locals_[live[k]];
      Eigen::Vector2d pr, po, vo;
      Eigen::Matrix2d Pr, Po;
      double vvo = 0;
      predict(l, now, pr, Pr);
      if (!combine(live, now, po, Po, vo, vvo, live[k])) continue;
      const double d2 = mahalanobis2(pr - po, Pr + Po);
      if (d2 > worst) worst = d2, at = k;
    }
    if (worst <= config_.position_gate_chi2) break;
    if (live.size() == 2) at = locals_[live[0]].bound <= locals_[live[1]].bound ? 1 : 0;
    live.erase(live.begin() + static_cast<std::ptrdiff_t>(at));
  }
  if (!live.empty() && combine(live, now, o.p, o.P, o.v, o.vv)) {
    o.t = now;
    o.t_seen = now;
    return;
  }
  // Coasting on its velocity until a camera takes it up again.
  const double dt = seconds(now - o.t);
  o.p += o.v * dt;
  const double sa = 0.5 * config_.process_accel_mps2 * dt * dt;
  o.P += Eigen::Matrix2d::Identity() * (o.vv * dt * dt + sa * sa);
  o.t = now;
}

bool Fusion::live(const Local& l, UtcTime now) const { return now - l.heard <= config_.stale_after; }

bool Fusion::current(const Local& l, UtcTime now) const { return now - l.heard <= l.current_for; }

Duration Fusion::support(const Object& o, UtcTime now) const {
  Duration s{};
  for (std::size_t m : o.members) {
    if (current(locals_[m], now)) s += now - locals_[m].bound;
  }
  return s;
}

bool Fusion::keeps_id(const Object& a, const Object& b, UtcTime now) const {
  const Duration sa = support(a, now), sb = support(b, now);
  if (sa != sb) return sa > sb;
  return a.t_first <= b.t_first;
}

void Fusion::absorb(Object& keep, Object& drop, UtcTime now) {
  for (std::size_t m : drop.members) {
    Local& l = locals_[m];
    bool taken = false;
    for (std::size_t k : keep.members) taken |= locals_[k].camera == l.camera;
    l.object = taken ? 0 : keep.id;  // one track per camera: a second of the same camera is let go
    l.proposals = 0;
    if (!taken) keep.members.push_back(m);
  }
  drop.members.clear();
  keep.t_first = std::min(keep.t_first, drop.t_first);
  keep.t_seen = std::max(keep.t_seen, drop.t_seen);
  for (auto it = agree_.begin(); it != agree_.end();) {
    it = it->first.first == drop.id || it->first.second == drop.id ? agree_.erase(it) : std::next(it);
  }
  const uint64_t dropped = drop.id;
  objects_.erase(dropped);  // `drop` is gone from here on
  estimate(keep, now);
  ++stats_.merged;
}

void Fusion::join(std::size_t track, Object& o, UtcTime now) {
  Local& l = locals_[track];
  bool others_live = false;
  for (auto m = o.members.begin(); m != o.members.end();) {
    if (locals_[*m].camera == l.camera) {
      locals_[*m].object = 0;  // the camera's other track there gives its place up
      locals_[*m].proposals = 0;
      m = o.members.erase(m);
    } else {
      others_live |= live(locals_[*m], now);
      ++m;
    }
  }
  // Taken over from other cameras that no longer see it.
  if (!others_live && !o.members.empty() && std::find(o.last_cameras.begin(), o.last_cameras.end(), l.camera) == o.last_cameras.end()) {
    ++stats_.handovers;
  }
  l.object = o.id;
  l.proposals = 0;
  l.bound = now;
  o.members.push_back(track);
  estimate(o, now);
}

uint64_t Fusion::start_object(std::size_t track, UtcTime now) {
  Local& l = locals_[track];
  Object o;
  o.id = new_id();
  o.members = {track};
  o.t = o.t_first = o.t_seen = o.id_since = now;
  o.object_class = l.last.object_class;
  l.object = o.id;
  l.proposals = 0;
  l.bound = now;
  estimate(o, now);
  const uint64_t id = o.id;
  objects_.emplace(id, std::move(o));
  ++stats_.born;
  return id;
}

void Fusion::associate(UtcTime now) {
  std::map<std::pair<int64_t, int64_t>, std::vector<uint64_t>> grid;
  for (auto& [id, o] : objects_) {
    estimate(o, now);
    grid[cell_of(o.p)].push_back(id);
  }
  std::map<std::string, std::vector<std::size_t>> by_camera;  // camera → its live tracks
  for (std::size_t i = 0; i < locals_.size(); ++i) {
    if (live(locals_[i], now)) by_camera[locals_[i].camera].push_back(i);
  }
  constexpr uint64_t kAlone = ~uint64_t{0};
  struct Candidate {
    uint64_t id;
    Eigen::Vector2d p, v;
    Eigen::Matrix2d P;
    double vv;
    ObjectClass object_class;
  };
  for (auto& [camera, rows] : by_camera) {
    // The places this camera's tracks may take: an object other cameras see now (at their
    // estimate without this camera, so a track is weighed against what the others say), or
    // one no camera sees now (coasting: a hand-over). An object only this camera sees is its
    // track's own and no other's.
    std::vector<Candidate> cols;
    std::set<uint64_t> seen;
    std::vector<Eigen::Vector2d> rp(rows.size());
    std::vector<Eigen::Matrix2d> rP(rows.size());
    std::vector<std::size_t> others;
    for (std::size_t r = 0; r < rows.size(); ++r) {
      predict(locals_[rows[r]], now, rp[r], rP[r]);
      const auto [cx, cy] = cell_of(rp[r]);
      for (int64_t dx = -1; dx <= 1; ++dx) {
        for (int64_t dy = -1; dy <= 1; ++dy) {
          auto g = grid.find({cx + dx, cy + dy});
          if (g == grid.end() || g->second.size() > kMaxPerCell) continue;
          for (uint64_t id : g->second) {
            if (!seen.insert(id).second) continue;
            auto it = objects_.find(id);
            if (it == objects_.end()) continue;
            const Object& o = it->second;
            others.clear();
            bool any_live = false;
            for (std::size_t m : o.members) {
              if (!live(locals_[m], now)) continue;
              any_live = true;
              if (locals_[m].camera != camera) others.push_back(m);
            }
            Candidate c{id, o.p, o.v, o.P, o.vv, o.object_class};
            if (!others.empty()) {
              combine(others, now, c.p, c.P, c.v, c.vv);
            } else if (any_live) {
              continue;
            }
            cols.push_back(c);
          }
        }
      }
    }
    // Rows: the camera's live tracks, bound or not. Columns: the candidates, then one "alone"
    // per track (stay in an object only this camera sees, or start one), at the cost of a
    // match on the gate. The current place is favoured by switch_margin_chi2.
    std::vector<std::vector<std::pair<std::size_t, double>>> gated(rows.size());  // (candidate, cost)
    for (std::size_t r = 0; r < rows.size(); ++r) {
      const Local& l = locals_[rows[r]];
      const double lvv = velocity_var(l);
      for (std::size_t c = 0; c < cols.size(); ++c) {
        const Candidate& k = cols[c];
        if (!compatible(l.last.object_class, k.object_class)) continue;
        const Eigen::Matrix2d S = rP[r] + k.P;
        const double d2 = mahalanobis2(rp[r] - k.p, S) + (l.v - k.v).squaredNorm() / (lvv + k.vv);
        if (d2 > config_.gate_chi2) continue;
        gated[r].emplace_back(c, d2 + std::log(S.determinant()) - (l.object == k.id ? config_.switch_margin_chi2 : 0.0));
      }
    }
    // One assignment per group of tracks that compete for a candidate (connected through
    // shared candidates): tracks far apart never share a matrix, and a track with no candidate
    // in its gate is alone without one, so a flood of invented tracks costs no quadratic
    // matrix. In each: the group's candidates, then one "alone" per track.
    std::vector<std::size_t> group(rows.size());
    for (std::size_t r = 0; r < rows.size(); ++r) group[r] = r;
    auto find = [&](std::size_t x) {
      while (group[x] != x) x = group[x] = group[group[x]];
      return x;
    };
    {
      std::vector<std::size_t> first_row(cols.size(), rows.size());
      for (std::size_t r = 0; r < rows.size(); ++r) {
        for (const auto& [c, cost] : gated[r]) {
          if (first_row[c] == rows.size()) {
            first_row[c] = r;
          } else {
            group[find(r)] = find(first_row[c]);
          }
        }
      }
    }
    std::map<std::size_t, std::vector<std::size_t>> groups;
    for (std::size_t r = 0; r < rows.size(); ++r) {
      if (!gated[r].empty()) groups[find(r)].push_back(r);
    }
    std::vector<uint64_t> target(rows.size(), kAlone);
    for (const auto& [root, members] : groups) {
      std::map<std::size_t, Eigen::Index> col_at;
      for (std::size_t r : members) {
        for (const auto& [c, cost] : gated[r]) col_at.emplace(c, 0);
      }
      std::vector<std::size_t> col_of;
      for (auto& [c, at] : col_at) {
        at = static_cast<Eigen::Index>(col_of.size());
        col_of.push_back(c);
      }
      const auto R = static_cast<Eigen::Index>(members.size()), C = static_cast<Eigen::Index>(col_of.size());
      Eigen::MatrixXd cost = Eigen::MatrixXd::Constant(R, C + R, std::numeric_limits<double>::infinity());
      for (Eigen::Index k = 0; k < R; ++k) {
        const std::size_t r = members[static_cast<std::size_t>(k)];
        for (const auto& [c, v] : gated[r]) cost(k, col_at.at(c)) = v;
        cost(k, C + k) = config_.gate_chi2 + std::log((2 * rP[r]).determinant());
      }
      for (const auto& [k, c] : track::solve_assignment(cost)) {
        if (c < C) target[members[static_cast<std::size_t>(k)]] = cols[col_of[static_cast<std::size_t>(c)]].id;
      }
    }
    for (std::size_t r = 0; r < rows.size(); ++r) {
      const std::size_t i = rows[r];
      Local& l = locals_[i];
      auto cur = l.object ? objects_.find(l.object) : objects_.end();
      if (cur == objects_.end()) {
        // Unbound: it takes its place at once.
        l.object = 0;
        auto t = target[r] == kAlone ? objects_.end() : objects_.find(target[r]);
        if (t == objects_.end()) {
          const uint64_t id = start_object(i, now);
          grid[cell_of(objects_.at(id).p)].push_back(id);
        } else {
          join(i, t->second, now);
        }
        continue;
      }
      bool shared = false;  // its object is seen now by other cameras too
      for (std::size_t m : cur->second.members) shared |= m != i && locals_[m].camera != camera && live(locals_[m], now);
      if (target[r] == l.object || (target[r] == kAlone && !shared)) {
        l.proposals = 0;  // where it is
        continue;
      }
      if (l.proposed == target[r]) {
        ++l.proposals;
      } else {
        l.proposed = target[r];
        l.proposals = 1;
      }
      // Leaving other cameras' object takes unbind_after updates of the assignment's
      // preference (a camera's tracker swapped two people); joining them with an object only
      // this camera sees takes merge_after (the two are one: merged, the older id kept).
      if (l.proposals < (shared ? config_.unbind_after : config_.merge_after)) continue;
      Object& from = cur->second;
      auto t = target[r] == kAlone ? objects_.end() : objects_.find(target[r]);
      if (!shared && t != objects_.end()) {
        Object& to = t->second;
        if (keeps_id(from, to, now)) {
          absorb(from, to, now);
        } else {
          absorb(to, from, now);
        }
        continue;
      }
      from.members.erase(std::find(from.members.begin(), from.members.end(), i));
      l.object = 0;
      if (shared) ++stats_.released;
      if (t == objects_.end()) {
        const uint64_t id = start_object(i, now);
        grid[cell_of(objects_.at(id).p)].push_back(id);
      } else {
        join(i, t->second, now);
      }
      estimate(from, now);
    }
  }
}

void Fusion::merge(UtcTime now) {
  std::map<std::pair<int64_t, int64_t>, std::vector<uint64_t>> grid;
  std::map<uint64_t, std::set<std::string>> cameras;
  for (const auto& [id, o] : objects_) {
    if (now - o.t_seen > config_.stale_after) continue;
    grid[cell_of(o.p)].push_back(id);
    for (std::size_t m : o.members) {
      if (current(locals_[m], now)) cameras[id].insert(locals_[m].camera);
    }
  }
  std::map<std::pair<uint64_t, uint64_t>, int> agree;
  std::vector<std::pair<uint64_t, uint64_t>> to_merge;
  for (const auto& [cell, ids] : grid) {
    if (ids.size() > kMaxPerCell) continue;
    for (uint64_t a : ids) {
      const Object& oa = objects_.at(a);
      for (int64_t dx = -1; dx <= 1; ++dx) {
        for (int64_t dy = -1; dy <= 1; ++dy) {
          auto g = grid.find({cell.first + dx, cell.second + dy});
          if (g == grid.end() || g->second.size() > kMaxPerCell) continue;
          for (uint64_t b : g->second) {
            if (b <= a) continue;
            const Object& ob = objects_.at(b);
            if (!compatible(oa.object_class, ob.object_class)) continue;
            const auto& ca = cameras[a];
            const auto& cb = cameras[b];
            bool disjoint = true;
            for (const auto& c : ca) disjoint &= !cb.count(c);
            if (!disjoint) continue;
            const double d2 = mahalanobis2(oa.p - ob.p, oa.P + ob.P) + (oa.v - ob.v).squaredNorm() / (oa.vv + ob.vv);
            if (d2 > config_.gate_chi2) continue;
            const int n = agree_.count({a, b}) ? agree_[{a, b}] + 1 : 1;
            agree[{a, b}] = n;
            if (n >= config_.merge_after) to_merge.emplace_back(a, b);
          }
        }
      }
    }
  }
  agree_ = std::move(agree);
  std::set<uint64_t> gone;
  for (auto [a, b] : to_merge) {
    if (gone.count(a) || gone.count(b)) continue;
    Object& oa = objects_.at(a);
    Object& ob = objects_.at(b);
    const bool a_keeps = keeps_id(oa, ob, now);
    gone.insert(a_keeps ? b : a);
    absorb(a_keeps ? oa : ob, a_keeps ? ob : oa, now);
  }
}

void Fusion::rotate_ids(UtcTime now) {
  if (config_.max_id_age <= Duration::zero()) return;
  std::vector<uint64_t> old;
  for (const auto& [id, o] : objects_) {
    if (now - o.id_since >= config_.max_id_age) old.push_back(id);
  }
  for (uint64_t id : old) {
    auto node = objects_.extract(id);
    Object& o = node.mapped();
    o.id = new_id();
    o.id_since = now;
    for (std::size_t m : o.members) locals_[m].object = o.id;
    node.key() = o.id;
    objects_.insert(std::move(node));
    ++stats_.ids_rotated;
  }
  if (!old.empty()) {
    for (auto it = agree_.begin(); it != agree_.end();) {
      const bool stale = std::find(old.begin(), old.end(), it->first.first) != old.end() ||
                         std::find(old.begin(), old.end(), it->first.second) != old.end();
      it = stale ? agree_.erase(it) : std::next(it);
    }
  }
}

void Fusion::accumulate_checks(UtcTime now) {
  const double lambda = check_t_ == UtcTime{} ? 1.0 : std::exp(-seconds(now - check_t_) / seconds(config_.check_horizon));
  check_t_ = now;
  if (check_h_.size() > 0) {
    check_h_ *= lambda;
    check_g_ *= lambda;
  }
  auto index_of = [&](const std::string& camera) {
    auto it = check_index_.find(camera);
    if (it != check_index_.end()) return it->second;
    const int i = static_cast<int>(check_cameras_.size());
    check_index_.emplace(camera, i);
    check_cameras_.push_back(camera);
    check_pairs_.push_back(0);
    const Eigen::Index n = 3 * static_cast<Eigen::Index>(check_cameras_.size());
    Eigen::MatrixXd h = Eigen::MatrixXd::Zero(n, n);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(n);
    if (check_h_.size() > 0) {
      h.topLeftCorner(n - 3, n - 3) = check_h_;
      g.head(n - 3) = check_g_;
    }
    check_h_ = std::move(h);
    check_g_ = std::move(g);
    return i;
  };
  for (const auto& [id, o] : objects_) {
    const std::vector<std::size_t>& fresh = o.used;  // live and agreeing
    for (std::size_t x = 0; x < fresh.size(); ++x) {
      for (std::size_t y = x + 1; y < fresh.size(); ++y) {
        const Local& li = locals_[fresh[x]];
        const Local& lj = locals_[fresh[y]];
        // Both at the update's time on their own (uncorrected) stamps.
        const double dti = seconds(now - li.t_raw), dtj = seconds(now - lj.t_raw);
        const Eigen::Vector2d r = (li.p + li.v * dti) - (lj.p + lj.v * dtj);
        const Eigen::Vector2d v = 0.5 * (li.v + lj.v);
        const Eigen::Matrix2d W = (li.P + lj.P + Eigen::Matrix2d::Identity() * (velocity_var(li) * dti * dti + velocity_var(lj) * dtj * dtj)).inverse();
        const int i = index_of(li.camera), j = index_of(lj.camera);
        // r = A x with x_i = (b_x, b_y, δ) of camera i: A = [I, −v | −I, +v].
        Eigen::Matrix<double, 2, 6> a;
        a << 1, 0, -v.x(), -1, 0, v.x(), 0, 1, -v.y(), 0, -1, v.y();
        const Eigen::Matrix<double, 6, 6> h = a.transpose() * W * a;
        const Eigen::Matrix<double, 6, 1> g = a.transpose() * W * r;
        const Eigen::Index base[2] = {3 * i, 3 * j};
        for (int p = 0; p < 2; ++p) {
          for (int q = 0; q < 2; ++q) check_h_.block<3, 3>(base[p], base[q]) += h.block<3, 3>(3 * p, 3 * q);
          check_g_.segment<3>(base[p]) += g.segment<3>(3 * p);
        }
        ++check_pairs_[static_cast<std::size_t>(i)];
        ++check_pairs_[static_cast<std::size_t>(j)];
      }
    }
  }
}

void Fusion::solve_checks() {
  const Eigen::Index n = check_h_.rows();
  if (n == 0) return;
  const Eigen::Index cams = n / 3;
  // Only differences between cameras are observable: each unknown's sum over the cameras is
  // held at 0 (a penalty as stiff as the data), and a weak prior keeps cameras without
  // co-observations at 0.
  Eigen::MatrixXd h = check_h_;
  const double stiff = std::max(1e-6, h.trace() / static_cast<double>(n));
  for (int k = 0; k < 3; ++k) {
    for (Eigen::Index a = 0; a < cams; ++a) {
      for (Eigen::Index b = 0; b < cams; ++b) h(3 * a + k, 3 * b + k) += stiff;
    }
  }
  h.diagonal().array() += 1e-4;
  Eigen::LDLT<Eigen::MatrixXd> ldlt(h);
  check_x_ = ldlt.solve(check_g_);
  const Eigen::MatrixXd cov = ldlt.solve(Eigen::MatrixXd::Identity(n, n));
  check_sd_ = cov.diagonal().cwiseMax(0).cwiseSqrt();
  // Centred on the median camera of those with enough co-observations: one faulty camera
  // among several then reads as that camera's fault rather than spread over all.
  for (int k = 0; k < 3; ++k) {
    std::vector<double> vals;
    for (Eigen::Index a = 0; a < cams; ++a) {
      if (check_pairs_[static_cast<std::size_t>(a)] >= static_cast<uint64_t>(config_.min_check_pairs)) vals.push_back(check_x_[3 * a + k]);
    }
    if (vals.empty()) continue;
    std::nth_element(vals.begin(), vals.begin() + static_cast<std::ptrdiff_t>(vals.size() / 2), vals.end());
    double median = vals[vals.size() / 2];
    if (vals.size() % 2 == 0) {
      const double lower = *std::max_element(vals.begin(), vals.begin() + static_cast<std::ptrdiff_t>(vals.size() / 2));
      median = 0.5 * (median + lower);
    }
    for (Eigen::Index a = 0; a < cams; ++a) check_x_[3 * a + k] -= median;
  }
}

std::vector<CameraCheck> Fusion::camera_checks() const {
  std::vector<CameraCheck> out;
  for (std::size_t i = 0; i < check_cameras_.size(); ++i) {
    CameraCheck c;
    c.camera_id = check_cameras_[i];
    c.pairs = check_pairs_[i];
    const auto k = static_cast<Eigen::Index>(3 * i);
    if (k + 2 < check_x_.size()) {
      c.estimated = c.pairs >= static_cast<uint64_t>(config_.min_check_pairs);
      c.clock_offset_ms = check_x_[k + 2] * 1000.0;
      c.clock_offset_sd_ms = check_sd_[k + 2] * 1000.0;
      c.bias_m = check_x_.segment<2>(k);
      c.bias_sd_m = std::sqrt(0.5 * (check_sd_[k] * check_sd_[k] + check_sd_[k + 1] * check_sd_[k + 1]));
      c.offset_flagged = c.estimated && std::fabs(c.clock_offset_ms) > config_.offset_flag_ms;
      c.bias_flagged = c.estimated && c.bias_m.norm() > config_.bias_flag_m;
    }
    out.push_back(std::move(c));
  }
  std::sort(out.begin(), out.end(), [](const CameraCheck& a, const CameraCheck& b) { return a.camera_id < b.camera_id; });
  return out;
}

void Fusion::update(UtcTime now) {
  if (coverage_index_stale_) index_coverage();
  // Ended tracks leave; indices are rebuilt.
  {
    std::vector<Local> kept;
    kept.reserve(locals_.size());
    for (auto& l : locals_) {
      if (now - l.heard <= config_.local_ttl) kept.push_back(std::move(l));
    }
    locals_ = std::move(kept);
    index_.clear();
    for (auto& [id, o] : objects_) o.members.clear();
    for (std::size_t i = 0; i < locals_.size(); ++i) {
      index_.emplace(LocalKey{locals_[i].camera, locals_[i].track}, i);
      if (locals_[i].object == 0) continue;
      auto it = objects_.find(locals_[i].object);
      if (it == objects_.end()) {
        locals_[i].object = 0;
      } else {
        it->second.members.push_back(i);
      }
    }
  }
  associate(now);
  merge(now);
  rotate_ids(now);
  accumulate_checks(now);
  if (now - check_solved_ >= std::chrono::seconds(1)) {
    solve_checks();
    check_solved_ = now;
  }

  // Of two objects that agree (a merge pending), the one a merge would drop is not shown: most
  // are one person that two cameras' tracks have not yet been joined on.
  std::set<uint64_t> pending;
  for (const auto& [pair, n] : agree_) {
    auto a = objects_.find(pair.first), b = objects_.find(pair.second);
    if (a == objects_.end() || b == objects_.end()) continue;
    pending.insert(keeps_id(a->second, b->second, now) ? b->first : a->first);
  }
  // Every object's estimate at this update, and where those with a current track are.
  std::map<std::pair<int64_t, int64_t>, std::vector<uint64_t>> shown_grid;
  for (auto& [id, o] : objects_) {
    estimate(o, now);
    if (!o.used.empty()) shown_grid[cell_of(o.p)].push_back(id);
  }
  output_.clear();
  const double dt_s = last_update_.ms() > 0 ? std::clamp(std::chrono::duration<double>(now - last_update_).count(), 0.0, 10.0) : 0.0;
  const double keep = std::exp(-dt_s / std::max(1.0, std::chrono::duration<double>(config_.check_horizon).count()));
  for (auto& [camera, k] : coverage_checks_) {
    k.expected *= keep;
    k.seen *= keep;
  }
  for (auto it = objects_.begin(); it != objects_.end();) {
    Object& o = it->second;
    const std::vector<std::size_t>& live = o.used;  // its live tracks that agree
    if (live.empty()) {
      if (now - o.t_seen > config_.object_ttl) {
        for (std::size_t m : o.members) locals_[m].object = 0;
        it = objects_.erase(it);
        ++stats_.died;
      } else {
        ++it;
      }
      continue;
    }
    bool several = false;
    for (std::size_t m : live) several |= locals_[m].camera != locals_[live.front()].camera;
    if ((!several && !confirmed_single(o, locals_[live.front()].camera, now)) || (several && !confirmed_beside(o, shown_grid, now)) ||
        pending.count(o.id)) {
      ++it;
      continue;
    }
    FusedObject f;
    f.id = o.id;
    f.position = o.p;
    f.covariance = o.P;
    f.velocity = o.v;
    f.t = now;
    f.t_first = o.t_first;
    std::array<double, kObjectClassCount> votes{};
    std::size_t best = live.front();
    for (std::size_t m : live) {
      const Local& l = locals_[m];
      votes[static_cast<std::size_t>(l.last.object_class)] += std::max(l.last.confidence, 0.01);
      if (l.P.trace() < locals_[best].P.trace()) best = m;
      f.cameras.push_back(l.camera);
      f.confidence = std::max(f.confidence, l.last.confidence);
    }
    votes[0] *= 0.5;  // a class seen beats none
    f.object_class = static_cast<ObjectClass>(std::max_element(votes.begin(), votes.end()) - votes.begin());
    o.object_class = f.object_class;
    std::sort(f.cameras.begin(), f.cameras.end());
    f.cameras.erase(std::unique(f.cameras.begin(), f.cameras.end()), f.cameras.end());
    o.last_cameras = f.cameras;
    const ObjectState& b = locals_[best].last;
    f.z = b.position_in_site_m.z;
    f.length_m = b.length_m;
    f.width_m = b.width_m;
    f.height_m = b.height_m;
    f.segment_id = b.segment_id;
    f.heading_deg = f.velocity.norm() > 0.2 ? std::fmod(std::atan2(f.velocity.x(), f.velocity.y()) * 180.0 / M_PI + 360.0, 360.0) : b.heading_deg;
    expected_cameras(f.position, f.cameras_expected);
    for (const std::string& c : f.cameras_expected) {
      // Only what another camera vouches for: an object only this camera sees says nothing of
      // what it misses.
      const bool seen = std::binary_search(f.cameras.begin(), f.cameras.end(), c);
      if (f.cameras.size() < (seen ? 2u : 1u)) continue;
      CoverageCheck& k = coverage_checks_[c];
      k.expected += dt_s;
      k.seen += seen ? dt_s : 0.0;
    }
    output_.push_back(std::move(f));
    ++it;
  }
  last_update_ = now;
}

}  // namespace livemap::hub::fusion
