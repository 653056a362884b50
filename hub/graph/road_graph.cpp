#include "hub/graph/road_graph.hpp"

#include <cmath>
#include <fstream>
#include <algorithm>
#include <set>
#include <sstream>

#include <GeographicLib/Geodesic.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace livemap::hub {

using nlohmann::json;

double geodesic_length_m(const std::vector<LonLat>& line) {
  const auto& g = GeographicLib::Geodesic::WGS84();
  double total = 0;
  for (std::size_t i = 1; i < line.size(); ++i) {
    double s = 0;
    g.Inverse(line[i - 1].lat, line[i - 1].lon, line[i].lat, line[i].lon, s);
    total += s;
  }
  return total;
}

Result<RoadGraph> RoadGraph::load_geojson(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) return make_error(ErrorCode::kNotFound, "road graph " + file.string() + " cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_geojson(ss.str(), file.string());
}

namespace {

// A GeoJSON "type" member, or "" where it is missing or not a string (json::value() would
// throw on a type that is not a string).
std::string type_of(const json& j) {
  if (!j.is_object()) return "";
  const auto it = j.find("type");
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

}  // namespace

Result<RoadGraph> RoadGraph::parse_geojson(const std::string& text, const std::string& origin) {
  // Every member is checked for its type before it is read; the catch is a backstop so that
  // no document, however built, can take the hub down (a crash loop under Restart=always).
  try {
    return parse_geojson_checked(text, origin);
  } catch (const json::exception& e) {
    return make_error(ErrorCode::kInvalidArgument, origin + ": " + e.what());
  }
}

Result<RoadGraph> RoadGraph::parse_geojson_checked(const std::string& text, const std::string& origin) {
  auto bad = [&](const std::string& what) { return make_error(ErrorCode::kInvalidArgument, origin + ": " + what); };
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::parse_error& e) {
    return bad(std::string("not JSON: ") + e.what());
  }
  if (type_of(doc) != "FeatureCollection" || !doc.contains("features") || !doc["features"].is_array()) {
    return bad("not a GeoJSON FeatureCollection");
  }
  RoadGraph g;
  const auto& features = doc["features"];
  for (std::size_t i = 0; i < features.size(); ++i) {
    const json& f = features[i];
    const std::string where = fmt::format("features[{}]", i);
    if (!f.is_object() || !f.contains("geometry") || !f["geometry"].is_object()) return bad(where + ": no geometry");
    const json& geom = f["geometry"];
    if (type_of(geom) != "LineString") return bad(where + ".geometry: type must be LineString");
    const json props = f.value("properties", json::object());
    if (!props.is_object()) return bad(where + ".properties: not an object");
    RoadSegment s;
    auto text_prop = [&](const char* key, bool required, std::string& out) -> Status {
      if (!props.contains(key) || props[key].is_null()) {
        if (required) return bad(fmt::format("{}.properties.{}: required", where, key));
        return ok();
      }
      if (props[key].is_string()) {
        out = props[key].get<std::string>();
      } else if (props[key].is_number_integer()) {
        out = std::to_string(props[key].get<int64_t>());
      } else {
        return bad(fmt::format("{}.properties.{}: must be a string", where, key));
      }
      if (required && out.empty()) return bad(fmt::format("{}.properties.{}: empty", where, key));
      return ok();
    };
    for (auto [key, required, out] : {std::tuple{"id", true, &s.id}, std::tuple{"from", true, &s.from_node},
                                      std::tuple{"to", true, &s.to_node}, std::tuple{"name", false, &s.name},
                                      std::tuple{"district", false, &s.district}}) {
      if (auto st = text_prop(key, required, *out); !st) return std::move(st).error();
    }
    const json coords = geom.value("coordinates", json::array());
    if (!coords.is_array() || coords.size() < 2) return bad(fmt::format("{}.geometry: a LineString needs at least two positions", where));
    for (std::size_t k = 0; k < coords.size(); ++k) {
      const json& c = coords[k];
      if (!c.is_array() || c.size() < 2 || !c[0].is_number() || !c[1].is_number()) {
        return bad(fmt::format("{}.geometry.coordinates[{}]: not a [lon, lat] position", where, k));
      }
      const LonLat p{c[0].get<double>(), c[1].get<double>()};
      if (!(std::fabs(p.lon) <= 180) || !(std::fabs(p.lat) <= 90)) {
        return bad(fmt::format("{}.geometry.coordinates[{}]: ({}, {}) is not WGS84 longitude/latitude", where, k, p.lon, p.lat));
      }
      s.geometry.push_back(p);
    }
    const double measured = geodesic_length_m(s.geometry);
    if (props.contains("length_m") && !props["length_m"].is_null()) {
      if (!props["length_m"].is_number()) return bad(where + ".properties.length_m: must be a number");
      s.length_m = props["length_m"].get<double>();
    } else {
      s.length_m = measured;
    }
    if (props.contains("lanes") && !props["lanes"].is_null()) {
      // Read as 64 bits: 4294967297 must not pass as 1.
      if (!props["lanes"].is_number_integer() || props["lanes"].get<int64_t>() < 1 || props["lanes"].get<int64_t>() > 16) {
        return bad(where + ".properties.lanes: must be an integer from 1 to 16");
      }
      s.lanes = static_cast<int>(props["lanes"].get<int64_t>());
    }
    if (props.contains("oneway") && !props["oneway"].is_null()) {
      if (!props["oneway"].is_boolean()) return bad(where + ".properties.oneway: must be true or false");
      s.oneway = props["oneway"].get<bool>();
    }
    if (props.contains("mode") && !props["mode"].is_null()) {
      const auto mode = props["mode"].is_string() ? segment_mode_from_string(props["mode"].get<std::string>()) : std::nullopt;
      if (!mode) return bad(where + ".properties.mode: must be \"road\", \"footway\", \"cycleway\" or \"mixed\", not " + props["mode"].dump());
      s.mode = *mode;
    }
    if (auto st = g.insert(std::move(s), where); !st) return bad(st.error().message);
  }
  return g;
}

