#include "hub/infer/road_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <fmt/format.h>

#include "hub/infer/robust.hpp"

namespace livemap::hub::infer {

RoadTopology RoadTopology::from_graph(const RoadGraph& graph) {
  RoadTopology t;
  for (const RoadSegment& s : graph.segments()) {
    t.index[s.id] = static_cast<int>(t.ids.size());
    t.ids.push_back(s.id);
    t.length_m.push_back(s.length_m);
    t.lanes.push_back(s.lanes);
  }
  std::map<std::string, Junction> nodes;
  for (const RoadSegment& s : graph.segments()) {
    nodes[s.to_node].node = s.to_node;
    nodes[s.to_node].in.push_back(t.index[s.id]);
    nodes[s.from_node].node = s.from_node;
    nodes[s.from_node].out.push_back(t.index[s.id]);
  }
  t.start_junction.assign(t.ids.size(), -1);
  for (auto& [name, j] : nodes) {
    if (j.in.empty() || j.out.empty()) continue;
    for (int s : j.out) t.start_junction[static_cast<std::size_t>(s)] = static_cast<int>(t.junctions.size());
    t.junctions.push_back(std::move(j));
  }
  return t;
}

int RoadTopology::find(const std::string& id) const {
  auto it = index.find(id);
  return it == index.end() ? -1 : it->second;
}

int profile_bin(UtcTime t) {
  const int64_t day_ns = int64_t{86'400} * 1'000'000'000;
  int64_t r = t.ns() % day_ns;
  if (r < 0) r += day_ns;
  return static_cast<int>(r / (day_ns / kProfileBins));
}

double split_share(const RoadTopology& topo, const RoadModelParams& params, int segment) {
  if (auto it = params.split.find(segment); it != params.split.end()) return it->second;
  const int j = topo.start_junction[static_cast<std::size_t>(segment)];
  if (j < 0) return 1;
  double lanes = 0;
  for (int s : topo.junctions[static_cast<std::size_t>(j)].out) lanes += topo.lanes[static_cast<std::size_t>(s)];
  return lanes > 0 ? topo.lanes[static_cast<std::size_t>(segment)] / lanes : 1;
}

int road_variables(const RoadTopology& topo) { return topo.size() + static_cast<int>(topo.junctions.size()); }

std::vector<Relation> road_relations(const RoadTopology& topo, const RoadModelParams& params, Quantity q) {
  // Variable n + k is junction k's inflow (flow) or mean incoming speed (speed), tied to its
  // incoming segments by a near-exact factor; every outgoing segment relates to it alone.
  // Marginally this is the seed's n_o = α_o Σ_I n_i + w (and v_o = mean_I v_i + q), but each
  // segment now shares factors with about five others instead of fourteen, which keeps the
  // Cholesky factor of a city grid about half as dense.
  std::vector<Relation> out;
  const int n = topo.size();
  const double sd_per_sqrt_km = q == Quantity::kFlow ? params.flow_sd_vph_per_sqrt_km : params.speed_sd_mps_per_sqrt_km;
  const double tie = std::pow(1e-3 * sd_per_sqrt_km, 2) * 0.01;  // 1e-3 of the sd on a 10 m segment
  for (std::size_t k = 0; k < topo.junctions.size(); ++k) {
    const Junction& j = topo.junctions[k];
    const int node = n + static_cast<int>(k);
    Relation sum;
    sum.vars.push_back(node);
    sum.coeffs.push_back(1.0);
    for (int i : j.in) {
      sum.vars.push_back(i);
      sum.coeffs.push_back(q == Quantity::kFlow ? -1.0 : -1.0 / static_cast<double>(j.in.size()));
    }
    sum.variance = tie;
    out.push_back(std::move(sum));
    for (int o : j.out) {
      const double km = std::max(topo.length_m[static_cast<std::size_t>(o)] / 1000.0, 0.01);
      const double alpha = q == Quantity::kFlow ? split_share(topo, params, o) : 1.0;
      out.push_back({{o, node}, {1.0, -alpha}, sd_per_sqrt_km * sd_per_sqrt_km * km});
    }
  }
  return out;
}

RoadEstimator::RoadEstimator(RoadTopology topo, RoadModelParams params)
    : topo_(std::move(topo)),
      params_(std::move(params)),
      flow_(road_variables(topo_), road_relations(topo_, params_, Quantity::kFlow),
            params_.flow_rw_sd_vph_per_sqrt_h * params_.flow_rw_sd_vph_per_sqrt_h, topo_.size()),
      speed_(road_variables(topo_), road_relations(topo_, params_, Quantity::kSpeed),
             params_.speed_rw_sd_mps_per_sqrt_h * params_.speed_rw_sd_mps_per_sqrt_h, topo_.size()) {}

MeasurementSums& MeasurementSums::operator+=(const MeasurementSums& o) {
  flows += o.flows;
  speeds += o.speeds;
  flow_sum += o.flow_sum;
  flow_sq += o.flow_sq;
  speed_sum += o.speed_sum;
  speed_sq += o.speed_sq;
  return *this;
}

MeasurementSums measurement_sums(const std::vector<SegmentMeasurement>& measurements, int segments, const std::vector<bool>* counted) {
  MeasurementSums s;
  for (const SegmentMeasurement& m : measurements) {
    if (m.segment < 0 || m.segment >= segments) continue;
    if (counted && !(*counted)[static_cast<std::size_t>(m.segment)]) continue;
    ++s.flows;
    s.flow_sum += m.flow_vph;
    s.flow_sq += m.flow_vph * m.flow_vph;
    if (m.speed_mps) {
      ++s.speeds;
      s.speed_sum += *m.speed_mps;
      s.speed_sq += *m.speed_mps * *m.speed_mps;
    }
  }
  return s;
}

WindowPrior window_prior(const RoadModelParams& params, const MeasurementSums& sums) {
  WindowPrior p{params.prior_flow_vph, params.prior_flow_sd_vph, params.prior_speed_mps, params.prior_speed_sd_mps};
  auto spread = [](int n, double sum, double sq, double& mean, double& sd, double floor_sd) {
    mean = sum / n;
    const double ss = std::max(0.0, sq - n * mean * mean);  // Σ (x − mean)²
    sd = std::max(floor_sd, std::sqrt(ss / (n - 1)));
  };
  if (sums.flows >= 3) spread(sums.flows, sums.flow_sum, sums.flow_sq, p.flow_vph, p.flow_sd_vph, 0.1 * params.prior_flow_sd_vph);
  if (sums.speeds >= 3) spread(sums.speeds, sums.speed_sum, sums.speed_sq, p.speed_mps, p.speed_sd_mps, 0.1 * params.prior_speed_sd_mps);
  return p;
}

WindowInputs window_inputs(const RoadModelParams& params, const WindowPrior& prior, UtcTime t, double dt_h, int n,
                           const std::vector<SegmentMeasurement>& measurements, const std::vector<bool>* include) {
  const int bin = profile_bin(t);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  WindowInputs w;
  w.flow_mean.assign(static_cast<std::size_t>(n), nan);
  w.flow_var = w.speed_mean = w.speed_var = w.flow_mean;
  auto background = [&](const std::map<int, Profile>& profiles, int s, double prior_mean, double prior_sd, double& m, double& v) {
    auto it = profiles.find(s);
    if (it != profiles.end() && it->second.has(bin)) {
      m = it->second.mean[bin];
      const double sd = std::max(params.profile_sd_scale * it->second.sd[bin], 0.05 * prior_sd);
      v = sd * sd;
    } else {
      m = prior_mean;
      v = prior_sd * prior_sd;
    }
  };
  // A profile holds 15-minute means; the state is one window's flow, which also carries the
  // count's Poisson noise at that rate (variance flow / window length): without it a
  // profile's few-vehicle spread would outweigh every camera's window.
  const double window_h = dt_h > 0 ? dt_h : 1.0 / 60.0;
  for (int s = 0; s < n; ++s) {
    const auto k = static_cast<std::size_t>(s);
    if (include && !(*include)[k]) continue;
    background(params.flow_profile, s, prior.flow_vph, prior.flow_sd_vph, w.flow_mean[k], w.flow_var[k]);
    if (params.flow_profile.count(s)) w.flow_var[k] += std::max(w.flow_mean[k], 0.0) / window_h;
    background(params.speed_profile, s, prior.speed_mps, prior.speed_sd_mps, w.speed_mean[k], w.speed_var[k]);
  }
  for (const SegmentMeasurement& m : measurements) {
    if (m.segment < 0 || m.segment >= n || (include && !(*include)[static_cast<std::size_t>(m.segment)])) continue;
    w.flow_obs.push_back({m.segment, m.flow_vph, std::max(m.flow_sd_vph * m.flow_sd_vph, 1.0)});
    if (m.speed_mps) w.speed_obs.push_back({m.segment, *m.speed_mps, std::max(m.speed_sd_mps * m.speed_sd_mps, 0.01)});
  }
  return w;
}

Result<RoadUpdate> RoadEstimator::update(UtcTime t, const std::vector<SegmentMeasurement>& measurements, SolveMethod method,
                                         const MeasurementSums* level) {
  const int n = topo_.size();
  const double dt_h = last_ ? std::max(0.0, std::chrono::duration<double>(t - *last_).count() / 3600.0) : 0.0;
  const MeasurementSums sums = level ? *level : measurement_sums(measurements, n);
  const WindowInputs in = window_inputs(params_, window_prior(params_, sums), t, dt_h, n, measurements);
  const std::vector<double>& fm = in.flow_mean;
  const std::vector<double>& fv = in.flow_var;
  const std::vector<double>& sm = in.speed_mean;
  const std::vector<double>& sv = in.speed_var;
  const std::vector<Observation>& fo = in.flow_obs;
  const std::vector<Observation>& so = in.speed_obs;
  auto f = flow_.step(dt_h, fo, fm, fv, method);
  if (!f) return std::move(f).error().with_context("flow");
  auto v = speed_.step(dt_h, so, sm, sv, method);
  if (!v) return std::move(v).error().with_context("speed");
  last_ = t;
  RoadUpdate u;
  u.used_bp = f->used_bp && v->used_bp;
  u.fell_back = f->fell_back || v->fell_back;
  u.bp_iterations = std::max(f->bp_iterations, v->bp_iterations);
  u.segments.resize(static_cast<std::size_t>(n));
  for (int s = 0; s < n; ++s) {
    SegmentEstimate& e = u.segments[static_cast<std::size_t>(s)];
    e.flow_vph = std::max(0.0, f->state.mean[s]);
    e.flow_sd_vph = std::sqrt(std::max(0.0, f->state.variance[s]));
    e.speed_mps = std::max(0.0, v->state.mean[s]);
    e.speed_sd_mps = std::sqrt(std::max(0.0, v->state.variance[s]));
    e.observed = f->observed[static_cast<std::size_t>(s)];
  }
  return u;
}

std::string FitReport::summary() const {
  return fmt::format("{} observed windows, {} segments with a time-of-day profile, {} learned split ratios", points,
                     segments_with_profile, split_ratios);
}

RoadModelParams fit_road_model(const RoadTopology& topo, const std::vector<HistoryPoint>& history, RoadModelParams p,
                               Duration window, FitReport* report) {
  FitReport rep;
  rep.points = static_cast<int>(history.size());
  const int64_t wns = std::max<int64_t>(window.count(), 1);
  // Windows indexed by (segment, window number) → flow, speed.
  std::map<std::pair<int, int64_t>, std::pair<double, std::optional<double>>> at;
  for (const HistoryPoint& h : history) {
    if (h.segment < 0 || h.segment >= topo.size() || !std::isfinite(h.flow_vph)) continue;
    at[{h.segment, h.t.ns() / wns}] = {h.flow_vph, h.speed_mps};
  }
  // Profiles: mean and sd per bin (Welford).
  struct Acc {
    std::array<double, kProfileBins> m{}, s{};
    std::array<int, kProfileBins> n{};
    void add(int b, double x) {
      const double d = x - m[b];
      m[b] += d / ++n[b];
      s[b] += d * (x - m[b]);
    }
  };
  std::map<int, Acc> fa, sa;
  for (const auto& [key, val] : at) {
    const int b = profile_bin(UtcTime::from_ns(key.second * wns));
    fa[key.first].add(b, val.first);
    if (val.second) sa[key.first].add(b, *val.second);
  }
  auto to_profile = [](const Acc& a) {
    Profile pr;
    for (int b = 0; b < kProfileBins; ++b) {
      pr.mean[b] = a.m[b];
      pr.n[b] = a.n[b];
      pr.sd[b] = a.n[b] > 1 ? std::sqrt(a.s[b] / (a.n[b] - 1)) : 0;
    }
    return pr;
  };
  for (const auto& [s, a] : fa) p.flow_profile[s] = to_profile(a);
  for (const auto& [s, a] : sa) p.speed_profile[s] = to_profile(a);
  rep.segments_with_profile = static_cast<int>(p.flow_profile.size());
  // Bins seen only once have no sd of their own: borrow the segment's median sd.
  for (auto* profiles : {&p.flow_profile, &p.speed_profile}) {
    for (auto& [s, pr] : *profiles) {
      std::vector<double> sds;
      for (int b = 0; b < kProfileBins; ++b) if (pr.n[b] > 1) sds.push_back(pr.sd[b]);
      const double fill = sds.empty() ? 0 : median(sds);
      for (int b = 0; b < kProfileBins; ++b) if (pr.n[b] == 1) pr.sd[b] = fill;
    }
  }
  // Random-walk scales from lag-one differences of consecutive windows (robust: the median
  // of squared differences over its χ²₁ median 0.455).
  std::vector<double> df2, dv2;
  for (const auto& [key, val] : at) {
    auto next = at.find({key.first, key.second + 1});
    if (next == at.end()) continue;
    df2.push_back(std::pow(next->second.first - val.first, 2));
    if (val.second && next->second.second) dv2.push_back(std::pow(*next->second.second - *val.second, 2));
  }
  const double hours_per_window = static_cast<double>(wns) / 3.6e12;
  if (df2.size() >= 10) p.flow_rw_sd_vph_per_sqrt_h = std::sqrt(median(df2) / 0.455 / hours_per_window);
  if (dv2.size() >= 10) p.speed_rw_sd_mps_per_sqrt_h = std::sqrt(median(dv2) / 0.455 / hours_per_window);
  // Split ratios and conservation noise from junctions whose inflow and child were seen together.
  std::vector<double> flow_res2_per_km, speed_res2_per_km;
  std::map<int, std::vector<int64_t>> windows_of;
  for (const auto& [key, val] : at) windows_of[key.first].push_back(key.second);
  for (const Junction& j : topo.junctions) {
    const std::vector<int64_t>& windows = windows_of[j.in.front()];
    for (int o : j.out) {
      double sxy = 0, sxx = 0;
      std::vector<std::pair<double, double>> pairs;
      std::vector<std::pair<double, double>> speeds;
      for (int64_t w : windows) {
        double inflow = 0, vin = 0;
        int nv = 0;
        bool all = true;
        for (int i : j.in) {
          auto it = at.find({i, w});
          if (it == at.end()) { all = false; break; }
          inflow += it->second.first;
          if (it->second.second) { vin += *it->second.second; ++nv; }
        }
        auto c = at.find({o, w});
        if (!all || c == at.end()) continue;
        pairs.emplace_back(inflow, c->second.first);
        sxy += inflow * c->second.first;
        sxx += inflow * inflow;
        if (nv == static_cast<int>(j.in.size()) && c->second.second) speeds.emplace_back(vin / nv, *c->second.second);
      }
      const double km = std::max(topo.length_m[static_cast<std::size_t>(o)] / 1000.0, 0.01);
      if (pairs.size() >= 4 && sxx > 0) {
        const double alpha = std::clamp(sxy / sxx, 0.0, 1.0);
        if (j.out.size() > 1) {
          p.split[o] = alpha;
          ++rep.split_ratios;
        }
        for (auto [x, y] : pairs) flow_res2_per_km.push_back(std::pow(y - (j.out.size() > 1 ? alpha : 1.0) * x, 2) / km);
      }
      for (auto [x, y] : speeds) speed_res2_per_km.push_back(std::pow(y - x, 2) / km);
    }
  }
  if (flow_res2_per_km.size() >= 10) p.flow_sd_vph_per_sqrt_km = std::sqrt(median(flow_res2_per_km) / 0.455);
  if (speed_res2_per_km.size() >= 10) p.speed_sd_mps_per_sqrt_km = std::sqrt(median(speed_res2_per_km) / 0.455);
  if (report) *report = rep;
  return p;
}

}  // namespace livemap::hub::infer
