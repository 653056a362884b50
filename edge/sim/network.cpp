#include "edge/sim/network.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include <fmt/format.h>

namespace livemap::sim {
namespace {

constexpr double kA = 1.4, kB = 2.0, kT = 1.2, kS0 = 2.0;
constexpr double kLaneWidth = 3.0;
constexpr std::size_t kHistorySeconds = 900;
constexpr double kGiveUpS = 120;

double idm(double v, double v0, double gap, double dv) {
  const double s_star = kS0 + std::max(0.0, v * kT + v * dv / (2 * std::sqrt(kA * kB)));
  return kA * (1 - std::pow(v / std::max(v0, 0.1), 4) - std::pow(s_star / std::max(gap, 0.1), 2));
}

double turn_angle(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return std::fabs(std::atan2(a.x() * b.y() - a.y() * b.x(), a.dot(b)));
}

}  // namespace

double SegmentTruth::speed_mps() const { return time_spent_s > 0 ? distance_m / time_spent_s : std::nan(""); }

Eigen::Vector2d Network::Segment::point(double s) const {
  // Past either end the line runs on straight: a vehicle across a junction is drawn across it.
  if (s < 0) return line.front() + direction(0) * s;
  if (s > length) return line.back() + direction(length) * (s - length);
  auto it = std::upper_bound(at.begin(), at.end(), s);
  std::size_t i = it == at.begin() ? 0 : static_cast<std::size_t>(it - at.begin()) - 1;
  i = std::min(i, line.size() - 2);
  const double span = at[i + 1] - at[i];
  const double f = span > 0 ? (s - at[i]) / span : 0;
  return line[i] + (line[i + 1] - line[i]) * f;
}

Eigen::Vector2d Network::Segment::direction(double s) const {
  s = std::clamp(s, 0.0, length);
  auto it = std::upper_bound(at.begin(), at.end(), s);
  std::size_t i = it == at.begin() ? 0 : static_cast<std::size_t>(it - at.begin()) - 1;
  i = std::min(i, line.size() - 2);
  const Eigen::Vector2d d = line[i + 1] - line[i];
  return d.norm() > 0 ? Eigen::Vector2d(d.normalized()) : Eigen::Vector2d(1, 0);
}

Result<Network> Network::create(const hub::RoadGraph& graph, const std::function<Result<Eigen::Vector2d>(const hub::LonLat&)>& to_site,
                                const geo::Dsm* ground, NetworkOptions options) {
  if (graph.empty()) return make_error(ErrorCode::kInvalidArgument, "the road graph has no segments");
  if (!(options.step_s > 0 && options.step_s <= 1)) return make_error(ErrorCode::kInvalidArgument, "step_s must be in (0, 1] s");
  Network n;
  n.options_ = options;
  n.ground_ = ground;
  n.rng_.seed(options.seed);
  std::map<std::string, int> node_index;
  auto node_of = [&](const std::string& id) {
    auto [it, fresh] = node_index.try_emplace(id, static_cast<int>(n.nodes_.size()));
    if (fresh) n.nodes_.emplace_back();
    return it->second;
  };
  for (const auto& rs : graph.segments()) {
    Segment s;
    s.id = rs.id;
    for (const auto& ll : rs.geometry) {
      auto p = to_site(ll);
      if (!p) return std::move(p).error().with_context("segment " + rs.id);
      if (!s.line.empty() && (*p - s.line.back()).norm() < 1e-3) continue;
      s.line.push_back(*p);
    }
    if (s.line.size() < 2) return make_error(ErrorCode::kInvalidArgument, "segment " + rs.id + ": its geometry has no length");
    s.at.push_back(0);
    for (std::size_t i = 1; i < s.line.size(); ++i) s.at.push_back(s.at.back() + (s.line[i] - s.line[i - 1]).norm());
    s.length = s.at.back();
    s.lanes = std::clamp(rs.lanes, 1, 4);
    s.from = node_of(rs.from_node);
    s.to = node_of(rs.to_node);
    s.road = rs.mode == hub::SegmentMode::kRoad || rs.mode == hub::SegmentMode::kMixed;
    n.segments_.push_back(std::move(s));
  }
  std::uniform_real_distribution<double> u01(0, 1);
  std::normal_distribution<double> n01(0, 1);
  for (std::size_t i = 0; i < n.segments_.size(); ++i) {
    auto& s = n.segments_[i];
    n.nodes_[s.from].out.push_back(static_cast<int>(i));
    for (std::size_t j = 0; j < n.segments_.size(); ++j) {
      const auto& o = n.segments_[j];
      if (j != i && o.from == s.to && o.to == s.from && s.reverse < 0) s.reverse = static_cast<int>(j);
    }
    // Wider streets (more lanes) drive faster.
    const double lo = s.lanes >= 2 ? 0.75 : 0.55;
    s.limit_mps = options.speed_limit_mps * (lo + (1 - lo) * u01(n.rng_));
  }
  std::vector<bool> has_in(n.nodes_.size(), false);
  for (const auto& s : n.segments_) has_in[s.to] = true;
  for (std::size_t k = 0; k < n.nodes_.size(); ++k) {
    auto& node = n.nodes_[k];
    bool road_out = false;
    for (int o : node.out) road_out |= n.segments_[o].road;
    node.source = !has_in[k] && road_out;
    if (node.source) {
      node.rate_per_s = options.entry_flow_vph / 3600.0 * std::exp(options.entry_flow_spread * n01(n.rng_) - 0.5 * options.entry_flow_spread * options.entry_flow_spread);
      node.next_arrival = node.rate_per_s > 0 ? std::exponential_distribution<double>(node.rate_per_s)(n.rng_) : 1e300;
    }
  }
  n.lane_base_.resize(n.segments_.size());
  int lanes = 0;
  double cum = 0;
  for (std::size_t i = 0; i < n.segments_.size(); ++i) {
    n.lane_base_[i] = lanes;
    lanes += n.segments_[i].lanes;
    cum += n.segments_[i].road ? n.segments_[i].length : 0;
    n.road_length_cdf_.push_back(cum);
  }
  n.lanes_.resize(static_cast<std::size_t>(lanes));
  if (cum <= 0) return make_error(ErrorCode::kInvalidArgument, "the road graph has no segment vehicles may use (mode road or mixed)");
  n.next_interior_ = options.interior_trips_vph > 0 ? std::exponential_distribution<double>(options.interior_trips_vph / 3600.0)(n.rng_) : 1e300;
  const std::size_t count = n.segments_.size();
  n.totals_ = {std::vector<double>(count, 0), std::vector<double>(count, 0), std::vector<uint32_t>(count, 0)};
  n.history_.push_back(n.totals_);
  // Pedestrians on every segment, by length.
  double all = 0;
  for (const auto& s : n.segments_) all += s.length;
  for (int k = 0; k < options.pedestrians; ++k) {
    const double at = u01(n.rng_) * all;
    double acc = 0;
    for (std::size_t i = 0; i < count; ++i) {
      acc += n.segments_[i].length;
      if (acc >= at || i + 1 == count) {
        Pedestrian p;
        p.id = n.next_id_++;
        p.seg = static_cast<int>(i);
        p.s = u01(n.rng_) * n.segments_[i].length;
        p.v = 1.1 + 0.5 * u01(n.rng_);
        p.height = std::clamp(1.72 + 0.08 * n01(n.rng_), 1.5, 1.95);
        n.pedestrians_.push_back(p);
        break;
      }
    }
  }
  return n;
}

void Network::release(int node) {
  Node& n = nodes_[node];
  if (n.holders > 0 && --n.holders == 0) n.holders_from = -1;
}

double Network::ground_z(const Eigen::Vector2d& p) const {
  if (!ground_) return 0;
  const double z = ground_->elevation(p.x(), p.y());
  return std::isfinite(z) ? z : 0;
}

Network::Vehicle Network::make_vehicle() {
  std::uniform_real_distribution<double> u01(0, 1);
  std::normal_distribution<double> n01(0, 1);
  Vehicle v;
  v.id = next_id_++;
  const double kind = u01(rng_);
  if (kind < 0.08) {  // vans and small lorries
    v.object_class = ObjectClass::kTruck;
    v.len = 6.0 + 2.0 * u01(rng_);
    v.width = 2.2;
    v.height = 2.6 + 0.6 * u01(rng_);
  } else if (kind < 0.14) {
    v.object_class = ObjectClass::kMotorcycle;
    v.len = 2.1;
    v.width = 0.8;
    v.height = 1.4;
  } else {
    v.len = 4.2 + 0.7 * u01(rng_);
    v.width = 1.8;
    v.height = 1.45 + 0.1 * u01(rng_);
  }
  v.v_factor = std::clamp(1 + 0.08 * n01(rng_), 0.8, 1.2);
  return v;
}

void Network::route(Vehicle& v) {
  v.next = -1;
  v.end_at = -1;
  if (v.ends_after) {
    v.ends_after = false;
    v.end_at = std::uniform_real_distribution<double>(0.2, 0.8)(rng_) * segments_[v.seg].length;
    return;
  }
  const Segment& here = segments_[v.seg];
  std::vector<int> options;
  std::vector<double> weights;
  const Eigen::Vector2d d_in = here.direction(here.length);
  for (int o : nodes_[here.to].out) {
    if (!segments_[o].road || o == here.reverse) continue;
    options.push_back(o);
    const double angle = turn_angle(d_in, segments_[o].direction(0));
    weights.push_back((angle < 30 * M_PI / 180 ? options_.straight_weight : 1.0) * segments_[o].lanes);
  }
  if (options.empty() && here.reverse >= 0 && nodes_[here.to].out.size() == 1) {  // a dead end: turn
    options.push_back(here.reverse);
    weights.push_back(1);
  }
  if (options.empty()) return;  // a sink: leaves at the end
  std::discrete_distribution<int> pick(weights.begin(), weights.end());
  v.next = options[static_cast<std::size_t>(pick(rng_))];
  v.next_lane = std::min(v.lane, segments_[v.next].lanes - 1);
  v.ends_after = std::uniform_real_distribution<double>(0, 1)(rng_) < options_.trip_end_share;
}

void Network::index_lanes() {
  for (auto& l : lanes_) l.clear();
  for (std::size_t i = 0; i < vehicles_.size(); ++i) {
    const auto& v = vehicles_[i];
    lanes_[static_cast<std::size_t>(lane_base_[v.seg] + v.lane)].push_back(static_cast<int>(i));
  }
  for (auto& l : lanes_) {
    std::sort(l.begin(), l.end(), [&](int a, int b) {
      if (vehicles_[a].s != vehicles_[b].s) return vehicles_[a].s > vehicles_[b].s;
      return vehicles_[a].id < vehicles_[b].id;
    });
  }
}

bool Network::room_at_entry(int seg, int lane, double need_m) const {
  const auto& l = lane_of(seg, lane);
  if (l.empty()) return true;
  const auto& last = vehicles_[l.back()];
  return last.s - last.len > need_m;
}

int Network::roomiest_lane(int seg) const {
  int best = 0;
  double room = -1e300;
  for (int k = 0; k < segments_[seg].lanes; ++k) {
    const auto& l = lane_of(seg, k);
    const double r = l.empty() ? 1e9 : vehicles_[l.back()].s - vehicles_[l.back()].len;
    if (r > room) room = r, best = k;
  }
  return best;
}

void Network::spawn_entries() {
  for (auto& node : nodes_) {
    if (!node.source) continue;
    while (node.next_arrival <= t_) {
      ++node.waiting;
      node.next_arrival += std::exponential_distribution<double>(node.rate_per_s)(rng_);
    }
    if (node.waiting == 0) continue;
    std::vector<int> roads;
    for (int o : node.out) {
      if (segments_[o].road) roads.push_back(o);
    }
    const int seg = roads[std::uniform_int_distribution<std::size_t>(0, roads.size() - 1)(rng_)];
    const int lane = roomiest_lane(seg);
    Vehicle v = make_vehicle();
    if (!room_at_entry(seg, lane, kS0 + 2 * v.len)) {
      --next_id_;  // not entered: the id is taken again next time
      continue;
    }
    v.seg = seg;
    v.lane = lane;
    v.s = v.len;  // the whole body in the map
    const auto& l = lane_of(seg, lane);
    v.v = desired_speed(v);
    if (!l.empty()) v.v = std::min(v.v, vehicles_[l.back()].v + 2);
    route(v);
    --node.waiting;
    ++entered_;
    vehicles_.push_back(v);
    index_lanes();
  }
}

void Network::spawn_interior() {
  std::uniform_real_distribution<double> u01(0, 1);
  while (next_interior_ <= t_) {
    next_interior_ += std::exponential_distribution<double>(options_.interior_trips_vph / 3600.0)(rng_);
    const double at = u01(rng_) * road_length_cdf_.back();
    const int seg = static_cast<int>(std::lower_bound(road_length_cdf_.begin(), road_length_cdf_.end(), at) - road_length_cdf_.begin());
    if (!segments_[seg].road) continue;
    const int lane = std::uniform_int_distribution<int>(0, segments_[seg].lanes - 1)(rng_);
    Vehicle v = make_vehicle();
    v.seg = seg;
    v.lane = lane;
    v.s = u01(rng_) * segments_[seg].length;
    // Pulls out where there is room: 12 m clear ahead and behind.
    bool clear = true;
    for (int i : lane_of(seg, lane)) {
      const double d = vehicles_[i].s - v.s;
      if (d > -(12 + vehicles_[i].len) && d < 12 + v.len) clear = false;
    }
    if (!clear || v.s < 15 || v.s > segments_[seg].length - 15) {
      --next_id_;
      continue;
    }
    v.v = 0.3 * desired_speed(v);
    route(v);
    ++entered_;
    vehicles_.push_back(v);
    index_lanes();
  }
}

void Network::advance_to(double t) {
  while (t_ + 1e-9 < t) step();
}

void Network::step() {
  const double dt = options_.step_s;
  index_lanes();  // the last step moved and removed vehicles
  spawn_entries();
  spawn_interior();
  index_lanes();
  // Junctions: release, then grant to who asked longest among the front vehicles that can go.
  for (auto& v : vehicles_) {
    if (v.holds && segments_[v.seg].from == v.held_node && v.s > v.len + 1) {
      release(v.held_node);
      v.holds = false;
      v.held_node = -1;
    }
  }
  std::vector<double> accel(vehicles_.size(), 0);
  std::map<int, std::vector<int>> asking;  // node → vehicle indices
  for (std::size_t seg = 0; seg < segments_.size(); ++seg) {
    const Segment& S = segments_[seg];
    for (int lane = 0; lane < S.lanes; ++lane) {
      const auto& l = lane_of(static_cast<int>(seg), lane);
      for (std::size_t k = 0; k < l.size(); ++k) {
        Vehicle& v = vehicles_[l[k]];
        const double v0 = desired_speed(v);
        double gap = 1e9, dv = 0;
        if (k > 0) {
          const Vehicle& lead = vehicles_[l[k - 1]];
          gap = lead.s - lead.len - v.s;
          dv = v.v - lead.v;
        } else if (v.end_at < 0 && v.next >= 0) {
          const double to_end = S.length - v.s;
          const bool holds_here = v.holds && v.held_node == S.to;
          if (holds_here) {
            const auto& nl = lane_of(v.next, v.next_lane);
            if (!nl.empty()) {
              const Vehicle& lead = vehicles_[nl.back()];
              gap = to_end + lead.s - lead.len;
              dv = v.v - lead.v;
            }
          } else {
            // The stop line is the leader until the junction is given.
            gap = to_end - 1.0;
            dv = v.v;
            if (to_end < v.v * v.v / (2 * kB) + 10) {
              if (v.asked_since < 0) v.asked_since = t_;
              asking[S.to].push_back(l[k]);
            }
          }
        }
        accel[static_cast<std::size_t>(l[k])] = idm(v.v, v0, gap, dv);
      }
    }
  }
  for (auto& [node, who] : asking) {
    std::sort(who.begin(), who.end(), [&](int a, int b) {
      if (vehicles_[a].asked_since != vehicles_[b].asked_since) return vehicles_[a].asked_since < vehicles_[b].asked_since;
      return vehicles_[a].id < vehicles_[b].id;
    });
    for (int i : who) {
      Vehicle& v = vehicles_[i];
      Node& N = nodes_[node];
      // Crossing traffic on it, or a platoon that has had its turn (6 s, as a short green).
      if (N.holders > 0 && (N.holders_from != v.seg || t_ - N.group_since > 6)) continue;
      if (!room_at_entry(v.next, v.next_lane, kS0 + v.len)) continue;
      if (v.holds) release(v.held_node);  // still on the junction behind a short segment
      if (N.holders == 0) N.holders_from = v.seg, N.group_since = t_;
      ++N.holders;
      v.holds = true;
      v.held_node = node;
      v.asked_since = -1;
    }
  }
  // Move, and keep the truth.
  std::vector<Vehicle> kept;
  kept.reserve(vehicles_.size());
  for (std::size_t i = 0; i < vehicles_.size(); ++i) {
    Vehicle v = vehicles_[i];
    const double v_new = std::max(0.0, v.v + std::max(accel[i], -9.0) * dt);
    double ds = 0.5 * (v.v + v_new) * dt;
    v.v = v_new;
    const double s_old = v.s;
    v.s += ds;
    const Segment& S = segments_[v.seg];
    if (v.s >= S.length && v.next >= 0 && v.end_at < 0 && !(v.holds && v.held_node == S.to)) {
      // Close behind a leader that just crossed, it reached the stop line in this step without
      // the junction: it stops there and asks for it.
      v.s = std::max(s_old, S.length - 0.01);
      v.v = 0;
      ds = v.s - s_old;
    }
    const double on_here = std::min(v.s, S.length) - s_old;
    // Standing still, the whole step is spent where it stands.
    totals_.time_s[v.seg] += ds > 1e-12 ? dt * std::clamp(on_here / ds, 0.0, 1.0) : dt;
    totals_.distance_m[v.seg] += std::max(0.0, on_here);
    if (s_old < S.length / 2 && v.s >= S.length / 2) ++totals_.passed[v.seg];
    if (v.asked_since >= 0 && t_ - v.asked_since > kGiveUpS) {
      // Gridlock: queues around a block each waiting for the next. As SUMO's time-to-teleport
      // does, a vehicle that waited this long for a junction leaves the network.
      ++left_;
      ++gave_up_;
      if (v.holds) release(v.held_node);
      continue;
    }
    if (v.end_at >= 0 && v.s >= v.end_at) {
      ++left_;
      if (v.holds) release(v.held_node);
      continue;  // parked: the trip ends here
    }
    if (v.s >= S.length) {
      if (v.next < 0) {
        ++left_;
        if (v.holds) release(v.held_node);
        continue;  // left the network
      }
      const double rest = v.s - S.length;
      if (const auto& nl = lane_of(v.next, v.next_lane); !nl.empty()) {
        // A hard guard behind IDM's bounded braking: never onto the back of the one ahead.
        const Vehicle& lead = vehicles_[nl.back()];
        if (lead.seg == v.next && lead.s - lead.len < rest + 0.5) {
          v.s = S.length - 0.01;
          v.v = std::min(v.v, lead.v);
          kept.push_back(v);
          continue;
        }
      }
      const double rest_time = ds > 0 ? dt * rest / ds : 0;
      v.s = rest;
      v.seg = v.next;
      v.lane = v.next_lane;
      totals_.time_s[v.seg] += rest_time;
      totals_.distance_m[v.seg] += rest;
      route(v);
    }
    kept.push_back(v);
  }
  vehicles_.swap(kept);
  // Pedestrians.
  std::uniform_real_distribution<double> u01(0, 1);
  for (auto& p : pedestrians_) {
    p.s += p.v * dt;
    while (p.s >= segments_[p.seg].length) {
      p.s -= segments_[p.seg].length;
      const auto& out = nodes_[segments_[p.seg].to].out;
      if (out.empty()) {
        // A sink: walk back along the reverse segment when there is one, or start over.
        p.seg = segments_[p.seg].reverse >= 0 ? segments_[p.seg].reverse : p.seg;
        p.s = 0;
        break;
      }
      p.seg = out[std::uniform_int_distribution<std::size_t>(0, out.size() - 1)(rng_)];
    }
  }
  t_ += dt;
  if (t_ + 1e-9 >= next_snapshot_) {
    history_.push_back(totals_);
    if (history_.size() > kHistorySeconds + 1) history_.pop_front();
    next_snapshot_ += 1;
  }
}

std::vector<SegmentTruth> Network::truth(double window_s) const {
  const std::size_t back = std::min(history_.size() - 1, static_cast<std::size_t>(std::max(1.0, std::round(window_s))));
  const Totals& now = history_.back();
  const Totals& then = history_[history_.size() - 1 - back];
  std::vector<SegmentTruth> out;
  for (std::size_t i = 0; i < segments_.size(); ++i) {
    SegmentTruth s;
    s.id = segments_[i].id;
    s.length_m = segments_[i].length;
    s.time_spent_s = now.time_s[i] - then.time_s[i];
    s.distance_m = now.distance_m[i] - then.distance_m[i];
    s.passed = now.passed[i] - then.passed[i];
    s.window_s = static_cast<double>(back);
    out.push_back(s);
  }
  return out;
}

std::vector<Agent> Network::agents() const {
  std::vector<Agent> out;
  out.reserve(vehicles_.size() + pedestrians_.size());
  for (const auto& v : vehicles_) {
    const Segment& S = segments_[v.seg];
    const Eigen::Vector2d d = S.direction(v.s - v.len / 2);
    const Eigen::Vector2d right(d.y(), -d.x());
    Agent a;
    a.id = v.id;
    a.object_class = v.object_class;
    // The body's centre: half a length behind the front, in its lane right of the centre line.
    a.xy = S.point(v.s - v.len / 2) + right * (kLaneWidth * (v.lane + 0.5));
    a.z = ground_z(a.xy);
    a.heading_rad = std::atan2(d.y(), d.x());
    a.speed_mps = v.v;
    a.length_m = v.len;
    a.width_m = v.width;
    a.height_m = v.height;
    a.segment = v.seg;
    a.lane = v.lane;
    a.s_m = v.s;
    out.push_back(a);
  }
  for (const auto& p : pedestrians_) {
    const Segment& S = segments_[p.seg];
    const Eigen::Vector2d d = S.direction(p.s);
    const Eigen::Vector2d right(d.y(), -d.x());
    Agent a;
    a.id = p.id;
    a.object_class = ObjectClass::kPerson;
    a.xy = S.point(p.s) + right * (kLaneWidth * S.lanes + 1.5);
    a.z = ground_z(a.xy);
    a.heading_rad = std::atan2(d.y(), d.x());
    a.speed_mps = p.v;
    a.height_m = p.height;
    a.segment = p.seg;
    out.push_back(a);
  }
  return out;
}

}  // namespace livemap::sim
