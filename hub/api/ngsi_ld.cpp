#include "hub/api/ngsi_ld.hpp"

#include <algorithm>
#include <cmath>
#include <regex>
#include <set>

#include <boost/geometry.hpp>
#include <fmt/format.h>

namespace livemap::hub::ngsi {
namespace {

using nlohmann::json;
namespace bg = boost::geometry;

double round_to(double v, double step) { return std::round(v / step) * step; }

json prop(json v) { return json{{"type", "Property"}, {"value", std::move(v)}}; }
json date_time(UtcTime t) { return json{{"@type", "DateTime"}, {"@value", t.iso8601()}}; }
json measured(json v, UtcTime observed_at, const char* unit = nullptr) {
  json p = prop(std::move(v));
  p["observedAt"] = observed_at.iso8601();
  if (unit) p["unitCode"] = unit;
  return p;
}

}  // namespace

namespace {

// The SDM vehicleType of a window whose counted objects were all of one vehicle class; null
// for a mix, for persons and for unknown objects.
const char* sole_vehicle_type(const SegmentState& s) {
  int only = -1;
  for (std::size_t c = 0; c < kObjectClassCount; ++c) {
    if (s.counts_by_class[c] == 0) continue;
    if (only >= 0) return nullptr;
    only = static_cast<int>(c);
  }
  switch (only < 0 ? ObjectClass::kUnknown : static_cast<ObjectClass>(only)) {
    case ObjectClass::kCar: return "car";
    case ObjectClass::kBicycle: return "bicycle";
    case ObjectClass::kMotorcycle: return "motorcycle";
    case ObjectClass::kBus: return "bus";
    case ObjectClass::kTruck: return "lorry";
    case ObjectClass::kPerson:
    case ObjectClass::kUnknown: return nullptr;
  }
  return nullptr;
}

}  // namespace

json entity(const SegmentTraffic& t, int floor_k) {
  json e{{"id", kIdPrefix + t.segment_id}, {"type", kType}};
  UtcTime from, to;
  double intensity = 0, intensity_se = 0, speed_mps = 0, speed_se_mps = 0, density_vpkm = 0;
  bool have_speed = false;
  const bool observed = t.observed != nullptr;
  if (observed) {
    const SegmentState& s = *t.observed;
    from = s.window_start;
    to = s.window_start + s.window;
    intensity = static_cast<double>(s.count);
    intensity_se = std::sqrt(intensity);  // Poisson, as the flow's standard error
    speed_mps = s.speed_mps;
    speed_se_mps = s.speed_sd_mps;
    have_speed = s.samples > 0;
    density_vpkm = s.density_vpkm;
  } else if (t.estimate) {
    const auto& est = *t.estimate;
    const double hours = std::chrono::duration<double>(t.estimate_period).count() / 3600.0;
    from = t.estimate_t - t.estimate_period;
    to = t.estimate_t;
    intensity = round_to(est.flow_vph * hours, 0.1);
    intensity_se = round_to(est.flow_sd_vph * hours, 0.1);
    speed_mps = est.speed_mps;
    speed_se_mps = est.speed_sd_mps;
    have_speed = est.speed_mps > 0;
    density_vpkm = est.speed_mps > 0 ? est.flow_vph / (est.speed_mps * 3.6) : 0;
  }
  e["dateObserved"] = prop(date_time(to));
  e["dateObservedFrom"] = prop(date_time(from));
  e["dateObservedTo"] = prop(date_time(to));
  e["source"] = prop(observed ? "observed" : "inferred");
  const bool floored = observed ? (floor_k > 0 && t.observed->count > 0 && t.observed->count < static_cast<uint64_t>(floor_k))
                                : (floor_k > 0 && t.estimate && t.estimate->flow_vph > 0 && t.estimate->flow_vph < 60.0 * floor_k);
  if (floored) {
    // NGSI-LD leaves out what is not known; the floor says why (for an estimate: k a minute
    // over its period).
    const double period_min = std::chrono::duration<double>(t.estimate_period).count() / 60.0;
    e["intensityBelow"] = prop(observed ? json(floor_k) : json(round_to(floor_k * period_min, 0.1)));
  } else {
    json in = measured(intensity, to);
    in["standardError"] = prop(round_to(intensity_se, 0.1));
    e["intensity"] = std::move(in);
    if (have_speed) {
      json sp = measured(round_to(speed_mps * 3.6, 0.1), to, "KMH");  // km/h, as the data model says
      sp["standardError"] = prop(round_to(speed_se_mps * 3.6, 0.1));
      e["averageVehicleSpeed"] = std::move(sp);
    }
    if (observed) {
      // The data model keeps one entity per vehicle type: a window whose objects were all of
      // one vehicle class says which (truck is the model's lorry; persons are no vehicle type).
      if (const char* type = sole_vehicle_type(*t.observed)) e["vehicleType"] = prop(type);
      e["occupancy"] = measured(round_to(t.observed->occupancy, 0.001), to, "C62");
      if (t.observed->flow_vph > 0) e["averageHeadwayTime"] = measured(round_to(3600.0 / t.observed->flow_vph, 0.01), to, "SEC");
    }
    const int lanes = t.segment ? std::max(1, t.segment->lanes) : 1;
    e["congested"] = measured(density_vpkm / lanes >= kCongestedVehPerKmLane, to);
  }
  e["refRoadSegment"] = {{"type", "Relationship"}, {"object", "urn:ngsi-ld:RoadSegment:" + t.segment_id}};
  e["dataProvider"] = prop("livemap");
  if (const RoadSegment* seg = t.segment) {
    json coords = json::array();
    for (const auto& p : seg->geometry) coords.push_back(json::array({p.lon, p.lat}));
    e["location"] = {{"type", "GeoProperty"}, {"value", {{"type", "LineString"}, {"coordinates", coords}}}};
    // The data model's laneDirection is forward or backward: a two-way segment has neither.
    if (seg->oneway) e["laneDirection"] = prop("forward");
    if (seg->lanes == 1) e["laneId"] = prop(1);
    if (!seg->name.empty()) e["name"] = prop(seg->name);
  }
  return e;
}

json key_values(const json& n) {
  json out = json::object();
  for (const auto& [k, v] : n.items()) {
    if (!v.is_object() || !v.contains("type")) {
      out[k] = v;
    } else if (v["type"] == "Relationship") {
      out[k] = v["object"];
    } else {
      json value = v.value("value", json());
      // A typed literal ({"@type": "DateTime", "@value": …}) becomes its text, as the data
      // models' schemas of the simplified form expect.
      if (value.is_object() && value.contains("@value")) value = value["@value"];
      out[k] = std::move(value);
    }
  }
  return out;
}

json Problem::body() const { return json{{"type", type}, {"title", title}, {"status", status}, {"detail", detail}}; }
Problem bad_request(const std::string& d) { return {400, "https://uri.etsi.org/ngsi-ld/errors/BadRequestData", "Bad request data", d}; }
Problem invalid_request(const std::string& d) { return {400, "https://uri.etsi.org/ngsi-ld/errors/InvalidRequest", "Invalid request", d}; }
Problem not_found(const std::string& d) { return {404, "https://uri.etsi.org/ngsi-ld/errors/ResourceNotFound", "Resource not found", d}; }
Problem not_supported(const std::string& d) { return {422, "https://uri.etsi.org/ngsi-ld/errors/OperationNotSupported", "Operation not supported", d}; }

// ---- q: the NGSI-LD query language (§4.9), as a recursive-descent parser. No library
// parses it; the grammar is a page long.

struct Query::Term {
  enum Kind { kAnd, kOr, kExists, kCompare } kind = kCompare;
  std::vector<std::shared_ptr<const Term>> children;  // kAnd, kOr
  std::vector<std::string> path;                      // attribute, then sub-attributes (a.b) or value members (a[b])
  std::vector<bool> member;                           // per path element after the first: true for [b]
  std::string op;                                     // ==, !=, >, >=, <, <=, ~=, !~=
  std::vector<json> values;                           // one, a list (==/!=), or two for a range
  bool range = false;
};

namespace {

class QParser {
 public:
  explicit QParser(const std::string& s) : s_(s) {}
  Result<std::shared_ptr<const Query::Term>> parse() {
    auto t = expr();
    if (!t) return t;
    if (i_ != s_.size()) return fail(fmt::format("unexpected \"{}\"", s_.substr(i_, 12)));
    return t;
  }