const char* to_string(SegmentMode m) {
  switch (m) {
    case SegmentMode::kRoad: return "road";
    case SegmentMode::kFootway: return "footway";
    case SegmentMode::kCycleway: return "cycleway";
    case SegmentMode::kMixed: return "mixed";
  }
  return "road";
}

std::optional<SegmentMode> segment_mode_from_string(const std::string& s) {
  for (SegmentMode m : {SegmentMode::kRoad, SegmentMode::kFootway, SegmentMode::kCycleway, SegmentMode::kMixed}) {
    if (s == to_string(m)) return m;
  }
  return std::nullopt;
}

const char* flow_unit(SegmentMode m) {
  switch (m) {
    case SegmentMode::kRoad: return "veh/h";
    case SegmentMode::kFootway: return "persons/h";
    case SegmentMode::kCycleway: return "bicycles/h";
    case SegmentMode::kMixed: return "objects/h";
  }
  return "veh/h";
}

Status RoadGraph::insert(RoadSegment s, const std::string& where) {
  auto bad = [](const std::string& what) { return make_error(ErrorCode::kInvalidArgument, what); };
  if (s.id.size() > 31) return bad(fmt::format("{}.properties.id: \"{}\" is longer than 31 characters (the wire's limit)", where, s.id));
  if (s.district.size() > 31) return bad(fmt::format("{}.properties.district: \"{}\" is longer than 31 characters (the wire's limit)", where, s.district));
  if (by_id_.count(s.id)) return bad(fmt::format("{}.properties.id: \"{}\" appears twice", where, s.id));
  if (s.from_node == s.to_node) return bad(fmt::format("{}: segment \"{}\" starts and ends at node \"{}\"", where, s.id, s.from_node));
  if (!(s.length_m > 0) || !std::isfinite(s.length_m)) {
    return bad(fmt::format("{}: segment \"{}\" has length {} m; lengths must be positive", where, s.id, s.length_m));
  }
  if (s.lanes < 1 || s.lanes > 16) return bad(fmt::format("{}.properties.lanes: must be an integer from 1 to 16", where));
  if (s.geometry.size() < 2) return bad(fmt::format("{}.geometry: a LineString needs at least two positions", where));
  by_id_[s.id] = segments_.size();
  by_from_.emplace(s.from_node, segments_.size());
  by_to_.emplace(s.to_node, segments_.size());
  segments_.push_back(std::move(s));
  return ok();
}

