#include "common/records/records_json.hpp"

namespace livemap {
namespace {

double seconds(Duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

nlohmann::json to_json(const ObjectState& r) {
  nlohmann::json j = {{"type", "ObjectState"},
          {"camera_id", r.camera_id},
          {"track_id", r.track_id},
          {"t_capture", r.t_capture.iso8601()},
          {"class", to_string(r.object_class)},
          {"position_in_site_m", {r.position_in_site_m.x, r.position_in_site_m.y, r.position_in_site_m.z}},
          {"velocity_in_site_mps", {r.velocity_in_site_mps.x, r.velocity_in_site_mps.y}},
          {"heading_deg", r.heading_deg},
          {"length_m", r.length_m},
          {"width_m", r.width_m},
          {"height_m", r.height_m},
          {"confidence", r.confidence},
          {"segment_id", r.segment_id}};
  if (r.position_sd) {
    j["position_sd_m"] = {{"major", r.position_sd->sd_major_m}, {"minor", r.position_sd->sd_minor_m}, {"bearing_deg", r.position_sd->bearing_deg}};
  }
  if (r.fix_gap_s > 0) j["fix_gap_s"] = r.fix_gap_s;
  return j;
}

nlohmann::json to_json(const SegmentObservation& r) {
  nlohmann::json by_class = nlohmann::json::object();
  for (std::size_t c = 0; c < kObjectClassCount; ++c) {
    if (r.counts_by_class[c] > 0) by_class[to_string(static_cast<ObjectClass>(c))] = r.counts_by_class[c];
  }
  return {{"type", "SegmentObservation"},
          {"camera_id", r.camera_id},
          {"segment_id", r.segment_id},
          {"seq", r.seq},
          {"window_start", r.window_start.iso8601()},
          {"window_s", seconds(r.window)},
          {"count", r.count},
          {"counts_by_class", by_class},
          {"flow_vph", r.flow_vph},
          {"speed_mean_mps", r.speed_mean_mps},
          {"speed_sd_mps", r.speed_sd_mps},
          {"density_vpkm", r.density_vpkm},
          {"occupancy", r.occupancy},
          {"samples", r.samples}};
}

nlohmann::json to_json(const MovableObjectEvent& r) {
  nlohmann::json footprint = nlohmann::json::array();
  for (const auto& p : r.footprint_in_site_m) footprint.push_back({p.x, p.y});
  return {{"type", "MovableObjectEvent"},
          {"camera_id", r.camera_id},
          {"object_id", r.object_id},
          {"seq", r.seq},
          {"kind", r.kind == MovableEventKind::kAppeared ? "appeared" : "removed"},
          {"class", to_string(r.object_class)},
          {"t_event", r.t_event.iso8601()},
          {"t_first_seen", r.t_first_seen.iso8601()},
          {"t_last_seen", r.t_last_seen.iso8601()},
          {"footprint_in_site_m", footprint}};
}

nlohmann::json to_json(const SkyObservation& r) {
  nlohmann::json samples = nlohmann::json::array();
  for (const auto& s : r.samples) samples.push_back({{"position_in_site_m", {s.position_in_site_m.x, s.position_in_site_m.y}}, {"density", s.density}});
  return {{"type", "SkyObservation"},
          {"camera_id", r.camera_id},
          {"seq", r.seq},
          {"window_start", r.window_start.iso8601()},
          {"window_s", seconds(r.window)},
          {"cloud_fraction", r.cloud_fraction},
          {"cloud_base_m", r.cloud_base_m},
          {"cloud_velocity_mps", {r.cloud_velocity_mps.x, r.cloud_velocity_mps.y}},
          {"samples", samples}};
}

}  // namespace livemap