 private:
  Error fail(const std::string& what) const { return make_error(ErrorCode::kInvalidArgument, fmt::format("q at character {}: {}", i_ + 1, what)); }
  bool eat(char c) {
    if (i_ < s_.size() && s_[i_] == c) return ++i_, true;
    return false;
  }
  // expr := conj ('|' conj)*; conj := factor (';' factor)*: ';' binds tighter.
  Result<std::shared_ptr<const Query::Term>> expr() { return chain('|', Query::Term::kOr, &QParser::conj); }
  Result<std::shared_ptr<const Query::Term>> conj() { return chain(';', Query::Term::kAnd, &QParser::factor); }
  Result<std::shared_ptr<const Query::Term>> chain(char sep, Query::Term::Kind kind, Result<std::shared_ptr<const Query::Term>> (QParser::*next)()) {
    auto first = (this->*next)();
    if (!first) return first;
    if (i_ >= s_.size() || s_[i_] != sep) return first;
    auto node = std::make_shared<Query::Term>();
    node->kind = kind;
    node->children.push_back(*first);
    while (eat(sep)) {
      auto more = (this->*next)();
      if (!more) return more;
      node->children.push_back(*more);
    }
    return std::shared_ptr<const Query::Term>(node);
  }
  Result<std::shared_ptr<const Query::Term>> factor() {
    if (eat('(')) {
      auto inner = expr();
      if (!inner) return inner;
      if (!eat(')')) return fail("missing \")\"");
      return inner;
    }
    return term();
  }
  static bool name_char(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == ':' || c == '/' || c == '#' || c == '-'; }
  Result<std::string> name() {
    const std::size_t start = i_;
    while (i_ < s_.size() && name_char(s_[i_]) && !(s_[i_] == '-' && i_ == start)) ++i_;
    if (i_ == start) return fail("an attribute name is expected");
    return s_.substr(start, i_ - start);
  }
  Result<std::shared_ptr<const Query::Term>> term() {
    auto t = std::make_shared<Query::Term>();
    auto n = name();
    if (!n) return n.error();
    t->path.push_back(*n);
    for (;;) {
      if (eat('.')) {
        auto sub = name();
        if (!sub) return sub.error();
        t->path.push_back(*sub);
        t->member.push_back(false);
      } else if (eat('[')) {
        auto sub = name();
        if (!sub) return sub.error();
        if (!eat(']')) return fail("missing \"]\"");
        t->path.push_back(*sub);
        t->member.push_back(true);
      } else {
        break;
      }
    }
    static const char* kOps[] = {"!~=", "~=", "==", "!=", ">=", "<=", ">", "<"};
    for (const char* op : kOps) {
      if (s_.compare(i_, std::strlen(op), op) == 0) {
        t->op = op;
        i_ += std::strlen(op);
        break;
      }
    }
    if (t->op.empty()) {
      t->kind = Query::Term::kExists;
      return std::shared_ptr<const Query::Term>(t);
    }
    if (t->op == "~=" || t->op == "!~=") {
      const std::size_t start = i_;
      while (i_ < s_.size() && s_[i_] != ';' && s_[i_] != '|' && s_[i_] != ')') ++i_;
      const std::string pattern = s_.substr(start, i_ - start);
      try {
        std::regex check(pattern);
      } catch (const std::regex_error&) {
        return fail("\"" + pattern + "\" is not a regular expression");
      }
      t->values.push_back(pattern);
      return std::shared_ptr<const Query::Term>(t);
    }
    auto v = value();
    if (!v) return v.error();
    t->values.push_back(*v);
    if (s_.compare(i_, 2, "..") == 0) {
      i_ += 2;
      auto hi = value();
      if (!hi) return hi.error();
      t->values.push_back(*hi);
      t->range = true;
    } else {
      while (eat(',')) {
        auto more = value();
        if (!more) return more.error();
        t->values.push_back(*more);
      }
    }
    if ((t->range || t->values.size() > 1) && t->op != "==" && t->op != "!=") return fail("ranges and lists go with == or != only");
    return std::shared_ptr<const Query::Term>(t);
  }
  Result<json> value() {
    if (eat('"')) {
      std::string out;
      while (i_ < s_.size() && s_[i_] != '"') out += s_[i_++];
      if (!eat('"')) return fail("unterminated string");
      return json(out);
    }
    const std::size_t start = i_;
    while (i_ < s_.size() && s_[i_] != ';' && s_[i_] != '|' && s_[i_] != ')' && s_[i_] != ',' && s_.compare(i_, 2, "..") != 0) ++i_;
    const std::string raw = s_.substr(start, i_ - start);
    if (raw.empty()) return fail("a value is expected");
    if (raw.find_first_of("<>=!~\"(") != std::string::npos) return fail("\"" + raw + "\" is not a value (quote text with \")");
    if (raw == "true") return json(true);
    if (raw == "false") return json(false);
    char* end = nullptr;
    const double d = std::strtod(raw.c_str(), &end);
    if (end && *end == '\0') return json(d);
    return json(raw);  // a date-time, a URI: compared as text
  }
  const std::string& s_;
  std::size_t i_ = 0;
};

// The value a q path names in a normalised entity; null when absent.
json resolve(const json& e, const Query::Term& t) {
  if (!e.contains(t.path[0])) return nullptr;
  const json* node = &e[t.path[0]];
  auto value_of = [](const json& attr) -> json {
    if (!attr.is_object()) return attr;
    if (attr.value("type", "") == "Relationship") return attr.value("object", json());
    json v = attr.value("value", json());
    if (v.is_object() && v.contains("@value")) return v["@value"];  // DateTime
    return v;
  };
  json v = value_of(*node);
  for (std::size_t k = 1; k < t.path.size(); ++k) {
    if (t.member[k - 1]) {
      if (!v.is_object() || !v.contains(t.path[k])) return nullptr;
      v = v[t.path[k]];
    } else {
      if (!node->is_object() || !node->contains(t.path[k])) return nullptr;
      node = &(*node)[t.path[k]];
      v = value_of(*node);
    }
  }
  return v;
}

int compare(const json& a, const json& b, bool* comparable) {
  *comparable = true;
  if (a.is_number() && b.is_number()) {
    const double x = a.get<double>(), y = b.get<double>();
    return x < y ? -1 : x > y ? 1 : 0;
  }
  if (a.is_string() && b.is_string()) return a.get<std::string>().compare(b.get<std::string>());
  if (a.is_boolean() && b.is_boolean()) return a.get<bool>() == b.get<bool>() ? 0 : a.get<bool>() ? 1 : -1;
  *comparable = false;
  return 0;
}

bool evaluate(const Query::Term& t, const json& e) {
  switch (t.kind) {
    case Query::Term::kAnd:
      return std::all_of(t.children.begin(), t.children.end(), [&](const auto& c) { return evaluate(*c, e); });
    case Query::Term::kOr:
      return std::any_of(t.children.begin(), t.children.end(), [&](const auto& c) { return evaluate(*c, e); });
    case Query::Term::kExists:
      return !resolve(e, t).is_null();
    case Query::Term::kCompare:
      break;
  }
  const json v = resolve(e, t);
  if (v.is_null()) return false;
  if (t.op == "~=" || t.op == "!~=") {
    if (!v.is_string()) return false;
    const bool hit = std::regex_search(v.get<std::string>(), std::regex(t.values[0].get<std::string>()));
    return t.op == "~=" ? hit : !hit;
  }
  bool ok = false;
  if (t.range) {
    bool c1 = false, c2 = false;
    const bool inside = compare(v, t.values[0], &c1) >= 0 && compare(v, t.values[1], &c2) <= 0 && c1 && c2;
    return t.op == "==" ? inside : !inside;
  }
  if (t.values.size() > 1) {
    bool any = false;
    for (const auto& x : t.values) {
      bool c = false;
      any = any || (compare(v, x, &c) == 0 && c);
    }
    return t.op == "==" ? any : !any;
  }
  const int c = compare(v, t.values[0], &ok);
  if (!ok) return t.op == "!=";
  if (t.op == "==") return c == 0;
  if (t.op == "!=") return c != 0;
  if (t.op == ">") return c > 0;
  if (t.op == ">=") return c >= 0;
  if (t.op == "<") return c < 0;
  return c <= 0;
}

// ---- geo-queries: both geometries projected to metres on a plane tangent at the query's
// first coordinate (equirectangular; within 0.1 % over a city), then Boost.Geometry.
using Pt = bg::model::d2::point_xy<double>;
using Line = bg::model::linestring<Pt>;
using Poly = bg::model::polygon<Pt>;
using MultiPt = bg::model::multi_point<Pt>;
using MultiLine = bg::model::multi_linestring<Line>;
using MultiPoly = bg::model::multi_polygon<Poly>;

struct Plane {
  double lon0 = 0, lat0 = 0, kx = 0, ky = 0;
  explicit Plane(double lon, double lat) : lon0(lon), lat0(lat) {
    constexpr double kM = 6378137.0 * M_PI / 180.0;
    kx = kM * std::cos(lat * M_PI / 180.0);
    ky = kM;
  }
  Pt at(const json& c) const { return Pt((c.at(0).get<double>() - lon0) * kx, (c.at(1).get<double>() - lat0) * ky); }
};

bool is_position(const json& c) { return c.is_array() && c.size() >= 2 && c[0].is_number() && c[1].is_number(); }

Result<Line> line_of(const Plane& p, const json& coords) {
  Line l;
  if (!coords.is_array() || coords.size() < 2) return make_error(ErrorCode::kInvalidArgument, "a LineString needs two positions");
  for (const auto& c : coords) {
    if (!is_position(c)) return make_error(ErrorCode::kInvalidArgument, "a position is [longitude, latitude]");
    l.push_back(p.at(c));
  }
  return l;
}
Result<Poly> poly_of(const Plane& p, const json& rings) {
  Poly poly;
  if (!rings.is_array() || rings.empty()) return make_error(ErrorCode::kInvalidArgument, "a Polygon is an array of linear rings");
  for (std::size_t r = 0; r < rings.size(); ++r) {
    if (!rings[r].is_array() || rings[r].size() < 4) return make_error(ErrorCode::kInvalidArgument, "a linear ring has at least four positions");
    auto& ring = r == 0 ? poly.outer() : (poly.inners().emplace_back(), poly.inners().back());
    for (const auto& c : rings[r]) {
      if (!is_position(c)) return make_error(ErrorCode::kInvalidArgument, "a position is [longitude, latitude]");
      ring.push_back(p.at(c));
    }
  }
  bg::correct(poly);
  return poly;
}

// The query's geometry as a Boost.Geometry variant, visited with the entity's linestring.
template <class F>
Result<bool> with_geometry(const Plane& p, const std::string& type, const json& c, F&& f) {
  if (type == "Point") {
    if (!is_position(c)) return make_error(ErrorCode::kInvalidArgument, "a Point's coordinates are [longitude, latitude]");
    return f(p.at(c));
  }
  if (type == "LineString") {
    auto l = line_of(p, c);
    if (!l) return l.error();
    return f(*l);
  }
  if (type == "Polygon") {
    auto poly = poly_of(p, c);
    if (!poly) return poly.error();
    return f(*poly);
  }
  if (type == "MultiPoint") {
    MultiPt m;
    if (!c.is_array()) return make_error(ErrorCode::kInvalidArgument, "MultiPoint coordinates are an array of positions");
    for (const auto& x : c) {
      if (!is_position(x)) return make_error(ErrorCode::kInvalidArgument, "a position is [longitude, latitude]");
      m.push_back(p.at(x));
    }
    return f(m);
  }
  if (type == "MultiLineString") {
    MultiLine m;
    if (!c.is_array()) return make_error(ErrorCode::kInvalidArgument, "MultiLineString coordinates are an array of lines");
    for (const auto& x : c) {
      auto l = line_of(p, x);
      if (!l) return l.error();
      m.push_back(*l);
    }
    return f(m);
  }
  if (type == "MultiPolygon") {
    MultiPoly m;
    if (!c.is_array()) return make_error(ErrorCode::kInvalidArgument, "MultiPolygon coordinates are an array of polygons");
    for (const auto& x : c) {
      auto poly = poly_of(p, x);
      if (!poly) return poly.error();
      m.push_back(*poly);
    }
    return f(m);
  }
  return make_error(ErrorCode::kInvalidArgument, "geometry \"" + type + "\" is not a GeoJSON geometry type");
}

const json* first_position(const json& c) {
  const json* x = &c;
  while (x->is_array() && !x->empty() && !is_position(*x)) x = &(*x)[0];
  return is_position(*x) ? x : nullptr;
}

Result<bool> geo_match(const Query::Geo& g, const json& e) {
  if (!e.contains("location")) return false;
  const json& loc = e["location"]["value"];
  const json* origin = first_position(g.coordinates);
  if (!origin) return make_error(ErrorCode::kInvalidArgument, "coordinates hold no position");
  const Plane p((*origin)[0].get<double>(), (*origin)[1].get<double>());
  auto entity_line = line_of(p, loc.value("coordinates", json()));
  if (!entity_line) return false;
  const Line& l = *entity_line;
  return with_geometry(p, g.geometry, g.coordinates, [&](const auto& ref) -> bool {
    if (g.rel == "near") {
      const double d = bg::distance(l, ref);
      if (g.max_distance_m && d > *g.max_distance_m) return false;
      if (g.min_distance_m && d < *g.min_distance_m) return false;
      return true;
    }
    if (g.rel == "intersects") return bg::intersects(l, ref);
    if (g.rel == "disjoint") return !bg::intersects(l, ref);
    if constexpr (std::is_same_v<std::decay_t<decltype(ref)>, Poly> || std::is_same_v<std::decay_t<decltype(ref)>, MultiPoly>) {
      if (g.rel == "within") return bg::within(l, ref);
    }
    return false;
  });
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t k = s.find(sep, start);
    out.push_back(s.substr(start, k == std::string::npos ? std::string::npos : k - start));
    if (k == std::string::npos) return out;
    start = k + 1;
  }
}

}  // namespace

