#include "hub/federation/shares.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace livemap::hub::federation {

namespace fed = livemap::federation;

fed::SegmentEstimate segment_record(const infer::SegmentEstimate& e, const infer::DistrictEvidence& ev, std::size_t i) {
  auto sd = [](double var) { return std::isfinite(var) && var >= 0 ? std::sqrt(var) : -1.0; };
  return {ev.ids[i], e.flow_vph, e.flow_sd_vph, e.speed_mps, e.speed_sd_mps, e.observed, ev.flow_mean[i], sd(ev.flow_var[i]),
          ev.speed_mean[i], sd(ev.speed_var[i])};
}

infer::DistrictEvidence evidence_of(const fed::DistrictTraffic& t) {
  auto var = [](double sd) { return std::isfinite(sd) && sd >= 0 ? sd * sd : std::numeric_limits<double>::infinity(); };
  infer::DistrictEvidence ev;
  for (const fed::SegmentEstimate& s : t.segments) {
    ev.ids.push_back(s.segment_id);
    ev.flow_mean.push_back(s.flow_evidence_vph);
    ev.flow_var.push_back(var(s.flow_evidence_sd_vph));
    ev.speed_mean.push_back(s.speed_evidence_mps);
    ev.speed_var.push_back(var(s.speed_evidence_sd_mps));
  }
  return ev;
}

std::vector<double> upper_triangle(const Eigen::MatrixXd& m) {
  std::vector<double> v;
  v.reserve(static_cast<std::size_t>(m.rows() * (m.rows() + 1) / 2));
  for (int r = 0; r < m.rows(); ++r) {
    for (int c = r; c < m.cols(); ++c) v.push_back(m(r, c));
  }
  return v;
}

Eigen::MatrixXd from_upper_triangle(const std::vector<double>& v, int n) {
  Eigen::MatrixXd m(n, n);
  std::size_t k = 0;
  for (int r = 0; r < n; ++r) {
    for (int c = r; c < n; ++c) m(r, c) = m(c, r) = v[k++];
  }
  return m;
}

fed::SeparatorShare to_share(const std::string& district, UtcTime t, const infer::DistrictSchur& s) {
  fed::SeparatorShare out;
  out.district_id = district;
  out.t = t;
  out.keys = s.flow.keys;
  out.flow_s = upper_triangle(s.flow.S);
  out.flow_g.assign(s.flow.g.data(), s.flow.g.data() + s.flow.g.size());
  out.speed_s = upper_triangle(s.speed.S);
  out.speed_g.assign(s.speed.g.data(), s.speed.g.data() + s.speed.g.size());
  return out;
}

Result<infer::DistrictSchur> from_share(const fed::SeparatorShare& share) {
  const int n = static_cast<int>(share.keys.size());
  infer::DistrictSchur s;
  s.flow.keys = s.speed.keys = share.keys;
  s.flow.S = from_upper_triangle(share.flow_s, n);
  s.speed.S = from_upper_triangle(share.speed_s, n);
  s.flow.g = Eigen::Map<const Eigen::VectorXd>(share.flow_g.data(), n);
  s.speed.g = Eigen::Map<const Eigen::VectorXd>(share.speed_g.data(), n);
  if (!s.flow.S.allFinite() || !s.speed.S.allFinite() || !s.flow.g.allFinite() || !s.speed.g.allFinite()) {
    return make_error(ErrorCode::kInvalidArgument, "district " + share.district_id + ": its separator share holds values that are not finite");
  }
  return s;
}

fed::SeparatorBelief to_belief(const std::string& district, UtcTime t, const infer::SeparatorBelief& flow, const infer::SeparatorBelief& speed) {
  fed::SeparatorBelief out;
  out.district_id = district;
  out.t = t;
  out.keys = flow.keys;
  out.flow_mean.assign(flow.mean.data(), flow.mean.data() + flow.mean.size());
  out.flow_cov = upper_triangle(flow.cov);
  out.speed_mean.assign(speed.mean.data(), speed.mean.data() + speed.mean.size());
  out.speed_cov = upper_triangle(speed.cov);
  return out;
}

