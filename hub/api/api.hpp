// The hub's HTTP API routes (documented in the README, HTTP API). Handlers read live state,
// the road graph and the store; they take `now` from the clock they are given.
#pragma once

#include <atomic>

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>

#include <nlohmann/json.hpp>

#include "common/core/time.hpp"
#include "common/geometry/crs.hpp"
#include "hub/api/metrics.hpp"
#include "hub/clouds/cloud_service.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/http/http.hpp"
#include "hub/ingest/ingest.hpp"
#include "hub/live/camera_registry.hpp"
#include "hub/live/live_map.hpp"
#include "hub/scene/scene.hpp"
#include "hub/store/store.hpp"
#include "hub/traffic/traffic_service.hpp"

namespace livemap::hub {

struct ApiLimits {
  std::size_t max_objects = 10'000;       // per /api/v1/objects response
  double max_bbox_km2 = 2'500;            // /api/v1/objects?bbox=
  std::size_t max_points = 10'000;        // per history response
  Duration max_raw_range = std::chrono::hours(6);
  Duration max_range = std::chrono::hours(24 * 366);
  std::size_t max_ngsi_limit = 1000;
};

struct ApiContext {
  std::string hub_id;
  CameraRegistry& cameras;
  Store& store;
  const Ingest& ingest;
  LiveMap& live;
  const RoadGraph& graph;
  const geometry::SiteProjection& projection;
  const Clock& clock;
  HubMetrics& metrics;
  std::filesystem::path web_root;  // empty: no map page
  const clouds::CloudService* clouds = nullptr;  // null: no cloud field
  config::SiteConfig site = {};                   // for the cloud grid's georeference
  ApiLimits limits = {};
  const TrafficSource* traffic = nullptr;         // null: no traffic inference
  // federation.role district or city: the body of /api/v1/federation; empty: not federated.
  std::function<nlohmann::json()> federation;
  // DDS writers on edge topics the hub's readers do not match (HubRunner's discovery check).
  const std::atomic<std::size_t>* dds_unmatched_writers = nullptr;
  // privacy.min_count: callers below scope objects see windows counting 1..k-1 objects (and
  // flows under k a minute) as "fewer than k", their speeds withheld. 0: no floor.
  int min_count = 0;
  Scene* scene = nullptr;  // null: /api/v1/scene answers 404
  // Metrics of parts outside the API (MQTT), rendered in /metrics; empty: none.
  std::function<std::vector<MetricSample>()> extra_metrics;
};

nlohmann::json camera_json(const CameraView& v, const geometry::SiteProjection* projection = nullptr);
// A GeoJSON Feature of a road segment with its live state (null properties when unobserved).
// `floor_k` > 0: the aggregation floor applies (see ApiContext::min_count).
nlohmann::json segment_feature(const RoadSegment& seg, const SegmentState* state, UtcTime now,
                               const infer::SegmentEstimate* estimate = nullptr, UtcTime estimate_t = {}, int floor_k = 0);
// The live map's segment states by id.
std::map<std::string, SegmentState> segment_states(const LiveMap& live);
// Every road-graph segment as a Feature (segment_feature), then the observed segments the graph
// does not know, without geometry. `traffic` may be null.
nlohmann::json segment_features(const RoadGraph& graph, const std::map<std::string, SegmentState>& states,
                                const TrafficSnapshot* traffic, UtcTime now, int floor_k);
// A segment's inferred traffic: flow and speed with their sd, and whether a camera saw it.
nlohmann::json traffic_json(const infer::SegmentEstimate& e, UtcTime t, int floor_k = 0);
nlohmann::json segment_state_json(const SegmentState& s, UtcTime now, int floor_k = 0);
// Whether a window's count is under the floor: 1..k-1 (an empty street is no one's secret).
inline bool below_floor(uint32_t count, int floor_k) { return floor_k > 0 && count > 0 && count < static_cast<uint32_t>(floor_k); }
// A live fused object as a GeoJSON Feature (the members of /api/v1/objects and of the stream's
// "objects"), appended to `out` as JSON text.
void append_object_feature(std::string& out, const LiveFused& o);
nlohmann::json camera_check_json(const fusion::CameraCheck& c);

// The cloud field as JSON (grid, georeference, density and sd), and as a PNG overlay.
nlohmann::json cloud_field_json(const clouds::Field& f, const geometry::SiteProjection& projection, const config::SiteConfig& site);
std::string cloud_field_png(const clouds::Field& f, bool uncertainty);
// A district's cloud cover: name, cloud_cover (mean density), okta, sd, cells, t.
nlohmann::json district_cover_json(const clouds::Field& field, const clouds::District& district);

// Parses an RFC 3339 UTC time ("2026-12-13T20:00:00Z", fractions allowed) or epoch ms.
Result<UtcTime> parse_time(const std::string& text);
// gzip of `data` (zlib), for cached representations.
std::string gzip(const std::string& data);

// Every TrafficFlowObserved entity (normalised NGSI-LD, no @context), in the road graph's
// order: a segment with a live window is observed (the camera's numbers), one with only an
// estimate is inferred. `floor_k` as in segment_feature.
std::vector<nlohmann::json> ngsi_entities(const ApiContext& ctx, int floor_k);

// /api/v1/scene, its terrain and relief tiles (add_api_routes adds them with ctx.scene).
void add_scene_routes(http::Router& router, Scene* scene);

// Adds every route; `stream` is the live channel served at /api/v1/stream.
void add_api_routes(http::Router& router, const ApiContext& ctx, std::shared_ptr<http::Broadcaster> stream);

// Renders a stream message of the live changes since the last call.
std::string stream_message(const LiveChanges& changes, UtcTime now);

}  // namespace livemap::hub