Result<std::shared_ptr<const Query::Term>> parse_q(const std::string& text) { return QParser(text).parse(); }

Result<Query> parse_query(const std::map<std::string, std::string>& params, std::size_t max_limit, Problem* problem) {
  static const std::set<std::string> kKnown = {"type", "id", "idPattern", "attrs", "q", "georel", "geometry", "coordinates",
                                               "geoproperty", "limit", "offset", "count", "options", "csf", "lang"};
  auto fail = [&](Problem p) -> Error {
    *problem = std::move(p);
    return make_error(ErrorCode::kInvalidArgument, problem->detail);
  };
  for (const auto& [k, v] : params) {
    if (!kKnown.count(k)) return fail(bad_request("unknown query parameter \"" + k + "\""));
    if (k == "csf") return fail(not_supported("csf (context source filters) is not supported by this provider"));
  }
  Query q;
  auto list = [&](const char* key) {
    std::vector<std::string> out;
    if (auto it = params.find(key); it != params.end()) {
      for (auto& s : split(it->second, ',')) {
        if (!s.empty()) out.push_back(s);
      }
    }
    return out;
  };
  q.types = list("type");
  q.ids = list("id");
  q.attrs = list("attrs");
  if (auto it = params.find("idPattern"); it != params.end()) {
    try {
      std::regex check(it->second);
    } catch (const std::regex_error&) {
      return fail(bad_request("idPattern \"" + it->second + "\" is not a regular expression"));
    }
    q.id_pattern = it->second;
  }
  if (auto it = params.find("q"); it != params.end()) {
    auto t = parse_q(it->second);
    if (!t) return fail(bad_request(t.error().message));
    q.q = *t;
  }
  const bool has_geo = params.count("georel") || params.count("geometry") || params.count("coordinates");
  if (has_geo) {
    if (!params.count("georel") || !params.count("geometry") || !params.count("coordinates")) {
      return fail(bad_request("a geo-query needs georel, geometry and coordinates together"));
    }
    if (auto it = params.find("geoproperty"); it != params.end() && it->second != "location") {
      return fail(bad_request("geoproperty \"" + it->second + "\": these entities have only location"));
    }
    Query::Geo g;
    const auto rel = split(params.at("georel"), ';');
    g.rel = rel[0];
    if (g.rel == "contains" || g.rel == "equals" || g.rel == "overlaps") {
      return fail(not_supported("georel " + g.rel + " is not supported (near, within, intersects, disjoint are)"));
    }
    if (g.rel != "near" && g.rel != "within" && g.rel != "intersects" && g.rel != "disjoint") {
      return fail(bad_request("georel \"" + g.rel + "\" is not a geo-relationship"));
    }
    for (std::size_t k = 1; k < rel.size(); ++k) {
      const auto eq = rel[k].find("==");
      if (eq == std::string::npos) return fail(bad_request("georel modifier \"" + rel[k] + "\" is not name==value"));
      const std::string name = rel[k].substr(0, eq);
      char* end = nullptr;
      const double d = std::strtod(rel[k].c_str() + eq + 2, &end);
      if (!end || *end != '\0' || !(d >= 0)) return fail(bad_request("georel " + name + " must be a distance in metres"));
      if (name == "maxDistance") {
        g.max_distance_m = d;
      } else if (name == "minDistance") {
        g.min_distance_m = d;
      } else {
        return fail(bad_request("georel modifier \"" + name + "\" is unknown (maxDistance, minDistance)"));
      }
    }
    if (g.rel == "near" && !g.max_distance_m && !g.min_distance_m) return fail(bad_request("georel near needs maxDistance or minDistance"));
    g.geometry = params.at("geometry");
    try {
      g.coordinates = json::parse(params.at("coordinates"));
    } catch (const json::exception&) {
      return fail(bad_request("coordinates must be a JSON array of positions"));
    }
    if (g.rel == "within" && g.geometry != "Polygon" && g.geometry != "MultiPolygon") {
      return fail(bad_request("georel within needs a Polygon or MultiPolygon"));
    }
    // Check the geometry once now, so a bad one is a 400 rather than no match.
    auto probe = with_geometry(Plane(0, 0), g.geometry, g.coordinates, [](const auto&) { return true; });
    if (!probe) return fail(bad_request(probe.error().message));
    q.geo = std::move(g);
  }
  if (q.types.empty() && q.ids.empty() && q.id_pattern.empty() && q.attrs.empty() && !q.q && !q.geo) {
    return fail(bad_request("a query needs at least one of type, id, idPattern, attrs, q or a geo-query"));
  }
  if (auto it = params.find("options"); it != params.end()) {
    for (const auto& o : split(it->second, ',')) {
      if (o == "keyValues") {
        q.key_values = true;
      } else if (o == "count") {
        q.count = true;
      } else if (o != "sysAttrs" && o != "normalized") {
        return fail(bad_request("options \"" + o + "\" is not one of keyValues, normalized, sysAttrs, count"));
      }
    }
  }
  if (auto it = params.find("count"); it != params.end()) {
    if (it->second != "true" && it->second != "false") return fail(bad_request("count must be true or false"));
    q.count = q.count || it->second == "true";
  }
  auto number = [&](const char* key, std::size_t fallback, std::size_t max) -> Result<std::size_t> {
    auto it = params.find(key);
    if (it == params.end()) return fallback;
    char* end = nullptr;
    const long long v = std::strtoll(it->second.c_str(), &end, 10);
    if (it->second.empty() || !end || *end != '\0' || v < 0 || static_cast<unsigned long long>(v) > max) {
      return make_error(ErrorCode::kInvalidArgument, fmt::format("{} must be an integer 0..{}", key, max));
    }
    return static_cast<std::size_t>(v);
  };
  auto limit = number("limit", std::min<std::size_t>(20, max_limit), max_limit);
  if (!limit) {
    *problem = {403, "https://uri.etsi.org/ngsi-ld/errors/TooManyResults", "Too many results", limit.error().message};
    return limit.error();
  }
  q.limit = *limit;
  if (q.limit == 0 && !q.count) return fail(bad_request("limit=0 asks for no entities: add count=true to get their number"));
  auto offset = number("offset", 0, 100'000'000);
  if (!offset) return fail(bad_request(offset.error().message));
  q.offset = *offset;
  return q;
}

