#include "hub/api/api.hpp"

#include "common/core/version.hpp"

namespace livemap::hub {

using nlohmann::json;

nlohmann::json camera_json(const CameraView& v) {
  json j{{"id", v.camera.id},
         {"name", v.camera.name},
         {"role", v.camera.role == config::CameraRole::kSky ? "sky" : "street"},
         {"online", v.online}};
  if (v.health) {
    const EdgeHealth& h = *v.health;
    j["state"] = to_string(h.state);
    j["fps"] = h.fps;
    j["frames_total"] = h.frames_total;
    j["drops_total"] = h.drops_total;
    j["uptime_s"] = h.uptime_s;
    j["temperature_c"] = h.temperature_c ? json(*h.temperature_c) : json(nullptr);
    j["tamper"] = h.tamper;
    j["outbox_depth"] = h.outbox_depth;
    j["source_reconnects"] = h.source_reconnects;
    j["software_version"] = h.software_version;
    j["board"] = h.board;
    j["last_sent"] = h.t_sent.iso8601();
  } else {
    j["state"] = nullptr;
    j["fps"] = nullptr;
  }
  j["last_heartbeat"] = v.t_last_heartbeat ? json(v.t_last_heartbeat->iso8601()) : json(nullptr);
  j["last_heartbeat_ms"] = v.t_last_heartbeat ? json(v.t_last_heartbeat->ms()) : json(nullptr);
  return j;
}

void add_api_routes(http::Router& router, const ApiContext& ctx) {
  router.add("GET", "/healthz", [ctx](const http::Request&) {
    const StoreStats s = ctx.store.stats();
    http::Response r;
    r.body = json{{"status", "ok"},
                  {"version", kVersion},
                  {"revision", kGitRevision},
                  {"store", {{"queue_depth", s.queue_depth}, {"committed", s.committed}, {"failed", s.failed}}},
                  {"time", ctx.clock.utc_now().iso8601()}}
                 .dump();
    return r;
  });

  router.add("GET", "/api/v1/cameras", [ctx](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "/api/v1/cameras takes no query parameters");
    json cams = json::array();
    for (const CameraView& v : ctx.cameras.snapshot(ctx.clock.mono_now())) cams.push_back(camera_json(v));
    http::Response r;
    r.body = json{{"cameras", cams}, {"time", ctx.clock.utc_now().iso8601()}}.dump();
    return r;
  });

  router.add("GET", "/api/v1/cameras/{id}", [ctx](const http::Request& req) {
    const std::string& id = req.params.at("id");
    for (const CameraView& v : ctx.cameras.snapshot(ctx.clock.mono_now())) {
      if (v.camera.id == id) {
        http::Response r;
        r.body = camera_json(v).dump();
        return r;
      }
    }
    return http::error_response(404, "no camera \"" + id + "\" in the registry");
  });
}

}  // namespace livemap::hub
