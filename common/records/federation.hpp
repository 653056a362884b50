// Domain value types of the federation records (common/dds/livemap_federation.idl): what a
// district hub and a city hub exchange. Matrices travel as their upper triangle, row by row.
#pragma once

#include <cstdint>
#include <string>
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

}  // namespace livemap::federation
