#include "common/records/records.hpp"

#include <algorithm>
#include <cmath>

namespace livemap {

ErrorEllipse error_ellipse(double cxx, double cxy, double cyy) {
  // Eigen decomposition of the symmetric 2x2 matrix in closed form.
  const double mean = 0.5 * (cxx + cyy);
  const double half_diff = 0.5 * (cxx - cyy);
  const double r = std::hypot(half_diff, cxy);
  const double l1 = std::max(0.0, mean + r), l2 = std::max(0.0, mean - r);
  // The major axis' angle from east, counter-clockwise; as a bearing from north, clockwise.
  const double angle = 0.5 * std::atan2(2.0 * cxy, cxx - cyy);
  double bearing = 90.0 - angle * 180.0 / M_PI;
  bearing = std::fmod(std::fmod(bearing, 180.0) + 180.0, 180.0);
  return {std::sqrt(l1), std::sqrt(l2), bearing};
}

std::array<double, 3> covariance(const ErrorEllipse& e) {
  const double angle = (90.0 - e.bearing_deg) * M_PI / 180.0;  // from east, counter-clockwise
  const double c = std::cos(angle), s = std::sin(angle);
  const double a = e.sd_major_m * e.sd_major_m, b = e.sd_minor_m * e.sd_minor_m;
  return {a * c * c + b * s * s, (a - b) * c * s, a * s * s + b * c * c};
}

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
