#include "hub/api/api.hpp"
#include "hub/api/ngsi_ld.hpp"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <condition_variable>
#include <ctime>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <zlib.h>

#include "common/core/log.hpp"
#include "common/core/version.hpp"

namespace livemap::hub {

using nlohmann::json;

namespace {

json lonlat_json(const Eigen::Vector2d& ll) {
  // 7 decimals: about a centimetre, and no more digits than the data has.
  return json::array({std::round(ll.x() * 1e7) / 1e7, std::round(ll.y() * 1e7) / 1e7});
}

// Rounds to a decimal step (0.1, 0.01, ...) so that the JSON shows the digits meant.
double round_to(double v, double step) {
  const double inv = std::round(1.0 / step);
  return std::round(v * inv) / inv;
}

std::string hex64(uint64_t v) { return fmt::format("{:016x}", v); }

http::Response json_response(const json& j, int status = 200) {
  http::Response r;
  r.status = status;
  r.body = j.dump();
  return r;
}

bool accepts_gzip(const http::Request& req) {
  const auto enc = req.header("accept-encoding");
  return enc && enc->find("gzip") != std::string::npos;
}

// Rejects query parameters a route does not know: a typo must not silently mean "default".
std::optional<http::Response> unknown_params(const http::Request& req, std::initializer_list<const char*> known) {
  for (const auto& [k, v] : req.query) {
    bool ok = false;
    for (const char* name : known) ok |= k == name;
    if (!ok) return http::error_response(400, fmt::format("unknown query parameter \"{}\" for {}", k, req.path));
  }
  return std::nullopt;
}

}  // namespace

Result<UtcTime> parse_time(const std::string& text) {
  auto bad = [&] {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("\"{}\" is neither an RFC 3339 UTC time (2026-12-13T20:00:00Z) nor epoch milliseconds", text));
  };
  if (text.empty() || text.size() > 40) return bad();
  if (text.find_first_not_of("0123456789") == std::string::npos) {
    if (text.size() > 15) return bad();
    return UtcTime::from_ms(std::stoll(text));
  }
  std::tm tm{};
  int consumed = 0;
  if (std::sscanf(text.c_str(), "%4d-%2d-%2dT%2d:%2d:%2d%n", &tm.tm_year, &tm.tm_mon, &tm.tm_mday, &tm.tm_hour, &tm.tm_min,
                  &tm.tm_sec, &consumed) != 6 || consumed != 19) {
    return bad();
  }
  if (tm.tm_mon < 1 || tm.tm_mon > 12 || tm.tm_mday < 1 || tm.tm_mday > 31 || tm.tm_hour > 23 || tm.tm_min > 59 || tm.tm_sec > 60) {
    return bad();
  }
  tm.tm_year -= 1900;
  tm.tm_mon -= 1;
  int64_t ms = static_cast<int64_t>(timegm(&tm)) * 1000;
  std::string rest = text.substr(19);
  if (!rest.empty() && rest[0] == '.') {
    std::size_t i = 1;
    int64_t frac = 0, scale = 1000;
    while (i < rest.size() && std::isdigit(static_cast<unsigned char>(rest[i]))) {
      if (scale > 1) {
        scale /= 10;
        frac += (rest[i] - '0') * scale;
      }
      ++i;
    }
    if (i == 1) return bad();
    ms += frac;
    rest = rest.substr(i);
  }
  if (rest == "Z" || rest == "z" || rest == "+00:00") return UtcTime::from_ms(ms);
  int oh = 0, om = 0;
  char sign = 0;
  if (rest.size() == 6 && std::sscanf(rest.c_str(), "%c%2d:%2d", &sign, &oh, &om) == 3 && (sign == '+' || sign == '-') && oh < 24 && om < 60) {
    const int64_t offset = (oh * 60 + om) * 60'000;
    return UtcTime::from_ms(sign == '+' ? ms - offset : ms + offset);
  }
  return bad();
}

