// Domain value types of the federation records (common/dds/livemap_federation.idl): what a
// district hub and a city hub exchange. Matrices travel as their upper triangle, row by row.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "common/core/time.hpp"

namespace livemap::federation {

struct DistrictHealth {
  std::string district_id, hub_id;
  UtcTime t_sent;
  uint32_t segments = 0, cameras_online = 0;
  int64_t last_window_ms = 0;
};

struct SegmentEstimate {
  std::string segment_id;
  double flow_vph = 0, flow_sd_vph = 0, speed_mps = 0, speed_sd_mps = 0;
  bool observed = false;
  // What the segment knows by itself; sd < 0 (or not finite): nothing.
  double flow_evidence_vph = 0, flow_evidence_sd_vph = -1, speed_evidence_mps = 0, speed_evidence_sd_mps = -1;
};

struct DistrictTraffic {
  std::string district_id;
  UtcTime t;
  Duration period{};
  std::string solver;  // "city" or "alone"
  std::vector<SegmentEstimate> segments;
};

struct WindowSums {
  std::string district_id;
  UtcTime t;
  uint32_t flows = 0, speeds = 0;
  double flow_sum = 0, flow_sq = 0, speed_sum = 0, speed_sq = 0;
};

struct WindowPrior {
  std::string city_id;
  UtcTime t;
  double flow_vph = 0, flow_sd_vph = 0, speed_mps = 0, speed_sd_mps = 0;
};

struct SeparatorShare {
  std::string district_id;
  UtcTime t;
  std::vector<std::string> keys;
  std::vector<double> flow_s, flow_g, speed_s, speed_g;  // s: upper triangle, |keys|·(|keys|+1)/2
};

struct SeparatorBelief {
  std::string district_id;
  UtcTime t;
  std::vector<std::string> keys;
  std::vector<double> flow_mean, flow_cov, speed_mean, speed_cov;  // cov: upper triangle
};

// The largest separator a record carries (the IDL's bound).
inline constexpr std::size_t kMaxSeparator = 4096;
inline constexpr std::size_t kMaxDistrictSegments = 1'048'576;

inline constexpr int kProfileBins = 96;  // as hub/infer's profiles

struct SegmentProfile {
  std::string segment_id;
  std::array<double, kProfileBins> mean{}, sd{};
  std::array<uint32_t, kProfileBins> n{};
};

// The traffic model's parameters for one district's share, as the city fitted them.
struct DistrictParams {
  std::string district_id;
  UtcTime t_fit;
  double flow_sd_vph_per_sqrt_km = 0, speed_sd_mps_per_sqrt_km = 0;
  double flow_rw_sd_vph_per_sqrt_h = 0, speed_rw_sd_mps_per_sqrt_h = 0;
  double prior_flow_vph = 0, prior_flow_sd_vph = 0, prior_speed_mps = 0, prior_speed_sd_mps = 0;
  double profile_sd_scale = 0;
  std::vector<std::pair<std::string, double>> split;  // segment → its share of its junction's inflow
  std::vector<SegmentProfile> flow_profile, speed_profile;
};

}  // namespace livemap::federation
