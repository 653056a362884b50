#include "hub/federation/shares.hpp"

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

}  // namespace livemap::hub::federation