std::string gzip(const std::string& data) {
  // Bodies are compressed once per rebuild and sent to every client until the next, so bytes
  // on the wire (and through TLS) cost more than compression time: the best compression while
  // a body compresses within about the 100 ms between rebuilds (4 MiB of GeoJSON, 1 000
  // segments being 0.6 MiB), the default level above. `livemap-bench api --tls`: /api/v1/segments
  // at 10 000-11 900 requests/s with level 1, 14 400-15 100 with level 9.
  constexpr std::size_t kBestUpTo = 4u << 20;
  z_stream z{};
  deflateInit2(&z, data.size() <= kBestUpTo ? Z_BEST_COMPRESSION : Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
  std::string out(deflateBound(&z, data.size()) + 32, '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  z.avail_in = static_cast<uInt>(data.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  deflate(&z, Z_FINISH);
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

// A camera's geometry (its CameraInfo): the pose, the field of view and the ground coverage
// as a GeoJSON polygon in WGS84 (and the ring in the site frame).
json camera_geometry_json(const CameraView& v, const geometry::SiteProjection* projection) {
  if (!v.info) return nullptr;
  const CameraInfo& c = *v.info;
  json pose = nullptr;
  if (c.pose) {
    const Vec3& p = c.pose->position_in_site_m;
    pose = {{"position_site_m", {round_to(p.x, 0.001), round_to(p.y, 0.001), round_to(p.z, 0.001)}},
            {"yaw_deg", round_to(c.pose->yaw_deg, 0.01)},
            {"pitch_deg", round_to(c.pose->pitch_deg, 0.01)},
            {"roll_deg", round_to(c.pose->roll_deg, 0.01)}};
    if (projection) {
      if (auto ll = projection->to_lonlat({p.x, p.y})) pose["position"] = lonlat_json(*ll);
    }
  }
  json site = json::array(), ring = json::array();
  for (const Vec2& q : c.coverage_in_site_m) {
    site.push_back({round_to(q.x, 0.001), round_to(q.y, 0.001)});
    if (projection) {
      if (auto ll = projection->to_lonlat({q.x, q.y})) ring.push_back(lonlat_json(*ll));
    }
  }
  json coverage = nullptr;
  if (ring.size() >= 3 && ring.size() == c.coverage_in_site_m.size()) {
    ring.push_back(ring.front());  // GeoJSON closes its rings
    coverage = {{"type", "Polygon"}, {"coordinates", json::array({ring})}};
  }
  return json{{"pose", pose},
              {"hfov_deg", round_to(c.hfov_deg, 0.01)},
              {"vfov_deg", round_to(c.vfov_deg, 0.01)},
              {"image_px", {c.width_px, c.height_px}},
              {"fps", round_to(c.fps, 0.001)},
              {"geometry_hash", hex64(c.geometry_hash)},
              {"coverage_area_m2", round_to(c.coverage_area_m2, 1)},
              {"coverage", coverage},
              {"coverage_site_m", site},
              {"sent", c.t_sent.iso8601()},
              {"received", v.t_info_received ? json(v.t_info_received->iso8601()) : json(nullptr)}};
}

json camera_json(const CameraView& v, const geometry::SiteProjection* projection) {
  json j{{"id", v.camera.id},
         {"name", v.camera.name},
         {"role", v.camera.role == config::CameraRole::kSky ? "sky" : "street"},
         {"online", v.online}};
  j["position"] = nullptr;
  if (projection && v.camera.position_in_site.size() == 2) {
    if (auto ll = projection->to_lonlat({v.camera.position_in_site[0], v.camera.position_in_site[1]})) j["position"] = lonlat_json(*ll);
  }
  if (v.health) {
    const EdgeHealth& h = *v.health;
    j["state"] = to_string(h.state);
    j["fps"] = h.fps;
    j["frames_total"] = h.frames_total;
    j["drops_total"] = h.drops_total;
    j["uptime_s"] = h.uptime_s;
    j["temperature_c"] = h.temperature_c ? json(*h.temperature_c) : json(nullptr);
    j["tamper"] = h.tamper;
    j["tamper_changed"] = h.tamper_changed ? json(h.tamper_changed->iso8601()) : json(nullptr);
    j["tamper_events"] = h.tamper_events;
    j["illuminator_on"] = h.illuminator_on;
    j["hub_outages"] = h.hub_outages;
    j["last_outage_s"] = h.last_outage_s;
    j["outbox_depth"] = h.outbox_depth;
    j["last_seq"] = h.last_seq;
    j["source_reconnects"] = h.source_reconnects;
    j["software_version"] = h.software_version;
    j["board"] = h.board;
    j["last_sent"] = h.t_sent.iso8601();
  } else {
    j["state"] = nullptr;
    j["fps"] = nullptr;
    j["outbox_depth"] = nullptr;
  }
  j["clock"] = {{"offset_s", v.clock.offset_ms ? json(static_cast<double>(*v.clock.offset_ms) / 1000.0) : json(nullptr)},
                {"fault", v.clock.fault},
                {"steps", v.clock.steps},
                {"sync", v.health ? to_string(v.health->clock_sync) : "unknown"},
                {"max_error_ms", v.health ? json(v.health->clock_max_error_ms) : json(nullptr)}};
  j["last_heartbeat"] = v.t_last_heartbeat ? json(v.t_last_heartbeat->iso8601()) : json(nullptr);
  j["last_heartbeat_ms"] = v.t_last_heartbeat ? json(v.t_last_heartbeat->ms()) : json(nullptr);
  j["geometry"] = camera_geometry_json(v, projection);
  return j;
}

// The window's flow split by the classes counted (per hour): persons and vehicles apart.
json flow_by_class(const SegmentState& s) {
  json j = json::object();
  if (s.count == 0) return j;
  for (std::size_t c = 0; c < kObjectClassCount; ++c) {
    if (s.counts_by_class[c] == 0) continue;
    j[to_string(static_cast<ObjectClass>(c))] = round_to(s.flow_vph * static_cast<double>(s.counts_by_class[c]) / static_cast<double>(s.count), 0.1);
  }
  return j;
}

json segment_state_json(const SegmentState& s, UtcTime now, int floor_k) {
  json j{{"status", "observed"},
         {"flow_vph", round_to(s.flow_vph, 0.1)},
         {"flow_sd_vph", round_to(s.flow_sd_vph, 0.1)},
         {"speed_mps", round_to(s.speed_mps, 0.01)},
         {"speed_kmh", round_to(s.speed_mps * 3.6, 0.1)},
         {"speed_sd_mps", round_to(s.speed_sd_mps, 0.01)},
         {"density_vpkm", round_to(s.density_vpkm, 0.01)},
         {"occupancy", round_to(s.occupancy, 0.001)},
         {"count", s.count},
         {"flow_by_class", flow_by_class(s)},
         {"samples", s.samples},
         {"cameras", s.cameras},
         {"count_camera", s.count_camera.empty() ? json(nullptr) : json(s.count_camera)},
         {"window_start", s.window_start.iso8601()},
         {"window_start_ms", s.window_start.ms()},
         {"window_s", std::chrono::duration<double>(s.window).count()},
         {"updated", s.t_updated.iso8601()},
         {"age_s", round_to(std::chrono::duration<double>(now - s.t_updated).count(), 0.1)}};
  if (below_floor(s.count, floor_k)) {
    // "Fewer than k": every figure a count could be read back from is withheld.
    for (const char* k : {"count", "flow_by_class", "flow_vph", "flow_sd_vph", "speed_mps", "speed_kmh", "speed_sd_mps", "density_vpkm", "occupancy", "samples"}) {
      j[k] = nullptr;
    }
    j["count_below"] = floor_k;
  }
  return j;
}

json traffic_json(const infer::SegmentEstimate& e, UtcTime t, int floor_k) {
  // A flow under k objects a minute could be a count of one or two: withheld like one.
  if (floor_k > 0 && e.flow_vph > 0 && e.flow_vph < 60.0 * floor_k) {
    json j{{"flow_vph", nullptr}, {"flow_below_vph", 60 * floor_k}, {"flow_sd_vph", nullptr}, {"speed_mps", nullptr},
           {"speed_sd_mps", nullptr}, {"source", e.observed ? "observed" : "inferred"}, {"t", t.iso8601()}};
    if (e.stale) j["stale"] = true;
    return j;
  }
  json j{{"flow_vph", round_to(e.flow_vph, 0.1)},   {"flow_sd_vph", round_to(e.flow_sd_vph, 0.1)},
         {"speed_mps", round_to(e.speed_mps, 0.01)}, {"speed_sd_mps", round_to(e.speed_sd_mps, 0.01)},
         {"source", e.observed ? "observed" : "inferred"}, {"t", t.iso8601()}};
  // A federated city's segment whose district hub is silent: inferred without its cameras.
  if (e.stale) j["stale"] = true;
  return j;
}

json segment_feature(const RoadSegment& seg, const SegmentState* state, UtcTime now, const infer::SegmentEstimate* estimate,
                     UtcTime estimate_t, int floor_k) {
  json coords = json::array();
  for (const auto& p : seg.geometry) coords.push_back(json::array({p.lon, p.lat}));
  json props{{"id", seg.id}, {"name", seg.name}, {"from", seg.from_node}, {"to", seg.to_node},
             {"length_m", round_to(seg.length_m, 0.1)}, {"lanes", seg.lanes}, {"oneway", seg.oneway},
             {"mode", to_string(seg.mode)}, {"flow_unit", flow_unit(seg.mode)}};
  if (state) {
    props.update(segment_state_json(*state, now, floor_k));
  } else {
    props["status"] = estimate ? "inferred" : "unobserved";
  }
  if (estimate) props["traffic"] = traffic_json(*estimate, estimate_t, floor_k);
  return json{{"type", "Feature"}, {"id", seg.id}, {"geometry", {{"type", "LineString"}, {"coordinates", coords}}}, {"properties", props}};
}

namespace {

// JSON text straight into a string, for the documents written for every live object at every
// stream period and /api/v1/objects request: nlohmann's DOM costs a map node and an allocation
// per field, which at city load was most of the hub's CPU (livemap-bench capacity).
void append_escaped(std::string& out, std::string_view v) {
  out += '"';
  for (const char ch : v) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20) {
      fmt::format_to(std::back_inserter(out), "\\u{:04x}", c);
    } else {
      out += ch;
    }
  }
  out += '"';
}

void append_number(std::string& out, double v) {
  if (std::isfinite(v)) {
    fmt::format_to(std::back_inserter(out), "{}", v);  // shortest round-trip form
  } else {
    out += "null";
  }
}

void append_strings(std::string& out, const std::vector<std::string>& v) {
  out += '[';
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) out += ',';
    append_escaped(out, v[i]);
  }
  out += ']';
}

}  // namespace