bool matches(const Query& q, const json& e) {
  const std::string id = e.value("id", "");
  if (!q.ids.empty() && std::find(q.ids.begin(), q.ids.end(), id) == q.ids.end()) return false;
  if (!q.id_pattern.empty() && !std::regex_search(id, std::regex(q.id_pattern))) return false;
  if (!q.attrs.empty() && q.types.empty() && q.ids.empty() && !q.q && !q.geo) {
    // attrs alone selects the entities that have one of them.
    if (std::none_of(q.attrs.begin(), q.attrs.end(), [&](const std::string& a) { return e.contains(a); })) return false;
  }
  if (q.q && !evaluate(*q.q, e)) return false;
  if (q.geo) {
    auto m = geo_match(*q.geo, e);
    if (!m || !*m) return false;
  }
  return true;
}

json project(const json& e, const std::vector<std::string>& attrs) {
  if (attrs.empty()) return e;
  json out{{"id", e["id"]}, {"type", e["type"]}};
  for (const auto& a : attrs) {
    if (e.contains(a)) out[a] = e[a];
  }
  return out;
}

std::optional<std::string> negotiate(const std::optional<std::string>& accept) {
  if (!accept || accept->empty()) return "application/json";
  for (auto part : split(*accept, ',')) {
    const auto semi = part.find(';');
    std::string media = part.substr(0, semi);
    media.erase(0, media.find_first_not_of(" \t"));
    media.erase(media.find_last_not_of(" \t") + 1);
    std::transform(media.begin(), media.end(), media.begin(), [](unsigned char c) { return std::tolower(c); });
    // q=0 means "not this one".
    if (semi != std::string::npos && part.find("q=0", semi) != std::string::npos && part.find("q=0.", semi) == std::string::npos) continue;
    if (media == "application/json" || media == "application/ld+json" || media == "application/geo+json") return media;
    if (media == "*/*" || media == "application/*") return "application/json";
  }
  return std::nullopt;
}

}  // namespace livemap::hub::ngsi
