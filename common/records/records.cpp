#include "common/records/records.hpp"

namespace livemap {

const char* to_string(ObjectClass c) {
  switch (c) {
    case ObjectClass::kUnknown: return "unknown";
    case ObjectClass::kPerson: return "person";
    case ObjectClass::kBicycle: return "bicycle";
    case ObjectClass::kCar: return "car";
    case ObjectClass::kMotorcycle: return "motorcycle";
    case ObjectClass::kBus: return "bus";
    case ObjectClass::kTruck: return "truck";
  }
  return "unknown";
}

namespace {
constexpr std::array<std::pair<EdgeState, const char*>, 6> kEdgeStates = {{
    {EdgeState::kBooting, "booting"},
    {EdgeState::kRunning, "running"},
    {EdgeState::kDegraded, "degraded"},
    {EdgeState::kNoSource, "no_source"},
    {EdgeState::kFault, "fault"},
    {EdgeState::kStopping, "stopping"},
}};
}  // namespace

const char* to_string(EdgeState s) {
  for (const auto& [state, name] : kEdgeStates) {
    if (state == s) return name;
  }
  return "unknown";
}

const char* to_string(ClockSync s) {
  switch (s) {
    case ClockSync::kUnknown: return "unknown";
    case ClockSync::kUnsynchronised: return "unsynchronised";
    case ClockSync::kSynchronised: return "synchronised";
  }
  return "unknown";
}

std::optional<ClockSync> clock_sync_from_string(std::string_view s) {
  for (ClockSync c : {ClockSync::kUnknown, ClockSync::kUnsynchronised, ClockSync::kSynchronised}) {
    if (s == to_string(c)) return c;
  }
  return std::nullopt;
}

std::optional<EdgeState> edge_state_from_string(std::string_view s) {
  for (const auto& [state, name] : kEdgeStates) {
    if (name == s) return state;
  }
  return std::nullopt;
}

}  // namespace livemap