void append_object_feature(std::string& out, const LiveFused& f) {
  const fusion::FusedObject& o = f.object;
  const ErrorEllipse sd = error_ellipse(o.covariance(0, 0), o.covariance(0, 1), o.covariance(1, 1));
  out += R"({"type":"Feature","id":")";
  out += hex64(o.id);
  out += R"(","geometry":{"type":"Point","coordinates":[)";
  append_number(out, std::round(f.lon * 1e7) / 1e7);  // 7 decimals: about a centimetre
  out += ',';
  append_number(out, std::round(f.lat * 1e7) / 1e7);
  out += R"(]},"properties":{"cameras":)";
  append_strings(out, o.cameras);
  out += R"(,"cameras_expected":)";
  append_strings(out, o.cameras_expected);
  out += R"(,"class":")";
  out += to_string(o.object_class);
  const std::pair<const char*, double> numbers[] = {
      {R"(","speed_mps":)", round_to(o.velocity.norm(), 0.01)}, {R"(,"heading_deg":)", round_to(o.heading_deg, 0.1)},
      {R"(,"length_m":)", round_to(o.length_m, 0.01)},          {R"(,"width_m":)", round_to(o.width_m, 0.01)},
      {R"(,"height_m":)", round_to(o.height_m, 0.01)},          {R"(,"confidence":)", round_to(o.confidence, 0.01)},
      {R"(,"position_sd_m":{"major":)", round_to(sd.sd_major_m, 0.01)}, {R"(,"minor":)", round_to(sd.sd_minor_m, 0.01)},
      {R"(,"bearing_deg":)", round_to(sd.bearing_deg, 0.1)}};
  for (const auto& [key, v] : numbers) {
    out += key;
    append_number(out, v);
  }
  out += R"(},"segment":)";
  if (o.segment_id.empty()) {
    out += "null";
  } else {
    append_escaped(out, o.segment_id);
  }
  out += R"(,"t":")";
  out += o.t.iso8601();
  out += R"(","first_seen":")";
  out += o.t_first.iso8601();
  out += R"("}})";
}

json camera_check_json(const fusion::CameraCheck& c) {
  return json{{"co_observations", c.pairs},
              {"estimated", c.estimated},
              {"clock_offset_ms", round_to(c.clock_offset_ms, 0.1)},
              {"clock_offset_sd_ms", round_to(c.clock_offset_sd_ms, 0.1)},
              {"bias_m", {round_to(c.bias_m.x(), 0.001), round_to(c.bias_m.y(), 0.001)}},
              {"bias_sd_m", round_to(c.bias_sd_m, 0.001)},
              {"offset_flagged", c.offset_flagged},
              {"bias_flagged", c.bias_flagged}};
}

std::map<std::string, SegmentState> segment_states(const LiveMap& live) {
  std::map<std::string, SegmentState> states;
  for (auto& s : live.segments()) states.emplace(s.segment_id, std::move(s));
  return states;
}

json segment_features(const RoadGraph& graph, const std::map<std::string, SegmentState>& states, const TrafficSnapshot* traffic, UtcTime now,
                      int floor_k) {
  json features = json::array();
  for (const RoadSegment& seg : graph.segments()) {
    auto it = states.find(seg.id);
    features.push_back(segment_feature(seg, it == states.end() ? nullptr : &it->second, now, traffic ? traffic->find(seg.id) : nullptr,
                                       traffic ? traffic->t : UtcTime{}, floor_k));
  }
  // Observed segments the graph does not know (no graph configured): no geometry.
  for (const auto& [id, s] : states) {
    if (graph.find(id)) continue;
    json props = segment_state_json(s, now, floor_k);
    props["id"] = id;
    features.push_back(json{{"type", "Feature"}, {"id", id}, {"geometry", nullptr}, {"properties", props}});
  }
  return features;
}

std::string stream_message(const LiveChanges& changes, UtcTime now) {
  std::string out;
  out.reserve(256 + 480 * changes.objects.size() + 20 * changes.objects_gone.size() + 300 * changes.segments.size());
  out += R"({"type":"update","t":")";
  out += now.iso8601();
  fmt::format_to(std::back_inserter(out), R"(","t_ms":{},"segments":[)", now.ms());
  for (std::size_t i = 0; i < changes.segments.size(); ++i) {
    const SegmentState& s = changes.segments[i];
    json j = segment_state_json(s, now);
    j["id"] = s.segment_id;
    if (i) out += ',';
    out += j.dump();
  }
  out += R"(],"objects":[)";
  for (std::size_t i = 0; i < changes.objects.size(); ++i) {
    if (i) out += ',';
    append_object_feature(out, changes.objects[i]);
  }
  out += R"(],"objects_gone":[)";
  for (std::size_t i = 0; i < changes.objects_gone.size(); ++i) {
    if (i) out += ',';
    out += '"';
    out += hex64(changes.objects_gone[i]);
    out += '"';
  }
  out += "]}";
  return out;
}

namespace {

// The segments FeatureCollection, rebuilt when the live map changed and at most every 100 ms,
// kept plain and gzipped so requests only point at shared buffers. One request rebuilds it,
// outside the lock; meanwhile the others are served the previous buffers (only the very first
// build is waited for): a rebuild of a city's segments takes tens of milliseconds, and every
// request waiting on it was the API's p99.
class SegmentsCache {
 public:
  explicit SegmentsCache(const ApiContext& ctx) : ctx_(ctx) {}

  // The exact representation, or the one with the aggregation floor applied.
  std::pair<std::shared_ptr<const std::string>, std::shared_ptr<const std::string>> get(bool floored) {
    std::unique_lock lock(mu_);
    // Rebuilt when the live map or the traffic snapshot changed.
    const uint64_t version = ctx_.live.version();
    auto snapshot = ctx_.traffic ? ctx_.traffic->latest() : nullptr;
    const MonoTime now = ctx_.clock.mono_now();
    const bool changed = version != version_ || snapshot != traffic_;
    const bool due = !built_.plain || (changed && now - built_at_ > std::chrono::milliseconds(100)) || now - built_at_ > std::chrono::seconds(5);
    if (due && !building_) {
      building_ = true;
      lock.unlock();
      Buffers fresh;
      try {
        fresh = build(snapshot);
      } catch (...) {
        lock.lock();
        building_ = false;
        ready_.notify_all();
        throw;
      }
      lock.lock();
      built_ = std::move(fresh);
      version_ = version;
      traffic_ = std::move(snapshot);
      built_at_ = now;
      building_ = false;
      ready_.notify_all();
    } else if (!built_.plain) {
      ready_.wait(lock, [&] { return built_.plain != nullptr || !building_; });
      if (!built_.plain) {
        lock.unlock();
        return get(floored);  // the first build failed: this request tries again
      }
    }
    return floored ? std::pair{built_.floored_plain, built_.floored_gz} : std::pair{built_.plain, built_.gz};
  }

