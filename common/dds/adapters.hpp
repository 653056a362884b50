// The one conversion between wire types (generated from livemap_records.idl) and the domain
// value types in common/records. to_wire refuses values the wire cannot hold (non-finite,
// outside the fixed-point range, ids too long) instead of clamping them silently; from_wire
// refuses what a well-behaved edge never sends (unknown enum values, unterminated ids). Values
// that fit the wire but are out of their range (occupancy above 1000 permille) pass through:
// the hub's validation refuses them by name and, for reliable records, settles their seq.
#pragma once

#include <vector>

#include "common/core/result.hpp"
#include "common/dds/livemap_records.h"
#include "common/records/records.hpp"

namespace livemap::dds {

// The most points a CameraInfo's coverage ring carries (the IDL's sequence bound).
inline constexpr std::size_t kCameraCoverageMaxPoints = 64;

// Buffers that wire samples with sequences point into; must outlive the wire sample.
struct WireStorage {
  std::vector<livemap_wire_CloudSample> clouds;
  std::vector<livemap_wire_FootprintPoint> footprint;
  std::vector<livemap_wire_FootprintPoint> coverage;
};

Status to_wire(const ObjectState& in, livemap_wire_ObjectState& out);
Status to_wire(const SegmentObservation& in, livemap_wire_SegmentObservation& out);
Status to_wire(const SkyObservation& in, livemap_wire_SkyObservation& out, WireStorage& storage);
Status to_wire(const MovableObjectEvent& in, livemap_wire_MovableObjectEvent& out, WireStorage& storage);
Status to_wire(const EdgeHealth& in, livemap_wire_EdgeHealth& out);
Status to_wire(const CameraInfo& in, livemap_wire_CameraInfo& out, WireStorage& storage);
Status to_wire(const HubAck& in, livemap_wire_HubAck& out);

Result<ObjectState> from_wire(const livemap_wire_ObjectState& in);
Result<SegmentObservation> from_wire(const livemap_wire_SegmentObservation& in);
Result<SkyObservation> from_wire(const livemap_wire_SkyObservation& in);
Result<MovableObjectEvent> from_wire(const livemap_wire_MovableObjectEvent& in);
Result<EdgeHealth> from_wire(const livemap_wire_EdgeHealth& in);
Result<CameraInfo> from_wire(const livemap_wire_CameraInfo& in);
Result<HubAck> from_wire(const livemap_wire_HubAck& in);

}  // namespace livemap::dds