std::string RoadGraph::to_geojson() const {
  json features = json::array();
  for (const RoadSegment& seg : segments_) {
    json coords = json::array();
    for (const auto& p : seg.geometry) coords.push_back({p.lon, p.lat});
    features.push_back({{"type", "Feature"},
                        {"properties", {{"id", seg.id}, {"from", seg.from_node}, {"to", seg.to_node}, {"length_m", seg.length_m},
                                        {"lanes", seg.lanes}, {"oneway", seg.oneway}, {"name", seg.name}, {"mode", to_string(seg.mode)}}},
                        {"geometry", {{"type", "LineString"}, {"coordinates", coords}}}});
    if (!seg.district.empty()) features.back()["properties"]["district"] = seg.district;
  }
  return json{{"type", "FeatureCollection"}, {"features", features}}.dump();
}

std::vector<std::string> RoadGraph::districts() const {
  std::set<std::string> d;
  for (const RoadSegment& s : segments_) {
    if (!s.district.empty()) d.insert(s.district);
  }
  return {d.begin(), d.end()};
}

Result<RoadGraph> RoadGraph::district_graph(const std::string& district) const {
  std::set<std::string> nodes;
  for (const RoadSegment& s : segments_) {
    if (s.district == district) nodes.insert(s.from_node), nodes.insert(s.to_node);
  }
  if (nodes.empty()) return make_error(ErrorCode::kInvalidArgument, "road graph: no segment belongs to district \"" + district + "\"");
  RoadGraph g;
  for (const RoadSegment& s : segments_) {
    if (s.district == district || nodes.count(s.from_node) || nodes.count(s.to_node)) {
      if (auto st = g.insert(s, "segment " + s.id); !st) return std::move(st).error();
    }
  }
  return g;
}

const RoadSegment* RoadGraph::find(const std::string& id) const {
  auto it = by_id_.find(id);
  return it == by_id_.end() ? nullptr : &segments_[it->second];
}

std::vector<const RoadSegment*> RoadGraph::into(const std::string& node) const {
  std::vector<const RoadSegment*> out;
  for (auto [it, end] = by_to_.equal_range(node); it != end; ++it) out.push_back(&segments_[it->second]);
  return out;
}

std::vector<const RoadSegment*> RoadGraph::out_of(const std::string& node) const {
  std::vector<const RoadSegment*> out;
  for (auto [it, end] = by_from_.equal_range(node); it != end; ++it) out.push_back(&segments_[it->second]);
  return out;
}

std::string OsmLoadReport::summary() const {
  return fmt::format("{} drivable ways → {} segments; {} node references missing from the extract (in {} ways), {} closed loops and {} "
                     "pieces shorter than 0.5 m dropped; {} topology warnings",
                     ways, segments, missing_nodes, ways_with_missing_nodes, loops_dropped, short_pieces_dropped, warnings.size());
}

Result<RoadGraph> RoadGraph::load(const std::filesystem::path& file, OsmLoadReport* report) {
  std::string name = file.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  auto ends = [&](const std::string& suffix) { return name.size() >= suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0; };
  if (ends(".osm") || ends(".pbf") || ends(".osm.bz2") || ends(".osm.gz")) return load_osm(file, report);
  auto g = load_geojson(file);
  if (!g) return g;
  const auto problems = g->problems();
  if (!problems.empty()) {
    std::string all;
    for (const auto& p : problems) all += (all.empty() ? "" : "; ") + p;
    return make_error(ErrorCode::kInvalidArgument, file.string() + ": " + all);
  }
  return g;
}