 private:
  struct Buffers {
    std::shared_ptr<const std::string> plain, gz, floored_plain, floored_gz;
  };
  Buffers build(const std::shared_ptr<const TrafficSnapshot>& traffic) const {
    const UtcTime now = ctx_.clock.utc_now();
    const auto states = segment_states(ctx_.live);
    auto one = [&](int floor_k) {
      return std::make_shared<const std::string>(
          json{{"type", "FeatureCollection"}, {"features", segment_features(ctx_.graph, states, traffic.get(), now, floor_k)},
               {"generated", now.iso8601()}}
              .dump());
    };
    Buffers b;
    b.plain = one(0);
    b.gz = std::make_shared<const std::string>(gzip(*b.plain));
    b.floored_plain = ctx_.min_count > 0 ? one(ctx_.min_count) : b.plain;
    b.floored_gz = ctx_.min_count > 0 ? std::make_shared<const std::string>(gzip(*b.floored_plain)) : b.gz;
    return b;
  }

  const ApiContext& ctx_;
  std::mutex mu_;
  std::condition_variable ready_;
  bool building_ = false;
  uint64_t version_ = 0;
  std::shared_ptr<const TrafficSnapshot> traffic_;
  MonoTime built_at_{};
  Buffers built_;
};

// The floor for this caller: readers of individual objects see the exact windows anyway.
int floor_for(const ApiContext& ctx, const http::Request& req) { return req.caller.scope >= http::Scope::kObjects ? 0 : ctx.min_count; }

const char* content_type_for(const std::filesystem::path& p) {
  const std::string ext = p.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json" || ext == ".map") return "application/json";
  if (ext == ".png") return "image/png";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".woff2") return "font/woff2";
  return "application/octet-stream";
}

http::Response static_file(const std::filesystem::path& root, const std::string& rel) {
  if (root.empty()) return http::error_response(404, "this hub has no map page (http.web_root is not built)");
  for (const auto& part : std::filesystem::path(rel)) {
    const std::string s = part.string();
    if (s == ".." || (!s.empty() && s[0] == '.')) return http::error_response(404, "no such file: " + rel);
  }
  std::error_code ec;
  const auto base = std::filesystem::weakly_canonical(root, ec);
  const auto file = std::filesystem::weakly_canonical(root / rel, ec);
  if (ec || file.string().rfind(base.string(), 0) != 0 || !std::filesystem::is_regular_file(file)) {
    return http::error_response(404, "no such file: " + rel);
  }
  std::ifstream in(file, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  http::Response r;
  r.content_type = content_type_for(file);
  r.body = ss.str();
  r.headers.emplace_back("Cache-Control", rel == "index.html" ? "no-cache" : "public, max-age=3600");
  r.headers.emplace_back("X-Content-Type-Options", "nosniff");
  return r;
}

Result<std::array<double, 4>> parse_bbox(const std::string& text) {
  std::array<double, 4> b{};
  std::stringstream ss(text);
  std::string part;
  std::size_t n = 0;
  while (std::getline(ss, part, ',')) {
    if (n == 4) return make_error(ErrorCode::kInvalidArgument, "bbox has more than 4 numbers");
    char* end = nullptr;
    b[n] = std::strtod(part.c_str(), &end);
    if (part.empty() || *end != '\0' || !std::isfinite(b[n])) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("bbox value \"{}\" is not a number", part));
    }
    ++n;
  }
  if (n != 4) return make_error(ErrorCode::kInvalidArgument, "bbox needs min_lon,min_lat,max_lon,max_lat");
  if (b[0] >= b[2] || b[1] >= b[3]) return make_error(ErrorCode::kInvalidArgument, "bbox minimum must be below its maximum");
  if (b[0] < -180 || b[2] > 180 || b[1] < -90 || b[3] > 90) return make_error(ErrorCode::kInvalidArgument, "bbox is not WGS84 lon/lat");
  return b;
}

double bbox_km2(const std::array<double, 4>& b) {
  const double mid = (b[1] + b[3]) / 2 * M_PI / 180;
  return (b[2] - b[0]) * 111.32 * std::cos(mid) * (b[3] - b[1]) * 110.57;
}

Result<std::size_t> parse_count(const http::Request& req, const char* key, std::size_t def, std::size_t max) {
  auto it = req.query.find(key);
  if (it == req.query.end()) return def;
  const std::string& v = it->second;
  if (v.empty() || v.size() > 9 || v.find_first_not_of("0123456789") != std::string::npos) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("{}={} is not a non-negative integer", key, v));
  }
  const std::size_t n = std::stoul(v);
  if (n > max) return make_error(ErrorCode::kInvalidArgument, fmt::format("{}={} exceeds the limit of {}", key, v, max));
  return n;
}

}  // namespace

json cloud_field_json(const clouds::Field& f, const geometry::SiteProjection& projection, const config::SiteConfig& site) {
  const auto& g = f.grid;
  json corners = json::array();
  double west = 180, east = -180, south = 90, north = -90;
  for (auto [x, y] : {std::pair{g.x0_m, g.y0_m + g.height * g.cell_m}, std::pair{g.x0_m + g.width * g.cell_m, g.y0_m + g.height * g.cell_m},
                      std::pair{g.x0_m + g.width * g.cell_m, g.y0_m}, std::pair{g.x0_m, g.y0_m}}) {
    if (auto ll = projection.to_lonlat({x, y})) {
      corners.push_back(lonlat_json(*ll));
      west = std::min(west, ll->x());
      east = std::max(east, ll->x());
      south = std::min(south, ll->y());
      north = std::max(north, ll->y());
    }
  }
  auto rounded = [](const std::vector<float>& v) {
    json a = json::array();
    for (float x : v) a.push_back(std::round(static_cast<double>(x) * 1000.0) / 1000.0);
    return a;
  };
  return {{"t", f.t.iso8601()},
          {"grid", {{"frame", "site"}, {"x0_m", g.x0_m}, {"y0_m", g.y0_m}, {"cell_m", g.cell_m}, {"width", g.width}, {"height", g.height},
                    {"rows", "north to south"}, {"crs_epsg", site.crs_epsg}, {"site_origin_in_crs", site.origin_in_crs},
                    {"corners_wgs84", corners}, {"bbox_wgs84", {west, south, east, north}}}},
          {"cameras", f.cameras},
          {"samples", f.samples},
          // null: no sky camera measured cloud motion (zero is what the field holds then).
          {"velocity_mps", f.velocity_mps.isZero() ? json(nullptr) : json::array({f.velocity_mps.x(), f.velocity_mps.y()})},
          {"cloud_cover", [&] {
             double sum = 0;
             for (float v : f.density) sum += v;
             return f.density.empty() ? 0.0 : std::round(sum / static_cast<double>(f.density.size()) * 1000.0) / 1000.0;
           }()},
          {"density", rounded(f.density)},
          {"sd", rounded(f.sd)}};
}

