// NGSI-LD (ETSI GS CIM 009 v1.6) as a context provider: the road segments' traffic as FIWARE
// Smart Data Model TrafficFlowObserved entities, and the subset of the query API city
// platforms use — entity by id, type, attrs, q, georel (near, within, intersects, disjoint),
// limit/offset, count, options=keyValues, normalised/JSON-LD/GeoJSON representations, errors
// as ProblemDetails. Pure: entities are built from states passed in; no I/O, no clock.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/core/result.hpp"
#include "common/core/time.hpp"
#include "hub/graph/road_graph.hpp"
#include "hub/infer/road_model.hpp"
#include "hub/live/live_map.hpp"

namespace livemap::hub::ngsi {

inline constexpr const char* kType = "TrafficFlowObserved";
inline constexpr const char* kIdPrefix = "urn:ngsi-ld:TrafficFlowObserved:";
inline constexpr const char* kCoreContext = "https://uri.etsi.org/ngsi-ld/v1/ngsi-ld-core-context-v1.6.jsonld";
inline constexpr const char* kSdmContext = "https://raw.githubusercontent.com/smart-data-models/dataModel.Transportation/master/context.jsonld";

// Density per lane from which a segment counts as congested (veh/km/lane): the start of
// level of service F on urban streets (HCM: 45 passenger cars per mile and lane).
inline constexpr double kCongestedVehPerKmLane = 28.0;

// What one entity is made from: an observed window (the camera's numbers, one truth) or, for
// a segment no camera sees, the inference's estimate over its update period.
struct SegmentTraffic {
  const RoadSegment* segment = nullptr;  // null: the segment is not in the road graph
  std::string segment_id;
  const SegmentState* observed = nullptr;
  const infer::SegmentEstimate* estimate = nullptr;
  UtcTime estimate_t;                   // when the estimate was made
  Duration estimate_period{};           // the inference's update period
};

// The entity in normalised form. floor_k > 0: counts of 1..k-1 withheld (privacy.min_count).
nlohmann::json entity(const SegmentTraffic& t, int floor_k = 0);
// The simplified (keyValues) form of a normalised entity.
nlohmann::json key_values(const nlohmann::json& normalised);

// An NGSI-LD error: status, ProblemDetails type and detail.
struct Problem {
  int status = 400;
  std::string type;   // https://uri.etsi.org/ngsi-ld/errors/..., or about:blank
  std::string title;
  std::string detail;
  nlohmann::json body() const;
};
Problem bad_request(const std::string& detail);       // BadRequestData
Problem invalid_request(const std::string& detail);   // InvalidRequest
Problem not_found(const std::string& detail);         // ResourceNotFound
Problem not_supported(const std::string& detail);     // OperationNotSupported

// A parsed query (GET /ngsi-ld/v1/entities).
struct Query {
  std::vector<std::string> types, ids, attrs;
  std::string id_pattern;
  struct Term;
  std::shared_ptr<const Term> q;  // null: no q
  struct Geo {
    std::string rel;              // near, within, intersects, disjoint
    std::optional<double> max_distance_m, min_distance_m;
    std::string geometry;         // Point, LineString, Polygon, MultiPoint, MultiLineString, MultiPolygon
    nlohmann::json coordinates;
  };
  std::optional<Geo> geo;
  bool key_values = false, count = false;
  std::size_t limit = 20, offset = 0;
};
// Checks the parameters as the standard does: unknown parameters, at least one of type, id,
// idPattern, attrs, q or a geo-query, a limit within max_limit (0 only with count=true).
Result<Query> parse_query(const std::map<std::string, std::string>& params, std::size_t max_limit, Problem* problem);
// Whether a normalised entity matches the query's id, q and geo-query (the type is checked by
// the caller, which knows which types it holds).
bool matches(const Query& q, const nlohmann::json& entity);
// Only the attributes asked for (plus id and type); unchanged when attrs is empty.
nlohmann::json project(const nlohmann::json& entity, const std::vector<std::string>& attrs);

// Parses a q expression alone (for tests and messages).
Result<std::shared_ptr<const Query::Term>> parse_q(const std::string& text);

// The representation an Accept header asks for: "application/json", "application/ld+json",
// "application/geo+json"; nullopt when none of these (or */*) is acceptable.
std::optional<std::string> negotiate(const std::optional<std::string>& accept);

}  // namespace livemap::hub::ngsi
