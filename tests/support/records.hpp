// Plausible records for tests and benchmarks: one builder instead of one per test file.
#pragma once

#include <string>

#include "common/records/records.hpp"

namespace livemap::test {

struct SegmentSpec {
  double flow_vph = 600;
  double speed_mps = 10;
  double speed_sd_mps = 2;
  uint32_t count = 10;
  Duration window = std::chrono::seconds(60);
  double occupancy = 0.1;
};

// A car-only observation of `segment` whose window starts at `t`; density follows from
// flow and speed, samples equal the count.
inline SegmentObservation segment_observation(const std::string& camera, uint64_t seq, const std::string& segment, UtcTime t,
                                              const SegmentSpec& s = {}) {
  SegmentObservation o;
  o.camera_id = camera;
  o.seq = seq;
  o.segment_id = segment;
  o.window_start = t;
  o.window = s.window;
  o.count = s.count;
  o.counts_by_class[static_cast<int>(ObjectClass::kCar)] = s.count;
  o.flow_vph = s.flow_vph;
  o.speed_mean_mps = s.speed_mps;
  o.speed_sd_mps = s.speed_sd_mps;
  o.density_vpkm = s.speed_mps > 0 ? s.flow_vph / (s.speed_mps * 3.6) : 0;
  o.occupancy = s.occupancy;
  o.samples = static_cast<uint16_t>(s.count);
  return o;
}

}  // namespace livemap::test