json district_cover_json(const clouds::Field& field, const clouds::District& d) {
  const clouds::DistrictCover c = clouds::district_cover(field, d);
  return json{{"name", d.name},
              {"cloud_cover", std::round(c.cover * 1000) / 1000},
              {"okta", std::clamp(static_cast<int>(std::lround(c.cover * 8)), 0, 8)},
              {"sd", std::round(c.sd * 1000) / 1000},
              {"cells", c.cells},
              {"t", field.t.iso8601()}};
}

std::string cloud_field_png(const clouds::Field& f, bool uncertainty) {
  // Slate-grey clouds whose opacity is the density (the map page has no satellite base to
  // show white clouds on), or, for the uncertainty layer, magenta whose opacity is the
  // standard deviation: an image overlay for the map.
  cv::Mat rgba(f.grid.height, f.grid.width, CV_8UC4);
  for (int r = 0; r < f.grid.height; ++r) {
    for (int c = 0; c < f.grid.width; ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * f.grid.width + c;
      const float v = uncertainty ? f.sd[i] : f.density[i];
      const auto a = static_cast<uint8_t>(std::lround(std::clamp(v, 0.0f, 1.0f) * 220.0f));
      rgba.at<cv::Vec4b>(r, c) = uncertainty ? cv::Vec4b(200, 40, 200, a) : cv::Vec4b(140, 120, 110, a);  // BGRA
    }
  }
  std::vector<uint8_t> png;
  cv::imencode(".png", rgba, png);
  return std::string(png.begin(), png.end());
}

std::vector<json> ngsi_entities(const ApiContext& ctx, int floor_k) {
  const auto states = segment_states(ctx.live);
  const auto snapshot = ctx.traffic ? ctx.traffic->latest() : nullptr;
  std::vector<json> out;
  std::set<std::string> done;
  for (const RoadSegment& seg : ctx.graph.segments()) {
    ngsi::SegmentTraffic t{.segment = &seg, .segment_id = seg.id};
    if (auto it = states.find(seg.id); it != states.end()) t.observed = &it->second;
    if (snapshot) {
      t.estimate = snapshot->find(seg.id);
      t.estimate_t = snapshot->t;
      t.estimate_period = snapshot->period;
    }
    done.insert(seg.id);
    if (!t.observed && !t.estimate) continue;
    out.push_back(ngsi::entity(t, floor_k));
  }
  for (const auto& [id, s] : states) {
    if (done.count(id)) continue;
    out.push_back(ngsi::entity({.segment = nullptr, .segment_id = id, .observed = &s}, floor_k));
  }
  return out;
}

namespace {

http::Response ngsi_problem(const ngsi::Problem& p) {
  http::Response r;
  r.status = p.status;
  r.content_type = "application/problem+json";
  r.body = p.body().dump();
  return r;
}

http::Response ngsi_response(std::vector<json> entities, const ngsi::Query& q, const std::string& media, bool single = false) {
  for (auto& e : entities) {
    e = ngsi::project(e, q.attrs);
    if (q.key_values) e = ngsi::key_values(e);
  }
  http::Response r;
  r.content_type = media;
  const json contexts = json::array({ngsi::kSdmContext, ngsi::kCoreContext});
  if (media == "application/geo+json") {
    // NGSI-LD's GeoJSON representation (§4.5.16): each entity a Feature of its location.
    json features = json::array();
    for (auto& e : entities) {
      json geometry = nullptr;
      if (e.contains("location")) geometry = q.key_values ? e["location"] : e["location"]["value"];
      const std::string id = e["id"];
      e.erase("id");
      features.push_back({{"id", id}, {"type", "Feature"}, {"geometry", geometry}, {"properties", std::move(e)}});
    }
    json body = single ? features.at(0) : json{{"type", "FeatureCollection"}, {"features", features}};
    body["@context"] = contexts;
    r.body = body.dump();
    return r;
  }
  if (media == "application/ld+json") {
    for (auto& e : entities) e["@context"] = contexts;
  } else {
    r.headers.emplace_back("Link", fmt::format("<{}>; rel=\"http://www.w3.org/ns/json-ld#context\"; type=\"application/ld+json\"", ngsi::kSdmContext));
  }
  r.body = single ? entities.at(0).dump() : json(entities).dump();
  return r;
}

}  // namespace

