// Records as JSON objects, for files a person reads (`livemap-edge replay --records-out`,
// one object per line with a "type" member). The wire uses the DDS types, not this.
#pragma once

#include <nlohmann/json.hpp>

#include "common/records/records.hpp"

namespace livemap {

nlohmann::json to_json(const ObjectState& r);
nlohmann::json to_json(const SegmentObservation& r);
nlohmann::json to_json(const MovableObjectEvent& r);
nlohmann::json to_json(const SkyObservation& r);

}  // namespace livemap
