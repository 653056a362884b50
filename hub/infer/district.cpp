#include "hub/infer/district.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include <fmt/format.h>

namespace livemap::hub::infer {

struct DistrictEstimator::Layout {
  RoadTopology topo;
  std::string district;
  std::vector<bool> owned;
  std::vector<bool> owned_junction;
  std::vector<VarRole> roles;
  std::vector<std::string> keys;
  std::vector<std::string> segment_district;
};

namespace {

// The relations of the junctions the district owns (each relation holds one junction variable).
std::vector<Relation> owned_relations(const RoadTopology& topo, const RoadModelParams& params, Quantity q, const std::vector<bool>& owned_junction) {
  std::vector<Relation> out;
  const int n = topo.size();
  for (Relation& r : road_relations(topo, params, q)) {
    const auto aux = std::find_if(r.vars.begin(), r.vars.end(), [&](int v) { return v >= n; });
    if (aux != r.vars.end() && owned_junction[static_cast<std::size_t>(*aux - n)]) out.push_back(std::move(r));
  }
  return out;
}

}  // namespace

Result<DistrictEstimator> DistrictEstimator::create(const RoadGraph& graph, const std::string& district, RoadModelParams params) {
  Layout l;
  l.topo = RoadTopology::from_graph(graph);
  l.district = district;
  const int n = l.topo.size();
  const int nj = static_cast<int>(l.topo.junctions.size());
  l.owned.assign(static_cast<std::size_t>(n), false);
  for (int s = 0; s < n; ++s) {
    const RoadSegment& seg = graph.segments()[static_cast<std::size_t>(s)];
    if (seg.district.empty()) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("district {}: segment {} names no district", district, seg.id));
    }
    l.owned[static_cast<std::size_t>(s)] = seg.district == district;
    l.segment_district.push_back(seg.district);
  }
  if (std::none_of(l.owned.begin(), l.owned.end(), [](bool b) { return b; })) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("district {}: owns no segment of its graph", district));
  }
  // A junction belongs to the district owning most of its segments (ties: the first in name
  // order): the fewest segments are then shared across a border.
  l.owned_junction.assign(static_cast<std::size_t>(nj), false);
  std::vector<int> end_junction(static_cast<std::size_t>(n), -1);
  for (int k = 0; k < nj; ++k) {
    const Junction& j = l.topo.junctions[static_cast<std::size_t>(k)];
    std::map<std::string, int> count;
    for (const auto* side : {&j.in, &j.out}) {
      for (int s : *side) ++count[l.segment_district[static_cast<std::size_t>(s)]];
    }
    std::string first;
    int most = 0;
    for (const auto& [d, c] : count) {
      if (c > most) first = d, most = c;
    }
    l.owned_junction[static_cast<std::size_t>(k)] = first == district;
    for (int s : j.in) end_junction[static_cast<std::size_t>(s)] = k;
  }
  l.roles.assign(static_cast<std::size_t>(n + nj), VarRole::kUnused);
  l.keys.assign(static_cast<std::size_t>(n + nj), std::string());
  std::vector<bool> in_owned_relation(static_cast<std::size_t>(n), false);
  for (int k = 0; k < nj; ++k) {
    if (!l.owned_junction[static_cast<std::size_t>(k)]) continue;
    l.roles[static_cast<std::size_t>(n + k)] = VarRole::kInterior;
    const Junction& j = l.topo.junctions[static_cast<std::size_t>(k)];
    for (int s : j.in) in_owned_relation[static_cast<std::size_t>(s)] = true;
    for (int s : j.out) in_owned_relation[static_cast<std::size_t>(s)] = true;
  }
  for (int s = 0; s < n; ++s) {
    const auto k = static_cast<std::size_t>(s);
    bool shared = false;
    if (l.owned[k]) {
      // Its own: shared when a junction at either end belongs to another district.
      for (int jk : {l.topo.start_junction[k], end_junction[k]}) {
        if (jk >= 0 && !l.owned_junction[static_cast<std::size_t>(jk)]) shared = true;
      }
      l.roles[k] = shared ? VarRole::kSeparator : VarRole::kInterior;
    } else if (in_owned_relation[k]) {
      l.roles[k] = VarRole::kSeparator;  // a halo segment in one of its junctions: its owner has its unary factors
    }
    if (l.roles[k] == VarRole::kSeparator) l.keys[k] = l.topo.ids[k];
  }
  return DistrictEstimator(std::move(l), std::move(params));
}

DistrictEstimator::DistrictEstimator(Layout l, RoadModelParams params)
    : topo_(std::move(l.topo)),
      district_(std::move(l.district)),
      params_(std::move(params)),
      owned_(std::move(l.owned)),
      roles_(std::move(l.roles)),
      keys_(std::move(l.keys)),
      flow_(road_variables(topo_), owned_relations(topo_, params_, Quantity::kFlow, l.owned_junction),
            params_.flow_rw_sd_vph_per_sqrt_h * params_.flow_rw_sd_vph_per_sqrt_h, topo_.size()),
      speed_(road_variables(topo_), owned_relations(topo_, params_, Quantity::kSpeed, l.owned_junction),
             params_.speed_rw_sd_mps_per_sqrt_h * params_.speed_rw_sd_mps_per_sqrt_h, topo_.size()) {
  owned_count_ = static_cast<int>(std::count(owned_.begin(), owned_.end(), true));
  separators_ = static_cast<int>(std::count(roles_.begin(), roles_.end(), VarRole::kSeparator));
}