void add_api_routes(http::Router& router, const ApiContext& ctx_in, std::shared_ptr<http::Broadcaster> stream) {
  auto ctx = std::make_shared<ApiContext>(ctx_in);
  auto segments_cache = std::make_shared<SegmentsCache>(*ctx);
  add_scene_routes(router, ctx->scene);

  router.add("GET", "/healthz", [ctx](const http::Request&) {
    const StoreStats s = ctx->store.stats();
    // 503 while the store cannot write: a load balancer or monitor sees the hub is not
    // storing what it receives (the edges hold their records meanwhile).
    http::Response r = json_response(json{{"status", s.fault.empty() ? "ok" : "degraded"},
                                          {"hub", ctx->hub_id},
                                          {"version", kVersion},
                                          {"revision", kGitRevision},
                                          {"store", {{"queue_depth", s.queue_depth},
                                                     {"committed", s.committed},
                                                     {"failed", s.failed},
                                                     {"fault", s.fault.empty() ? json(nullptr) : json(s.fault)},
                                                     {"fault_for_s", s.fault_for_s}}},
                                          {"time", ctx->clock.utc_now().iso8601()}});
    if (!s.fault.empty()) r.status = 503;
    return r;
  }, {.scope = http::Scope::kOpen});

  router.add("GET", "/metrics", [ctx, stream](const http::Request&) {
    const auto cams = ctx->cameras.snapshot(ctx->clock.mono_now());
    http::Response r;
    r.content_type = "text/plain; version=0.0.4; charset=utf-8";
    r.body = ctx->metrics.render(ctx->ingest.counters(), ctx->store.stats(), stream.get(), cams,
                                 ctx->live.fused_objects().size(), ctx->live.segments().size(),
                                 ctx->live.objects_refused(),
                                 ctx->dds_unmatched_writers ? ctx->dds_unmatched_writers->load(std::memory_order_relaxed) : 0,
                                 ctx->live.objects_over_age(), ctx->extra_metrics ? ctx->extra_metrics() : std::vector<MetricSample>{});
    return r;
  });

  // A camera with its fusion checks (clock offset and position bias against the others).
  auto camera_with_checks = [ctx](const CameraView& v, const std::map<std::string, fusion::CameraCheck>& checks,
                                  const std::map<std::string, fusion::CameraInputStats>& input,
                                  const std::map<std::string, fusion::CoverageCheck>& coverage) {
    json j = camera_json(v, &ctx->projection);
    auto c = checks.find(v.camera.id);
    auto in = input.find(v.camera.id);
    auto cov = coverage.find(v.camera.id);
    if (c == checks.end() && in == input.end() && cov == coverage.end()) {
      j["fusion"] = nullptr;
      return j;
    }
    j["fusion"] = c != checks.end() ? camera_check_json(c->second) : json{{"co_observations", 0}, {"estimated", false}};
    if (in != input.end()) {
      j["fusion"]["refused_backwards"] = in->second.backwards;
      j["fusion"]["refused_duplicate_track_ids"] = in->second.duplicate_track_ids;
      j["fusion"]["refused_outside_coverage"] = in->second.outside_coverage;
      j["fusion"]["reassociated"] = in->second.reassociated;
    }
    // Of the objects other cameras see inside its coverage (over the check horizon), the
    // share it sees too; null until there is a second of such objects.
    const bool enough = cov != coverage.end() && cov->second.expected >= 1.0;
    j["fusion"]["coverage_recall"] = enough ? json(round_to(cov->second.seen / cov->second.expected, 0.001)) : json(nullptr);
    j["fusion"]["coverage_expected_s"] = cov != coverage.end() ? round_to(cov->second.expected, 0.1) : 0.0;
    return j;
  };
  auto checks_by_camera = [ctx] {
    std::map<std::string, fusion::CameraCheck> m;
    for (auto& c : ctx->live.camera_checks()) m.emplace(c.camera_id, std::move(c));
    return m;
  };
  router.add("GET", "/api/v1/cameras", [ctx, camera_with_checks, checks_by_camera](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "/api/v1/cameras takes no query parameters");
    const auto checks = checks_by_camera();
    const auto input = ctx->live.fusion_input_stats();
    const auto coverage = ctx->live.coverage_checks();
    json cams = json::array();
    for (const CameraView& v : ctx->cameras.snapshot(ctx->clock.mono_now())) cams.push_back(camera_with_checks(v, checks, input, coverage));
    return json_response(json{{"cameras", cams}, {"time", ctx->clock.utc_now().iso8601()}});
  });

  router.add("GET", "/api/v1/cameras/{id}", [ctx, camera_with_checks, checks_by_camera](const http::Request& req) {
    const std::string& id = req.params.at("id");
    for (const CameraView& v : ctx->cameras.snapshot(ctx->clock.mono_now())) {
      if (v.camera.id == id) {
        return json_response(camera_with_checks(v, checks_by_camera(), ctx->live.fusion_input_stats(), ctx->live.coverage_checks()));
      }
    }
    return http::error_response(404, "no camera \"" + id + "\" in the registry");
  });

  router.add("GET", "/api/v1/segments", [ctx, segments_cache](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "/api/v1/segments takes no query parameters");
    auto [plain, gz] = segments_cache->get(floor_for(*ctx, req) > 0);
    http::Response r;
    r.content_type = "application/geo+json";
    r.headers.emplace_back("Vary", "Accept-Encoding");
    if (accepts_gzip(req)) {
      r.shared_body = gz;
      r.headers.emplace_back("Content-Encoding", "gzip");
    } else {
      r.shared_body = plain;
    }
    return r;
  });

  router.add("GET", "/api/v1/segments/{id}", [ctx](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "this resource takes no query parameters");
    const std::string& id = req.params.at("id");
    const RoadSegment* seg = ctx->graph.find(id);
    auto state = ctx->live.segment(id);
    if (!seg && !state) return http::error_response(404, "no segment \"" + id + "\"");
    const int floor_k = floor_for(*ctx, req);
    http::Response r = json_response(seg ? segment_feature(*seg, state ? &*state : nullptr, ctx->clock.utc_now(), nullptr, {}, floor_k)
                                          : json{{"type", "Feature"}, {"id", id}, {"geometry", nullptr},
                                                 {"properties", segment_state_json(*state, ctx->clock.utc_now(), floor_k)}});
    r.content_type = "application/geo+json";
    return r;
  });

  router.add("GET", "/api/v1/segments/{id}/history", [ctx](const http::Request& req) {
    if (auto bad = unknown_params(req, {"from", "to", "step"})) return *bad;
    const std::string& id = req.params.at("id");
    const UtcTime now = ctx->clock.utc_now();
    UtcTime to = now, from = now - std::chrono::hours(1);
    if (auto it = req.query.find("to"); it != req.query.end()) {
      auto t = parse_time(it->second);
      if (!t) return http::error_response(400, "to: " + t.error().message);
      to = *t;
    }
    if (auto it = req.query.find("from"); it != req.query.end()) {
      auto t = parse_time(it->second);
      if (!t) return http::error_response(400, "from: " + t.error().message);
      from = *t;
    } else {
      from = to - std::chrono::hours(1);
    }
    if (from >= to) return http::error_response(400, "from must be before to");
    if (to - from > ctx->limits.max_range) return http::error_response(400, "the time range is longer than 366 days");
    const double range_s = std::chrono::duration<double>(to - from).count();
    // step: "raw", or seconds (a multiple of 60); default by range.
    SeriesSource source;
    Duration step{};
    std::string step_text = req.query.count("step") ? req.query.at("step") : "";
    if (step_text.empty()) step_text = range_s <= 6 * 3600 ? "60" : range_s <= 7 * 86400 ? "900" : "3600";
    if (step_text == "raw") {
      source = SeriesSource::kRaw;
      if (to - from > ctx->limits.max_raw_range) return http::error_response(400, "step=raw covers at most 6 hours; use a step of 60 s or more");
    } else {
      if (step_text.size() > 9 || step_text.find_first_not_of("0123456789") != std::string::npos) {
        return http::error_response(400, "step must be \"raw\" or a whole number of seconds");
      }
      const long long secs = std::stoll(step_text);
      if (secs < 60 || secs % 60 != 0) return http::error_response(400, "step must be a multiple of 60 seconds");
      step = std::chrono::seconds(secs);
      source = secs % 900 == 0 ? SeriesSource::kRollup15m : SeriesSource::kRollup1m;
      if (range_s / static_cast<double>(secs) > static_cast<double>(ctx->limits.max_points)) {
        return http::error_response(400, fmt::format("{} points of {} s exceed the limit of {}; use a larger step",
                                                     static_cast<long long>(range_s / static_cast<double>(secs)), secs, ctx->limits.max_points));
      }
    }
    if (!ctx->graph.find(id) && !ctx->live.segment(id) && !ctx->graph.empty()) return http::error_response(404, "no segment \"" + id + "\"");
    auto points = ctx->store.segment_series(id, from, to, source, step, ctx->limits.max_points + 1);
    if (!points) return http::error_response(503, "database: " + points.error().message);
    const bool truncated = points->size() > ctx->limits.max_points;
    if (truncated) points->resize(ctx->limits.max_points);
    json rows = json::array();
    const int floor_k = floor_for(*ctx, req);
    for (const auto& p : *points) {
      json row{{"t", p.t.iso8601()}, {"t_ms", p.t.ms()}, {"span_s", std::chrono::duration<double>(p.span).count()},
               {"observations", p.observations}, {"count", p.count}, {"flow_vph", round_to(p.flow_vph, 0.1)},
               {"speed_mps", round_to(p.speed_mean_mps, 0.01)}, {"speed_sd_mps", round_to(p.speed_sd_mps, 0.01)},
               {"density_vpkm", round_to(p.density_vpkm, 0.01)}, {"occupancy", round_to(p.occupancy, 0.001)},
               {"samples", p.samples}};
      if (below_floor(static_cast<uint32_t>(p.count), floor_k)) {
        for (const char* k : {"count", "flow_vph", "speed_mps", "speed_sd_mps", "density_vpkm", "occupancy", "samples"}) row[k] = nullptr;
        row["count_below"] = floor_k;
      }
      rows.push_back(std::move(row));
    }
    return json_response(json{{"segment", id}, {"from", from.iso8601()}, {"to", to.iso8601()}, {"source", to_string(source)},
                              {"step_s", source == SeriesSource::kRaw ? json("raw") : json(std::chrono::duration_cast<std::chrono::seconds>(step).count())},
                              {"truncated", truncated}, {"points", rows}});
  });

  router.add("GET", "/api/v1/objects", [ctx](const http::Request& req) {
    if (auto bad = unknown_params(req, {"bbox", "limit"})) return *bad;
    std::optional<std::array<double, 4>> bbox;
    if (auto it = req.query.find("bbox"); it != req.query.end()) {
      auto b = parse_bbox(it->second);
      if (!b) return http::error_response(400, "bbox: " + b.error().message);
      if (bbox_km2(*b) > ctx->limits.max_bbox_km2) {
        return http::error_response(400, fmt::format("bbox covers {:.0f} km², more than the limit of {:.0f} km²", bbox_km2(*b), ctx->limits.max_bbox_km2));
      }
      bbox = *b;
    }
    auto limit = parse_count(req, "limit", ctx->limits.max_objects, ctx->limits.max_objects);
    if (!limit) return http::error_response(400, limit.error().message);
    http::Response r;
    r.body = R"({"type":"FeatureCollection","features":[)";
    std::size_t n = 0;
    for (const LiveFused& o : ctx->live.fused_objects()) {
      if (bbox && (o.lon < (*bbox)[0] || o.lon > (*bbox)[2] || o.lat < (*bbox)[1] || o.lat > (*bbox)[3])) continue;
      if (n >= *limit) break;
      if (n++) r.body += ',';
      append_object_feature(r.body, o);
    }
    r.body += R"(],"generated":")" + ctx->clock.utc_now().iso8601() + "\"}";
    r.content_type = "application/geo+json";
    return r;
  }, {.scope = http::Scope::kObjects});

  router.add("GET", "/api/v1/movable-events", [ctx](const http::Request& req) {
    if (auto bad = unknown_params(req, {"from", "to", "limit"})) return *bad;
    const UtcTime now = ctx->clock.utc_now();
    UtcTime to = now, from = now - std::chrono::hours(24);
    for (auto [key, target] : {std::pair{"from", &from}, std::pair{"to", &to}}) {
      if (auto it = req.query.find(key); it != req.query.end()) {
        auto t = parse_time(it->second);
        if (!t) return http::error_response(400, std::string(key) + ": " + t.error().message);
        *target = *t;
      }
    }
    if (from >= to) return http::error_response(400, "from must be before to");
    auto limit = parse_count(req, "limit", 1000, 10'000);
    if (!limit) return http::error_response(400, limit.error().message);
    auto events = ctx->store.movable_events(from, to, *limit);
    if (!events) return http::error_response(503, "database: " + events.error().message);
    json features = json::array();
    for (const auto& e : *events) {
      json ring = json::array();
      for (const auto& p : e.footprint_in_site_m) {
        if (auto ll = ctx->projection.to_lonlat({p.x, p.y})) ring.push_back(lonlat_json(*ll));
      }
      json geometry = nullptr;
      if (ring.size() >= 3) {
        ring.push_back(ring.front());
        geometry = {{"type", "Polygon"}, {"coordinates", json::array({ring})}};
      } else if (ring.size() >= 1) {
        geometry = {{"type", "Point"}, {"coordinates", ring.front()}};
      }
      features.push_back({{"type", "Feature"}, {"id", e.camera_id + ":" + std::to_string(e.seq)}, {"geometry", geometry},
                          {"properties", {{"camera", e.camera_id}, {"object", hex64(e.object_id)},
                                          {"kind", e.kind == MovableEventKind::kRemoved ? "removed" : "appeared"},
                                          {"class", to_string(e.object_class)}, {"t_event", e.t_event.iso8601()},
                                          {"t_first_seen", e.t_first_seen.iso8601()}, {"t_last_seen", e.t_last_seen.iso8601()}}}});
    }
    http::Response r = json_response(json{{"type", "FeatureCollection"}, {"features", features}});
    r.content_type = "application/geo+json";
    return r;
  }, {.scope = http::Scope::kObjects});

  // NGSI-LD: TrafficFlowObserved entities of every segment observed or inferred (ngsi_ld.hpp).
  router.add("GET", "/ngsi-ld/v1/entities", [ctx](const http::Request& req) {
    const auto media = ngsi::negotiate(req.header("accept"));
    if (!media) return ngsi_problem({406, "about:blank", "Not Acceptable", "this provider answers application/json, application/ld+json or application/geo+json"});
    ngsi::Problem problem;
    auto q = ngsi::parse_query(req.query, ctx->limits.max_ngsi_limit, &problem);
    if (!q) return ngsi_problem(problem);
    // Other types are not held here: an empty result, as the standard says.
    const bool our_type = q->types.empty() || std::find(q->types.begin(), q->types.end(), ngsi::kType) != q->types.end() ||
                          std::find(q->types.begin(), q->types.end(), "https://uri.fiware.org/ns/data-models#TrafficFlowObserved") != q->types.end();
    std::vector<json> hits;
    std::size_t total = 0;
    if (our_type) {
      for (auto& e : ngsi_entities(*ctx, floor_for(*ctx, req))) {
        if (!ngsi::matches(*q, e)) continue;
        if (total++ < q->offset || hits.size() >= q->limit) continue;
        hits.push_back(std::move(e));
      }
    }
    http::Response r = ngsi_response(hits, *q, *media);
    if (q->count) r.headers.emplace_back("NGSILD-Results-Count", std::to_string(total));
    return r;
  });
  router.add("GET", "/ngsi-ld/v1/entities/{id}", [ctx](const http::Request& req) {
    const auto media = ngsi::negotiate(req.header("accept"));
    if (!media) return ngsi_problem({406, "about:blank", "Not Acceptable", "this provider answers application/json, application/ld+json or application/geo+json"});
    for (const auto& [k, v] : req.query) {
      if (k != "attrs" && k != "options" && k != "geoproperty" && k != "lang") return ngsi_problem(ngsi::bad_request("unknown query parameter \"" + k + "\""));
    }
    const std::string& id = req.params.at("id");
    if (id.rfind("urn:", 0) != 0) return ngsi_problem(ngsi::bad_request("\"" + id + "\" is not a URI (entity ids look like " + ngsi::kIdPrefix + "<segment>)"));
    std::map<std::string, std::string> params = req.query;
    params["id"] = id;
    ngsi::Problem problem;
    auto q = ngsi::parse_query(params, ctx->limits.max_ngsi_limit, &problem);
    if (!q) return ngsi_problem(problem);
    for (auto& e : ngsi_entities(*ctx, floor_for(*ctx, req))) {
      if (e["id"] != id) continue;
      if (!q->attrs.empty() && std::none_of(q->attrs.begin(), q->attrs.end(), [&](const std::string& a) { return e.contains(a); })) {
        return ngsi_problem(ngsi::not_found(id + " has none of the attributes asked for"));
      }
      return ngsi_response({std::move(e)}, *q, *media, true);
    }
    return ngsi_problem(ngsi::not_found("no entity " + id + " (ids are " + ngsi::kIdPrefix + "<segment id>)"));
  });
  router.add("GET", "/ngsi-ld/v1/types", [](const http::Request&) {
    http::Response r = json_response(json::array({ngsi::kType}));
    return r;
  });

  router.add("POST", "/api/v1/admin/log-level", [](const http::Request& req) {
    json body;
    try {
      body = json::parse(req.body);
    } catch (const json::exception&) {
      return http::error_response(400, "the body must be JSON like {\"level\": \"debug\"}");
    }
    if (!body.is_object() || !body.contains("level") || !body["level"].is_string()) {
      return http::error_response(400, "the body must be JSON like {\"level\": \"debug\"}");
    }
    const std::string level = body["level"].get<std::string>();
    if (!log::set_level(level)) return http::error_response(400, "unknown log level \"" + level + "\"");
    log::component("hub.api")->warn("log level set to {} through the admin API", level);
    return json_response(json{{"level", level}});
  }, {.scope = http::Scope::kAdmin});

  router.add("GET", "/api/v1/admin/database", [ctx](const http::Request&) {
    const StoreStats s = ctx->store.stats();
    json acks = json::object();
    for (const auto& [camera, seq] : ctx->store.acked_seqs()) acks[camera] = seq;
    return json_response(json{{"db_bytes", s.db_bytes}, {"queued", s.queued}, {"committed", s.committed}, {"failed", s.failed},
                              {"duplicates", s.duplicates}, {"lost_at_edge", s.lost_at_edge}, {"floors_held", s.floors_held}, {"batches", s.batches},
                              {"queue_depth", s.queue_depth}, {"retention_deleted", s.retention_deleted}, {"acked_seq", acks}});
  }, {.scope = http::Scope::kAdmin});

  // A federated hub's districts (city) or its exchange with the city (district).
  router.add("GET", "/api/v1/federation", [ctx](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "/api/v1/federation takes no query parameters");
    if (!ctx->federation) return http::error_response(404, "this hub is not federated (federation.role is none)");
    return json_response(ctx->federation());
  });

  // Inferred traffic of every road segment: the latest update, or the stored one at `at`.
  router.add("GET", "/api/v1/traffic", [ctx](const http::Request& req) {
    if (auto bad = unknown_params(req, {"at"})) return *bad;
    if (!ctx->traffic || ctx->graph.empty()) return http::error_response(404, "this hub has no road graph to infer traffic on");
    json segs = json::array();
    UtcTime t;
    json meta = json::object();
    if (auto it = req.query.find("at"); it != req.query.end()) {
      auto at = parse_time(it->second);
      if (!at) return http::error_response(400, "at: " + at.error().message);
      auto stored = ctx->store.traffic_state_at(*at);
      if (!stored) return http::error_response(503, "database: " + stored.error().message);
      if (!*stored) return http::error_response(404, "no traffic state stored at or before " + at->iso8601());
      t = (*stored)->t;
      for (const auto& r : (*stored)->segments) {
        json j = traffic_json({r.flow_vph, r.flow_sd_vph, r.speed_mps, r.speed_sd_mps, r.observed}, t, floor_for(*ctx, req));
        j["id"] = r.segment_id;
        segs.push_back(std::move(j));
      }
    } else {
      auto snap = ctx->traffic->latest();
      if (!snap) return http::error_response(404, "no traffic update yet");
      t = snap->t;
      for (std::size_t i = 0; i < snap->ids.size(); ++i) {
        json j = traffic_json(snap->segments[i], t, floor_for(*ctx, req));
        j["id"] = snap->ids[i];
        segs.push_back(std::move(j));
      }
      meta = json{{"observed", snap->observed}, {"solver", snap->solver}, {"update_ms", round_to(snap->update_ms, 0.01)}};
      const auto fit = ctx->traffic->last_fit();
      meta["model"] = json{{"history_windows", fit.points}, {"segments_with_profile", fit.segments_with_profile},
                           {"split_ratios", fit.split_ratios}};
    }
    json body{{"t", t.iso8601()}, {"segments", segs}};
    body.update(meta);
    return json_response(body);
  });

  router.add("GET", "/api/v1/clouds", [ctx](const http::Request& req) {
    if (auto bad = unknown_params(req, {"at", "format", "layer"})) return *bad;
    if (!ctx->clouds) return http::error_response(404, "this hub has no cloud field");
    const std::string format = req.query.count("format") ? req.query.at("format") : "json";
    const std::string layer = req.query.count("layer") ? req.query.at("layer") : "density";
    if (format != "json" && format != "png") return http::error_response(400, "format must be json or png");
    if (layer != "density" && layer != "sd") return http::error_response(400, "layer must be density or sd");
    std::shared_ptr<const clouds::Field> field;
    if (auto it = req.query.find("at"); it != req.query.end()) {
      auto t = parse_time(it->second);
      if (!t) return http::error_response(400, "at: " + t.error().message);
      auto stored = ctx->store.cloud_field_at(*t);
      if (!stored) return http::error_response(503, "database: " + stored.error().message);
      if (!*stored) return http::error_response(404, "no cloud field stored at or before " + t->iso8601());
      field = std::make_shared<const clouds::Field>(clouds::from_stored(**stored));
    } else {
      field = ctx->clouds->latest();
      if (!field) return http::error_response(404, "no cloud field yet: no sky camera has reported");
    }
    if (format == "png") {
      http::Response r;
      r.content_type = "image/png";
      r.body = cloud_field_png(*field, layer == "sd");
      r.headers.emplace_back("Cache-Control", "no-cache");
      return r;
    }
    return json_response(cloud_field_json(*field, ctx->projection, ctx->site));
  });

  router.add("GET", "/api/v1/clouds/districts", [ctx](const http::Request& req) {
    if (!req.query.empty()) return http::error_response(400, "/api/v1/clouds/districts takes no query parameters");
    if (!ctx->clouds) return http::error_response(404, "this hub has no cloud field");
    const auto field = ctx->clouds->latest();
    if (!field) return http::error_response(404, "no cloud field yet: no sky camera has reported");
    json features = json::array();
    for (const auto& d : ctx->clouds->districts()) {
      json ring = json::array();
      for (const auto& p : d.ring) {
        if (auto ll = ctx->projection.to_lonlat(p)) ring.push_back(lonlat_json(*ll));
      }
      features.push_back({{"type", "Feature"}, {"id", d.id}, {"geometry", {{"type", "Polygon"}, {"coordinates", json::array({ring})}}},
                          {"properties", district_cover_json(*field, d)}});
    }
    http::Response r = json_response({{"type", "FeatureCollection"}, {"features", features}});
    r.content_type = "application/geo+json";
    return r;
  });

  if (stream) router.add_stream("/api/v1/stream", stream);

  const std::filesystem::path web = ctx->web_root;
  router.add("GET", "/", [web](const http::Request&) { return static_file(web, "index.html"); }, {.scope = http::Scope::kOpen});
  router.add("GET", "/static/{*path}", [web](const http::Request& req) { return static_file(web, req.params.at("path")); },
             {.scope = http::Scope::kOpen});
}

}  // namespace livemap::hub
