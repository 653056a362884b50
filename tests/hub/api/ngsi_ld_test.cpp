// The NGSI-LD provider's pieces on their own: entities, q, geo-queries, parameters, Accept.
#include <cstdio>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "hub/api/ngsi_ld.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub::ngsi {
namespace {

using nlohmann::json;

RoadSegment segment(const std::string& id, double lon0, double lon1, double lat, int lanes, bool oneway) {
  RoadSegment s;
  s.id = id;
  s.from_node = id + "-a";
  s.to_node = id + "-b";
  s.lanes = lanes;
  s.oneway = oneway;
  s.name = "Street " + id;
  s.geometry = {{lon0, lat}, {lon1, lat}};
  s.length_m = 100;
  return s;
}

SegmentState observed_state(const std::string& id, uint64_t count, double speed_mps, double density) {
  SegmentState s;
  s.segment_id = id;
  s.window_start = UtcTime::from_ms(1'800'000'000'000);
  s.window = std::chrono::seconds(60);
  s.count = count;
  s.flow_vph = static_cast<double>(count) * 60;
  s.speed_mps = speed_mps;
  s.speed_sd_mps = 0.5;
  s.samples = count;
  s.density_vpkm = density;
  s.occupancy = 0.1;
  return s;
}

TEST(NgsiLd, AnObservedEntityHasDateTimesUnitsObservedAtAndTheCamerasNumbers) {
  const RoadSegment seg = segment("s1", -0.9425, -0.9413, 51.4388, 1, true);
  const SegmentState st = observed_state("s1", 12, 12.5, 10);
  const json e = entity({.segment = &seg, .segment_id = "s1", .observed = &st});
  EXPECT_EQ(e["id"], "urn:ngsi-ld:TrafficFlowObserved:s1");
  EXPECT_EQ(e["type"], "TrafficFlowObserved");
  EXPECT_EQ(e["dateObserved"]["value"]["@type"], "DateTime");
  EXPECT_EQ(e["dateObserved"]["value"]["@value"], (st.window_start + st.window).iso8601());
  EXPECT_EQ(e["dateObservedFrom"]["value"]["@value"], st.window_start.iso8601());
  EXPECT_NE(e["dateObserved"], e["dateObservedFrom"]);
  EXPECT_EQ(e["intensity"]["value"], 12.0);
  EXPECT_EQ(e["intensity"]["observedAt"], (st.window_start + st.window).iso8601());
  EXPECT_DOUBLE_EQ(e["averageVehicleSpeed"]["value"].get<double>(), 45.0);
  EXPECT_EQ(e["averageVehicleSpeed"]["unitCode"], "KMH");
  EXPECT_DOUBLE_EQ(e["averageVehicleSpeed"]["standardError"]["value"].get<double>(), 1.8);
  EXPECT_EQ(e["averageHeadwayTime"]["unitCode"], "SEC");
  EXPECT_DOUBLE_EQ(e["averageHeadwayTime"]["value"].get<double>(), 5.0);
  EXPECT_EQ(e["occupancy"]["unitCode"], "C62");
  EXPECT_EQ(e["source"]["value"], "observed");
  EXPECT_EQ(e["congested"]["value"], false);
  EXPECT_EQ(e["laneDirection"]["value"], "forward");
  EXPECT_EQ(e["laneId"]["value"], 1);
  EXPECT_EQ(e["location"]["value"]["type"], "LineString");
  // A two-way, two-lane segment: neither a lane direction nor a lane id; congested at 60 veh/km.
  const RoadSegment two = segment("s2", -0.9413, -0.9401, 51.4388, 2, false);
  const SegmentState jam = observed_state("s2", 12, 2, 60);
  const json j = entity({.segment = &two, .segment_id = "s2", .observed = &jam});
  EXPECT_FALSE(j.contains("laneDirection"));
  EXPECT_FALSE(j.contains("laneId"));
  EXPECT_EQ(j["congested"]["value"], true);
  // vehicleType where the window knows it: all its objects of one vehicle class.
  EXPECT_FALSE(e.contains("vehicleType")) << "no class split";
  SegmentState lorries = observed_state("s2", 6, 8, 5);
  lorries.counts_by_class[static_cast<int>(ObjectClass::kTruck)] = 6;
  EXPECT_EQ(entity({.segment = &two, .segment_id = "s2", .observed = &lorries})["vehicleType"]["value"], "lorry");
  SegmentState mix = lorries;
  mix.counts_by_class[static_cast<int>(ObjectClass::kCar)] = 2;
  EXPECT_FALSE(entity({.segment = &two, .segment_id = "s2", .observed = &mix}).contains("vehicleType"));
  SegmentState walkers = observed_state("s2", 6, 1.4, 5);
  walkers.counts_by_class[static_cast<int>(ObjectClass::kPerson)] = 6;
  EXPECT_FALSE(entity({.segment = &two, .segment_id = "s2", .observed = &walkers}).contains("vehicleType")) << "persons are no vehicle type";
  // Below the privacy floor: the numbers go, the floor says why.
  const SegmentState few = observed_state("s1", 3, 10, 2);
  const json f = entity({.segment = &seg, .segment_id = "s1", .observed = &few}, 5);
  EXPECT_FALSE(f.contains("intensity"));
  EXPECT_FALSE(f.contains("averageVehicleSpeed"));
  EXPECT_EQ(f["intensityBelow"]["value"], 5);
}

TEST(NgsiLd, AnInferredEntityCarriesItsUncertaintyAndSaysSo) {
  const RoadSegment seg = segment("s3", -0.94, -0.93, 51.44, 1, true);
  const infer::SegmentEstimate est{.flow_vph = 360, .flow_sd_vph = 120, .speed_mps = 10, .speed_sd_mps = 2, .observed = false};
  const UtcTime t = UtcTime::from_ms(1'800'000'060'000);
  const json e = entity({.segment = &seg, .segment_id = "s3", .estimate = &est, .estimate_t = t, .estimate_period = std::chrono::seconds(60)});
  EXPECT_EQ(e["source"]["value"], "inferred");
  EXPECT_DOUBLE_EQ(e["intensity"]["value"].get<double>(), 6.0);  // 360 veh/h over one minute
  EXPECT_DOUBLE_EQ(e["intensity"]["standardError"]["value"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(e["averageVehicleSpeed"]["standardError"]["value"].get<double>(), 7.2);
  EXPECT_EQ(e["dateObservedTo"]["value"]["@value"], t.iso8601());
  EXPECT_EQ(e["dateObservedFrom"]["value"]["@value"], (t - std::chrono::seconds(60)).iso8601());
  EXPECT_FALSE(e.contains("occupancy"));
  const json kv = key_values(e);
  EXPECT_EQ(kv["intensity"], 6.0);
  EXPECT_EQ(kv["refRoadSegment"], "urn:ngsi-ld:RoadSegment:s3");
  EXPECT_EQ(kv["location"]["type"], "LineString");
}

TEST(NgsiLd, QFiltersWithComparisonsRangesListsPatternsAndPrecedence) {
  const RoadSegment seg = segment("s1", -0.9425, -0.9413, 51.4388, 1, true);
  const SegmentState st = observed_state("s1", 12, 12.5, 10);
  const json e = entity({.segment = &seg, .segment_id = "s1", .observed = &st});
  auto m = [&](const std::string& q) {
    Query query;
    auto t = parse_q(q);
    EXPECT_TRUE(t) << q << ": " << (t ? "" : t.error().message);
    if (!t) return false;
    query.q = *t;
    return matches(query, e);
  };
  EXPECT_TRUE(m("intensity>10"));
  EXPECT_FALSE(m("intensity>12"));
  EXPECT_TRUE(m("intensity>=12"));
  EXPECT_TRUE(m("intensity==12"));
  EXPECT_TRUE(m("intensity==10..20"));
  EXPECT_FALSE(m("intensity==13..20"));
  EXPECT_TRUE(m("intensity==3,12,40"));
  EXPECT_TRUE(m("averageVehicleSpeed<50;intensity>5"));
  EXPECT_FALSE(m("averageVehicleSpeed<40;intensity>5"));
  EXPECT_TRUE(m("averageVehicleSpeed<40|intensity>5"));
  EXPECT_TRUE(m("(averageVehicleSpeed<40|intensity>5);source==\"observed\""));
  EXPECT_FALSE(m("averageVehicleSpeed<40|intensity>5;source==\"inferred\""));  // ; binds tighter than |
  EXPECT_TRUE(m("name~=^Street"));
  EXPECT_TRUE(m("name!~=^Avenue"));
  EXPECT_TRUE(m("congested==false"));
  EXPECT_TRUE(m("occupancy"));         // exists
  EXPECT_FALSE(m("vehicleType"));      // does not
  EXPECT_TRUE(m("averageVehicleSpeed.standardError<2"));  // a property of a property
  EXPECT_TRUE(m("dateObserved>2027-01-01T00:00:00Z"));     // 1.8e12 ms is January 2027
  EXPECT_TRUE(m("refRoadSegment==urn:ngsi-ld:RoadSegment:s1"));
  for (const char* bad : {"intensity>", "(intensity>1", "intensity>>1", "name~=(", ">3", "intensity>1..3"}) {
    auto r = parse_q(bad);
    EXPECT_FALSE(r) << bad;
  }
}

TEST(NgsiLd, GeoQueriesNearWithinIntersectsDisjoint) {
  const RoadSegment seg = segment("s1", -0.9425, -0.9413, 51.4388, 1, true);  // ~83 m east-west
  const SegmentState st = observed_state("s1", 12, 12.5, 10);
  const json e = entity({.segment = &seg, .segment_id = "s1", .observed = &st});
  auto run = [&](std::map<std::string, std::string> p) {
    Problem problem;
    p.emplace("type", "TrafficFlowObserved");
    auto q = parse_query(p, 1000, &problem);
    EXPECT_TRUE(q) << problem.detail;
    return q && matches(*q, e);
  };
  // A point 111 m north of the segment's middle.
  EXPECT_TRUE(run({{"georel", "near;maxDistance==150"}, {"geometry", "Point"}, {"coordinates", "[-0.9419,51.4398]"}}));
  EXPECT_FALSE(run({{"georel", "near;maxDistance==100"}, {"geometry", "Point"}, {"coordinates", "[-0.9419,51.4398]"}}));
  EXPECT_TRUE(run({{"georel", "near;minDistance==100"}, {"geometry", "Point"}, {"coordinates", "[-0.9419,51.4398]"}}));
  const std::string box = "[[[-0.943,51.438],[-0.941,51.438],[-0.941,51.440],[-0.943,51.440],[-0.943,51.438]]]";
  const std::string west = "[[[-0.950,51.430],[-0.9419,51.430],[-0.9419,51.450],[-0.950,51.450],[-0.950,51.430]]]";
  EXPECT_TRUE(run({{"georel", "within"}, {"geometry", "Polygon"}, {"coordinates", box}}));
  EXPECT_FALSE(run({{"georel", "within"}, {"geometry", "Polygon"}, {"coordinates", west}}));  // only half inside
  EXPECT_TRUE(run({{"georel", "intersects"}, {"geometry", "Polygon"}, {"coordinates", west}}));
  EXPECT_FALSE(run({{"georel", "disjoint"}, {"geometry", "Polygon"}, {"coordinates", west}}));
  EXPECT_TRUE(run({{"georel", "disjoint"}, {"geometry", "Point"}, {"coordinates", "[-0.9419,51.4398]"}}));
  // A crossing street: the lines intersect.
  EXPECT_TRUE(run({{"georel", "intersects"}, {"geometry", "LineString"}, {"coordinates", "[[-0.9419,51.438],[-0.9419,51.440]]"}}));
}

TEST(NgsiLd, ParametersAreCheckedAsTheStandardDoes) {
  auto problem_of = [](std::map<std::string, std::string> p) {
    Problem problem;
    auto q = parse_query(p, 1000, &problem);
    return q ? Problem{200, "", "", ""} : problem;
  };
  EXPECT_EQ(problem_of({}).type, "https://uri.etsi.org/ngsi-ld/errors/BadRequestData");  // nothing to select by
  EXPECT_EQ(problem_of({{"type", "X"}, {"bogus", "1"}}).status, 400);
  EXPECT_EQ(problem_of({{"type", "X"}, {"limit", "5000"}}).status, 403);  // TooManyResults
  EXPECT_EQ(problem_of({{"type", "X"}, {"limit", "0"}}).status, 400);
  EXPECT_EQ(problem_of({{"type", "X"}, {"limit", "0"}, {"count", "true"}}).status, 200);
  EXPECT_EQ(problem_of({{"type", "X"}, {"q", "a>"}}).status, 400);
  EXPECT_EQ(problem_of({{"type", "X"}, {"georel", "near"}, {"geometry", "Point"}, {"coordinates", "[0,0]"}}).status, 400);
  EXPECT_EQ(problem_of({{"type", "X"}, {"georel", "within"}, {"geometry", "Point"}, {"coordinates", "[0,0]"}}).status, 400);
  EXPECT_EQ(problem_of({{"type", "X"}, {"georel", "equals"}, {"geometry", "Point"}, {"coordinates", "[0,0]"}}).status, 422);
  EXPECT_EQ(problem_of({{"type", "X"}, {"georel", "intersects"}, {"geometry", "Polygon"}, {"coordinates", "[[0,0]]"}}).status, 400);
  EXPECT_EQ(problem_of({{"type", "X"}, {"georel", "intersects"}, {"geometry", "Point"}}).status, 400);
  EXPECT_EQ(problem_of({{"type", "X"}, {"options", "keyValues,count"}}).status, 200);
  EXPECT_EQ(problem_of({{"type", "X"}, {"options", "fancy"}}).status, 400);
  EXPECT_EQ(problem_of({{"attrs", "intensity"}}).status, 200);
  const Problem p = bad_request("x");
  EXPECT_EQ(p.body()["title"], "Bad request data");
  EXPECT_EQ(p.body()["status"], 400);
}

TEST(NgsiLd, AcceptPicksTheRepresentation) {
  EXPECT_EQ(negotiate(std::nullopt), "application/json");
  EXPECT_EQ(negotiate(std::string("application/ld+json")), "application/ld+json");
  EXPECT_EQ(negotiate(std::string("application/geo+json, application/json;q=0.5")), "application/geo+json");
  EXPECT_EQ(negotiate(std::string("text/html,*/*;q=0.8")), "application/json");
  EXPECT_EQ(negotiate(std::string("text/html")), std::nullopt);
  EXPECT_EQ(negotiate(std::string("application/ld+json;q=0, text/html")), std::nullopt);
}


// Observed, inferred, floored and two-way entities in the simplified form, checked by a
// third-party JSON-Schema validator (Debian's python3-jsonschema) against the constraints of
// the Smart Data Model (tests/hub/api/sdm/README.md says how the schema was made).
TEST(NgsiLd, EntitiesPassTheSmartDataModelSchema) {
  const RoadSegment one = segment("s1", -0.9425, -0.9413, 51.4388, 1, true);
  const RoadSegment two = segment("s2", -0.9413, -0.9401, 51.4388, 2, false);
  const SegmentState st = observed_state("s1", 12, 12.5, 10);
  const SegmentState jam = observed_state("s2", 40, 1.5, 70);
  const SegmentState few = observed_state("s1", 2, 10, 1);
  SegmentState buses = observed_state("s2", 8, 9, 4);
  buses.counts_by_class[static_cast<int>(ObjectClass::kBus)] = 8;
  const infer::SegmentEstimate est{.flow_vph = 360, .flow_sd_vph = 120, .speed_mps = 10, .speed_sd_mps = 2, .observed = false};
  const UtcTime t = UtcTime::from_ms(1'800'000'060'000);
  const std::vector<json> entities = {
      key_values(entity({.segment = &one, .segment_id = "s1", .observed = &st})),
      key_values(entity({.segment = &two, .segment_id = "s2", .observed = &jam})),
      key_values(entity({.segment = &one, .segment_id = "s1", .observed = &few}, 5)),
      key_values(entity({.segment = &two, .segment_id = "s2", .estimate = &est, .estimate_t = t, .estimate_period = std::chrono::seconds(60)})),
      key_values(entity({.segment = nullptr, .segment_id = "far", .observed = &st})),
      key_values(entity({.segment = &two, .segment_id = "s2", .observed = &buses}))};
  test::TempDir dir;
  const auto schema = test::source_dir() / "tests/hub/api/sdm/TrafficFlowObserved.keyValues.schema.json";
  auto validate = [&](const json& e, const std::string& name) {
    const auto file = dir / (name + ".json");
    std::ofstream(file) << e.dump();
    const std::string cmd = "/usr/bin/python3 -W ignore -m jsonschema -i " + file.string() + " " + schema.string() + " 2>&1";
    std::string out;
    FILE* p = ::popen(cmd.c_str(), "r");
    char buf[4096];
    for (std::size_t n; p && (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
    const int status = p ? ::pclose(p) : -1;
    return std::make_pair(WIFEXITED(status) ? WEXITSTATUS(status) : -1, out);
  };
  for (std::size_t i = 0; i < entities.size(); ++i) {
    const auto [rc, out] = validate(entities[i], "e" + std::to_string(i));
    EXPECT_EQ(rc, 0) << entities[i].dump() << "\n" << out;
  }
  // The validator is not a rubber stamp: a bidirectional lane and a string speed fail.
  json bad = entities[0];
  bad["laneDirection"] = "bidirectional";
  EXPECT_NE(validate(bad, "bad1").first, 0);
  bad = entities[0];
  bad["averageVehicleSpeed"] = "45";
  EXPECT_NE(validate(bad, "bad2").first, 0);
  bad = entities[0];
  bad.erase("dateObserved");
  EXPECT_NE(validate(bad, "bad3").first, 0);
}

}  // namespace
}  // namespace livemap::hub::ngsi