MeasurementSums DistrictEstimator::sums(const std::vector<SegmentMeasurement>& measurements) const {
  return measurement_sums(measurements, topo_.size(), &owned_);
}

Result<DistrictSchur> DistrictEstimator::eliminate(UtcTime t, const std::vector<SegmentMeasurement>& measurements, const WindowPrior& prior) {
  const int n = topo_.size();
  const double dt_h = last_ ? std::max(0.0, std::chrono::duration<double>(t - *last_).count() / 3600.0) : 0.0;
  const WindowInputs in = window_inputs(params_, prior, t, dt_h, n, measurements, &owned_);
  flow_window_ = flow_.prepare(dt_h, in.flow_obs, in.flow_mean, in.flow_var);
  speed_window_ = speed_.prepare(dt_h, in.speed_obs, in.speed_mean, in.speed_var);
  DistrictSchur out;
  auto f = flow_part_.eliminate(flow_window_->J, flow_window_->h, roles_, keys_);
  if (!f) return std::move(f).error().with_context("district " + district_ + " flow");
  auto v = speed_part_.eliminate(speed_window_->J, speed_window_->h, roles_, keys_);
  if (!v) return std::move(v).error().with_context("district " + district_ + " speed");
  out.flow = std::move(*f);
  out.speed = std::move(*v);
  flow_msg_ = out.flow;
  speed_msg_ = out.speed;
  pending_t_ = t;
  return out;
}

Result<RoadUpdate> DistrictEstimator::complete(const SeparatorBelief& flow, const SeparatorBelief& speed) {
  if (!flow_window_ || !speed_window_ || !pending_t_) {
    return make_error(ErrorCode::kInvalidArgument, "district " + district_ + ": complete before eliminate");
  }
  auto mf = flow_part_.complete(flow);
  if (!mf) return std::move(mf).error().with_context("district " + district_ + " flow");
  auto ms = speed_part_.complete(speed);
  if (!ms) return std::move(ms).error().with_context("district " + district_ + " speed");
  const int n = topo_.size();
  RoadUpdate u;
  u.segments.resize(static_cast<std::size_t>(n));
  for (int s = 0; s < n; ++s) {
    SegmentEstimate& e = u.segments[static_cast<std::size_t>(s)];
    e.flow_vph = std::max(0.0, mf->mean[s]);
    e.flow_sd_vph = std::sqrt(std::max(0.0, mf->variance[s]));
    e.speed_mps = std::max(0.0, ms->mean[s]);
    e.speed_sd_mps = std::sqrt(std::max(0.0, ms->variance[s]));
    e.observed = flow_window_->observed[static_cast<std::size_t>(s)];
  }
  flow_.commit(std::move(*flow_window_), std::move(*mf));
  speed_.commit(std::move(*speed_window_), std::move(*ms));
  flow_window_.reset();
  speed_window_.reset();
  last_ = pending_t_;
  pending_t_.reset();
  return u;
}

Result<RoadUpdate> DistrictEstimator::complete_alone() {
  if (!flow_msg_ || !speed_msg_) return make_error(ErrorCode::kInvalidArgument, "district " + district_ + ": complete before eliminate");
  SeparatorSystem fs, ss;
  fs.add(*flow_msg_);
  ss.add(*speed_msg_);
  if (auto st = fs.solve(); !st) return std::move(st).error().with_context("district " + district_ + " alone, flow");
  if (auto st = ss.solve(); !st) return std::move(st).error().with_context("district " + district_ + " alone, speed");
  auto fb = fs.belief(flow_msg_->keys);
  auto sb = ss.belief(speed_msg_->keys);
  if (!fb) return std::move(fb).error();
  if (!sb) return std::move(sb).error();
  return complete(*fb, *sb);
}

DistrictEvidence DistrictEstimator::evidence() const {
  DistrictEvidence e;
  const auto& f = flow_.evidence();
  const auto& v = speed_.evidence();
  const double inf = std::numeric_limits<double>::infinity();
  for (int s = 0; s < topo_.size(); ++s) {
    if (!owned_[static_cast<std::size_t>(s)]) continue;
    e.ids.push_back(topo_.ids[static_cast<std::size_t>(s)]);
    e.flow_mean.push_back(f ? f->mean[s] : 0.0);
    e.flow_var.push_back(f ? f->variance[s] : inf);
    e.speed_mean.push_back(v ? v->mean[s] : 0.0);
    e.speed_var.push_back(v ? v->variance[s] : inf);
  }
  return e;
}

void DistrictEstimator::restore(const DistrictEvidence& e, UtcTime t) {
  const int vars = road_variables(topo_);
  Marginals f, v;
  f.mean = v.mean = Eigen::VectorXd::Zero(vars);
  f.variance = v.variance = Eigen::VectorXd::Constant(vars, std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < e.ids.size(); ++i) {
    const int s = topo_.find(e.ids[i]);
    if (s < 0 || !owned_[static_cast<std::size_t>(s)]) continue;
    f.mean[s] = e.flow_mean[i];
    f.variance[s] = e.flow_var[i];
    v.mean[s] = e.speed_mean[i];
    v.variance[s] = e.speed_var[i];
  }
  flow_.set_evidence(std::move(f));
  speed_.set_evidence(std::move(v));
  last_ = t;
  flow_window_.reset();
  speed_window_.reset();
  pending_t_.reset();
}

}  // namespace livemap::hub::infer