std::pair<infer::SeparatorBelief, infer::SeparatorBelief> from_belief(const fed::SeparatorBelief& b) {
  const int n = static_cast<int>(b.keys.size());
  infer::SeparatorBelief flow, speed;
  flow.keys = speed.keys = b.keys;
  flow.mean = Eigen::Map<const Eigen::VectorXd>(b.flow_mean.data(), n);
  speed.mean = Eigen::Map<const Eigen::VectorXd>(b.speed_mean.data(), n);
  flow.cov = from_upper_triangle(b.flow_cov, n);
  speed.cov = from_upper_triangle(b.speed_cov, n);
  return {std::move(flow), std::move(speed)};
}

static_assert(fed::kProfileBins == infer::kProfileBins);

fed::DistrictParams params_record(const std::string& district, UtcTime t_fit, const infer::RoadModelParams& p, const infer::RoadTopology& topo,
                                  const std::function<bool(const std::string&)>& in_share) {
  fed::DistrictParams r{.district_id = district, .t_fit = t_fit, .flow_sd_vph_per_sqrt_km = p.flow_sd_vph_per_sqrt_km,
                        .speed_sd_mps_per_sqrt_km = p.speed_sd_mps_per_sqrt_km, .flow_rw_sd_vph_per_sqrt_h = p.flow_rw_sd_vph_per_sqrt_h,
                        .speed_rw_sd_mps_per_sqrt_h = p.speed_rw_sd_mps_per_sqrt_h, .prior_flow_vph = p.prior_flow_vph,
                        .prior_flow_sd_vph = p.prior_flow_sd_vph, .prior_speed_mps = p.prior_speed_mps, .prior_speed_sd_mps = p.prior_speed_sd_mps,
                        .profile_sd_scale = p.profile_sd_scale};
  auto id_of = [&](int s) -> const std::string& { return topo.ids[static_cast<std::size_t>(s)]; };
  for (const auto& [s, share] : p.split) {
    if (in_share(id_of(s))) r.split.emplace_back(id_of(s), share);
  }
  for (auto [from, to] : {std::pair{&p.flow_profile, &r.flow_profile}, std::pair{&p.speed_profile, &r.speed_profile}}) {
    for (const auto& [s, pr] : *from) {
      if (!in_share(id_of(s))) continue;
      fed::SegmentProfile out{.segment_id = id_of(s)};
      std::copy(pr.mean.begin(), pr.mean.end(), out.mean.begin());
      std::copy(pr.sd.begin(), pr.sd.end(), out.sd.begin());
      for (int b = 0; b < infer::kProfileBins; ++b) out.n[static_cast<std::size_t>(b)] = static_cast<uint32_t>(std::max(pr.n[static_cast<std::size_t>(b)], 0));
      to->push_back(std::move(out));
    }
  }
  return r;
}

infer::RoadModelParams params_of(const fed::DistrictParams& r, const infer::RoadTopology& topo) {
  infer::RoadModelParams p;
  p.flow_sd_vph_per_sqrt_km = r.flow_sd_vph_per_sqrt_km;
  p.speed_sd_mps_per_sqrt_km = r.speed_sd_mps_per_sqrt_km;
  p.flow_rw_sd_vph_per_sqrt_h = r.flow_rw_sd_vph_per_sqrt_h;
  p.speed_rw_sd_mps_per_sqrt_h = r.speed_rw_sd_mps_per_sqrt_h;
  p.prior_flow_vph = r.prior_flow_vph;
  p.prior_flow_sd_vph = r.prior_flow_sd_vph;
  p.prior_speed_mps = r.prior_speed_mps;
  p.prior_speed_sd_mps = r.prior_speed_sd_mps;
  p.profile_sd_scale = r.profile_sd_scale;
  for (const auto& [id, share] : r.split) {
    if (const int s = topo.find(id); s >= 0) p.split[s] = share;
  }
  for (auto [from, to] : {std::pair{&r.flow_profile, &p.flow_profile}, std::pair{&r.speed_profile, &p.speed_profile}}) {
    for (const fed::SegmentProfile& in : *from) {
      const int s = topo.find(in.segment_id);
      if (s < 0) continue;
      infer::Profile& pr = (*to)[s];
      std::copy(in.mean.begin(), in.mean.end(), pr.mean.begin());
      std::copy(in.sd.begin(), in.sd.end(), pr.sd.begin());
      for (int b = 0; b < infer::kProfileBins; ++b) pr.n[static_cast<std::size_t>(b)] = static_cast<int>(in.n[static_cast<std::size_t>(b)]);
    }
  }
  return p;
}

}  // namespace livemap::hub::federation
