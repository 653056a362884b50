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
  l.last = s;
  l.p = p;
  l.v = {s.velocity_in_site_mps.x, s.velocity_in_site_mps.y};
  l.P = P;
  l.t_raw = s.t_capture;
  l.heard = now;
  return true;
}

void Fusion::set_coverage(const std::string& camera, std::vector<Eigen::Vector2d> ring) {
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

void Fusion::expected_cameras(const Eigen::Vector2d& p, std::vector<std::string>& out) const {
  out.clear();
  for (const auto& [camera, c] : coverage_) {
    if (p.x() < c.lo.x() || p.x() > c.hi.x() || p.y() < c.lo.y() || p.y() > c.hi.y()) continue;
    if (geo::signed_distance_to_ring(p, c.ring) <= -config_.coverage_inner_m) out.push_back(camera);
  }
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

void Fusion::predict(const Local& l, UtcTime t, Eigen::Vector2d& p, Eigen::Matrix2d& P) const {
  const double dt = seconds(t - corrected(l));
  p = l.p + l.v * dt;
  const double sv = config_.velocity_sd_mps * dt, sa = 0.5 * config_.process_accel_mps2 * dt * dt;
  P = l.P + Eigen::Matrix2d::Identity() * (sv * sv + sa * sa);
}

bool Fusion::combine(const std::vector<std::size_t>& members, UtcTime t, Eigen::Vector2d& p, Eigen::Matrix2d& P, Eigen::Vector2d& v,
                     std::optional<std::size_t> skip) const {
  double inv_trace_sum = 0;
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
  }
  if (predicted.empty()) return false;
  Eigen::Matrix2d info = Eigen::Matrix2d::Zero();
  Eigen::Vector2d info_p = Eigen::Vector2d::Zero();
  v.setZero();
  for (std::size_t k = 0; k < predicted.size(); ++k) {
    const auto& [pm, Pm] = predicted[k];
    const double w = (1.0 / Pm.trace()) / inv_trace_sum;
    const Eigen::Matrix2d inv = Pm.inverse();
    info += w * inv;
    info_p += w * inv * pm;
    v += w * locals_[used[k]].v;
  }
  P = info.inverse();
  p = P * info_p;
  return true;
}

void Fusion::estimate(Object& o, UtcTime now) {
  std::vector<std::size_t> live;
  for (std::size_t m : o.members) {
    if (now - locals_[m].heard <= config_.stale_after) live.push_back(m);
  }
  if (!live.empty() && combine(live, now, o.p, o.P, o.v)) {
    o.t = now;
    o.t_seen = now;
    return;
  }
  // Coasting on its velocity until a camera takes it up again.
  const double dt = seconds(now - o.t);
  o.p += o.v * dt;
  const double sv = config_.velocity_sd_mps * dt, sa = 0.5 * config_.process_accel_mps2 * dt * dt;
  o.P += Eigen::Matrix2d::Identity() * (sv * sv + sa * sa);
  o.t = now;
}

void Fusion::release_disagreeing(UtcTime now) {
  for (auto& [id, o] : objects_) {
    if (o.members.size() < 2) continue;
    std::vector<std::size_t> released;
    for (std::size_t m : o.members) {
      Local& l = locals_[m];
      if (now - l.heard > config_.stale_after) continue;
      Eigen::Vector2d po, vo;
      Eigen::Matrix2d Po;
      const UtcTime t = corrected(l);
      if (!combine(o.members, t, po, Po, vo, m)) continue;
      const double d2 = mahalanobis2(l.p - po, l.P + Po);
      l.disagree = d2 > config_.position_gate_chi2 ? l.disagree + 1 : 0;
      if (l.disagree >= config_.unbind_after) released.push_back(m);
    }
    for (std::size_t m : released) {
      locals_[m].object = 0;
      locals_[m].disagree = 0;
      ++stats_.released;
      o.members.erase(std::find(o.members.begin(), o.members.end(), m));
    }
  }
}

void Fusion::associate(UtcTime now) {
  std::map<std::pair<int64_t, int64_t>, std::vector<uint64_t>> grid;
  for (auto& [id, o] : objects_) {
    estimate(o, now);
    grid[cell_of(o.p)].push_back(id);
  }
  std::map<std::string, std::vector<std::size_t>> unbound;  // camera → live unbound tracks
  for (std::size_t i = 0; i < locals_.size(); ++i) {
    const Local& l = locals_[i];
    if (l.object == 0 && now - l.heard <= config_.stale_after) unbound[l.camera].push_back(i);
  }
  const double sv2 = config_.velocity_sd_mps * config_.velocity_sd_mps;
  for (auto& [camera, rows] : unbound) {
    // Candidate objects near any of the camera's tracks, without a live track of this camera.
    std::vector<uint64_t> cols;
    std::set<uint64_t> seen;
    std::vector<Eigen::Vector2d> rp(rows.size());
    std::vector<Eigen::Matrix2d> rP(rows.size());
    for (std::size_t r = 0; r < rows.size(); ++r) {
      predict(locals_[rows[r]], now, rp[r], rP[r]);
      const auto [cx, cy] = cell_of(rp[r]);
      for (int64_t dx = -1; dx <= 1; ++dx) {
        for (int64_t dy = -1; dy <= 1; ++dy) {
          auto g = grid.find({cx + dx, cy + dy});
          if (g == grid.end() || g->second.size() > kMaxPerCell) continue;
          for (uint64_t id : g->second) {
            if (!seen.insert(id).second) continue;
            const Object& o = objects_.at(id);
            // Its place for this camera is free when the camera's track there is quiet, or
            // disagrees with the other cameras (a track that swapped people gives way).
            bool has_camera = false;
            for (std::size_t m : o.members) {
              const Local& lm = locals_[m];
              has_camera |= lm.camera == camera && now - lm.heard <= config_.stale_after && lm.disagree == 0;
            }
            if (!has_camera) cols.push_back(id);
          }
        }
      }
    }
    Eigen::MatrixXd cost = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(cols.size()),
                                                     std::numeric_limits<double>::infinity());
    for (std::size_t r = 0; r < rows.size(); ++r) {
      const Local& l = locals_[rows[r]];
      for (std::size_t c = 0; c < cols.size(); ++c) {
        const Object& o = objects_.at(cols[c]);
        if (!compatible(l.last.object_class, o.object_class)) continue;
        const Eigen::Matrix2d S = rP[r] + o.P;
        const double d2 = mahalanobis2(rp[r] - o.p, S) + (l.v - o.v).squaredNorm() / (2 * sv2);
        if (d2 > config_.gate_chi2) continue;
        cost(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = d2 + std::log(S.determinant());
      }
    }
    std::vector<char> matched(rows.size(), 0);
    for (const auto& [r, c] : track::solve_assignment(cost)) {
      Local& l = locals_[rows[static_cast<std::size_t>(r)]];
      Object& o = objects_.at(cols[static_cast<std::size_t>(c)]);
      matched[static_cast<std::size_t>(r)] = 1;
      // A stale track of this camera gives its place up.
      bool others_live = false;
      for (auto m = o.members.begin(); m != o.members.end();) {
        if (locals_[*m].camera == camera) {
          locals_[*m].object = 0;
          m = o.members.erase(m);
        } else {
          others_live |= now - locals_[*m].heard <= config_.stale_after;
          ++m;
        }
      }
      // Taken over from another camera that no longer sees it.
      if (!others_live && std::find(o.last_cameras.begin(), o.last_cameras.end(), camera) == o.last_cameras.end()) ++stats_.handovers;
      l.object = o.id;
      l.disagree = 0;
      o.members.push_back(rows[static_cast<std::size_t>(r)]);
      estimate(o, now);
    }
    for (std::size_t r = 0; r < rows.size(); ++r) {
      if (matched[r]) continue;
      Local& l = locals_[rows[r]];
      Object o;
      o.id = new_id();
      o.members = {rows[r]};
      o.t = o.t_first = o.t_seen = o.id_since = now;
      o.object_class = l.last.object_class;
      l.object = o.id;
      estimate(o, now);
      grid[cell_of(o.p)].push_back(o.id);
      objects_.emplace(o.id, std::move(o));
      ++stats_.born;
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
      if (now - locals_[m].heard <= config_.stale_after) cameras[id].insert(locals_[m].camera);
    }
  }
  const double sv2 = config_.velocity_sd_mps * config_.velocity_sd_mps;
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
            const double d2 = mahalanobis2(oa.p - ob.p, oa.P + ob.P) + (oa.v - ob.v).squaredNorm() / (2 * sv2);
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
    Object& keep = oa.t_first <= ob.t_first ? oa : ob;
    Object& drop = oa.t_first <= ob.t_first ? ob : oa;
    for (std::size_t m : drop.members) {
      locals_[m].object = keep.id;
      locals_[m].disagree = 0;
      keep.members.push_back(m);
    }
    gone.insert(drop.id);
    agree_.erase({a, b});
    objects_.erase(drop.id);
    estimate(keep, now);
    ++stats_.merged;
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
    std::vector<std::size_t> fresh;
    for (std::size_t m : o.members) {
      if (now - locals_[m].heard <= config_.stale_after) fresh.push_back(m);
    }
    for (std::size_t x = 0; x < fresh.size(); ++x) {
      for (std::size_t y = x + 1; y < fresh.size(); ++y) {
        const Local& li = locals_[fresh[x]];
        const Local& lj = locals_[fresh[y]];
        // Both at the update's time on their own (uncorrected) stamps.
        const double dti = seconds(now - li.t_raw), dtj = seconds(now - lj.t_raw);
        const Eigen::Vector2d r = (li.p + li.v * dti) - (lj.p + lj.v * dtj);
        const Eigen::Vector2d v = 0.5 * (li.v + lj.v);
        const double svi = config_.velocity_sd_mps * dti, svj = config_.velocity_sd_mps * dtj;
        const Eigen::Matrix2d W = (li.P + lj.P + Eigen::Matrix2d::Identity() * (svi * svi + svj * svj)).inverse();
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
  release_disagreeing(now);
  associate(now);
  merge(now);
  rotate_ids(now);
  accumulate_checks(now);
  if (now - check_solved_ >= std::chrono::seconds(1)) {
    solve_checks();
    check_solved_ = now;
  }

  // The younger of two objects that agree (a merge pending) is not shown: most are one
  // person that two cameras' tracks have not yet been joined on.
  std::set<uint64_t> pending;
  for (const auto& [pair, n] : agree_) {
    auto a = objects_.find(pair.first), b = objects_.find(pair.second);
    if (a == objects_.end() || b == objects_.end()) continue;
    pending.insert(a->second.t_first <= b->second.t_first ? b->first : a->first);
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
    estimate(o, now);
    std::vector<std::size_t> live;
    for (std::size_t m : o.members) {
      if (now - locals_[m].heard <= config_.stale_after) live.push_back(m);
    }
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
    if ((!several && now - o.t_first < config_.confirm_single) || pending.count(o.id)) {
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