std::vector<std::string> RoadGraph::problems() const {
  // Strongly connected components of the segment graph (s → t when t leaves s's end node),
  // by an iterative Tarjan.
  const std::size_t n = segments_.size();
  std::vector<std::vector<std::size_t>> next(n);
  for (std::size_t s = 0; s < n; ++s) {
    for (auto [it, end] = by_from_.equal_range(segments_[s].to_node); it != end; ++it) next[s].push_back(it->second);
  }
  std::vector<int> index(n, -1), low(n, 0), comp(n, -1);
  std::vector<bool> on_stack(n, false);
  std::vector<std::size_t> stack;
  int counter = 0, ncomp = 0;
  for (std::size_t root = 0; root < n; ++root) {
    if (index[root] >= 0) continue;
    std::vector<std::pair<std::size_t, std::size_t>> work{{root, 0}};
    while (!work.empty()) {
      auto& [v, k] = work.back();
      if (k == 0) {
        index[v] = low[v] = counter++;
        stack.push_back(v);
        on_stack[v] = true;
      }
      if (k < next[v].size()) {
        const std::size_t w = next[v][k++];
        if (index[w] < 0) {
          work.emplace_back(w, 0);
        } else if (on_stack[w]) {
          low[v] = std::min(low[v], index[w]);
        }
        continue;
      }
      if (low[v] == index[v]) {
        for (;;) {
          const std::size_t w = stack.back();
          stack.pop_back();
          on_stack[w] = false;
          comp[w] = ncomp;
          if (w == v) break;
        }
        ++ncomp;
      }
      const std::size_t done = v;
      work.pop_back();
      if (!work.empty()) low[work.back().first] = std::min(low[work.back().first], low[done]);
    }
  }
  std::vector<std::vector<std::size_t>> members(static_cast<std::size_t>(ncomp));
  for (std::size_t s = 0; s < n; ++s) members[static_cast<std::size_t>(comp[s])].push_back(s);
  std::vector<bool> has_exit(static_cast<std::size_t>(ncomp), false), has_entry(static_cast<std::size_t>(ncomp), false);
  for (std::size_t s = 0; s < n; ++s) {
    for (std::size_t t : next[s]) {
      if (comp[s] != comp[t]) {
        has_exit[static_cast<std::size_t>(comp[s])] = true;
        has_entry[static_cast<std::size_t>(comp[t])] = true;
      }
    }
  }
  std::vector<std::string> out;
  if (ncomp <= 1) return out;
  for (int c = 0; c < ncomp; ++c) {
    const auto& m = members[static_cast<std::size_t>(c)];
    if (m.size() < 2) continue;
    if (!std::all_of(m.begin(), m.end(), [&](std::size_t s) { return segments_[s].oneway; })) continue;
    if (has_exit[static_cast<std::size_t>(c)] && has_entry[static_cast<std::size_t>(c)]) continue;
    std::string ids;
    for (std::size_t k = 0; k < m.size() && k < 8; ++k) ids += (k ? ", " : "") + segments_[m[k]].id;
    if (m.size() > 8) ids += fmt::format(" and {} more", m.size() - 8);
    out.push_back(fmt::format("one-way segments {} form a cycle that traffic can {}", ids,
                              !has_exit[static_cast<std::size_t>(c)] && !has_entry[static_cast<std::size_t>(c)] ? "neither enter nor leave"
                              : !has_exit[static_cast<std::size_t>(c)]                                          ? "enter but never leave"
                                                                                                                : "leave but never enter"));
  }
  return out;
}

GraphSummary RoadGraph::summary() const {
  GraphSummary s;
  s.segments = segments_.size();
  std::set<std::string> nodes;
  for (const auto& seg : segments_) {
    nodes.insert(seg.from_node);
    nodes.insert(seg.to_node);
  }
  s.nodes = nodes.size();
  for (const auto& node : nodes) {
    const std::size_t in = by_to_.count(node), out = by_from_.count(node);
    if (in == 0) ++s.sources;
    else if (out == 0) ++s.sinks;
    else if (in == 1 && out == 1) ++s.straight;
    else if (out == 1) ++s.merges;
    else if (in == 1) ++s.splits;
    else ++s.crossings;
  }
  return s;
}

}  // namespace livemap::hub
