// MQTT as a city system meets it, on real processes: livemap-edge replays the PETS video at its
// real rate over loopback DDS, livemap-hub publishes to Debian's mosquitto. The broker is
// stopped for 60 s in the middle of the replay: ingest must go on and lose nothing, and once the
// broker is back (without its retained messages: persistence is off) a new subscriber must find
// every topic equal to what the hub serves over HTTP within one publishing period. Killing the
// hub leaves its last will, status offline.
#include <csignal>
#include <regex>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support/mqtt.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

constexpr const char* kPrefix = "livemap/pets-2009-s2-reading-whiteknights/";
constexpr double kPeriodS = 5;  // mqtt.period_s
constexpr auto kOutage = 60s;

double records(uint16_t port, const std::string& kind) {
  return test::metric(port, "livemap_ingest_records_total{record=\"" + kind + "\"}");
}

double rejected(uint16_t port) {
  const auto r = test::http_get(port, "/metrics");
  double sum = 0;
  const std::regex line("livemap_ingest_rejected_total\\{[^}]*\\} ([0-9.e+]+)");
  for (auto it = std::sregex_iterator(r.body.begin(), r.body.end(), line); it != std::sregex_iterator(); ++it) sum += std::stod((*it)[1]);
  return sum;
}

// Segment id → the properties /api/v1/segments serves now, as MQTT carries them (no age_s).
std::map<std::string, json> hub_segments(uint16_t port) {
  std::map<std::string, json> out;
  const auto r = test::http_get(port, "/api/v1/segments");
  if (r.status != 200) {
    out["(HTTP " + std::to_string(r.status) + ")"] = r.body;
    return out;
  }
  const json body = json::parse(r.body);  // kept alive for the loop
  for (const auto& f : body["features"]) {
    json p = f["properties"];
    p.erase("age_s");
    out[p["id"].get<std::string>()] = p;
  }
  return out;
}

// The topics whose retained payload differs from the hub's state (empty: all current).
std::vector<std::string> stale_topics(uint16_t port, const test::MqttSubscriber& sub) {
  std::vector<std::string> stale;
  const auto segments = hub_segments(port);
  if (segments.empty()) return {"(no segments from the hub)"};
  if (segments.begin()->first.front() == '(') return {segments.begin()->first + " " + segments.begin()->second.dump()};
  for (const auto& [id, props] : segments) {
    const auto r = sub.get(kPrefix + ("segments/" + id));
    if (!r || json::parse(r->payload) != props) stale.push_back("segments/" + id);
  }
  const auto cams = json::parse(test::http_get(port, "/api/v1/cameras").body)["cameras"];
  for (const auto& c : cams) {
    const auto r = sub.get(kPrefix + ("cameras/" + c["id"].get<std::string>()));
    if (!r || json::parse(r->payload)["online"] != c["online"]) stale.push_back("cameras/" + c["id"].get<std::string>());
  }
  const auto status = sub.get(std::string(kPrefix) + "status");
  if (!status || status->payload != "{\"online\":true}") stale.push_back("status");
  return stale;
}

TEST(MqttIntegration, ABrokerAwayForAMinuteLosesNoRecordAndIsCurrentWithinOnePeriodOfItsReturn) {
  test::TempDir dir;
  test::MqttBroker broker(dir);
  ASSERT_TRUE(broker.start()) << broker.log();
  const int domain = test::unique_domain_id();
  const uint16_t port = test::free_port();
  test::Process hub(test::bin_dir() / "livemap-hub",
                    {"--config", (test::source_dir() / "config/hub.yaml").string(), "--set", "database.path=" + (dir / "hub.sqlite3").string(),
                     "--set", "http.port=" + std::to_string(port), "--set", "dds.domain_id=" + std::to_string(domain),
                     "--set", "http.anonymous_scope=public",  // what MQTT publishes: the aggregation floor applies
                     "--set", "http.rate_limit_per_s=0",
                     "--set", "mqtt.host=127.0.0.1", "--set", "mqtt.port=" + std::to_string(broker.port()),
                     "--set", "mqtt.period_s=" + std::to_string(kPeriodS)},
                    dir / "hub.log");
  auto logs = [&] { return "hub log:\n" + test::read_file(dir / "hub.log") + "\nedge log:\n" + test::read_file(dir / "edge.log"); };
  ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s)) << logs();
  test::Process edge(test::bin_dir() / "livemap-edge",
                     {"--config", (test::source_dir() / "config/cameras/pets-view001.yaml").string(),
                      "--set", "source.uri=" + test::shared_data("video/pets2009-s2l1/vtest.avi").string(),
                      "--set", "dds.domain_id=" + std::to_string(domain), "--set", "georef.cache_dir=" + (dir / "cache").string(),
                      "--set", "outbox.dir=" + (dir / "outbox").string()},
                     dir / "edge.log");
  {
    test::MqttSubscriber sub(broker.port(), std::string(kPrefix) + "#");
    ASSERT_TRUE(test::eventually([&] {
      auto c = sub.get(std::string(kPrefix) + "cameras/pets-view001");
      return c && json::parse(c->payload)["online"] == true && records(port, "ObjectState") > 0;
    }, 30s)) << "the camera comes online on MQTT\n" << logs();
  }

  // The broker goes away for a minute in the middle of the replay.
  const double health_before = records(port, "EdgeHealth"), objects_before = records(port, "ObjectState");
  broker.stop();
  ASSERT_TRUE(test::eventually([&] { return test::metric(port, "livemap_mqtt_connected") == 0; }, 10s)) << logs();
  std::this_thread::sleep_for(kOutage);
  const double health_during = records(port, "EdgeHealth") - health_before;
  const double objects_during = records(port, "ObjectState") - objects_before;
  // Ingest never waited on the broker: a heartbeat a second and the live objects kept coming.
  EXPECT_GE(health_during, 55) << logs();
  EXPECT_GT(objects_during, 100) << logs();
  const auto camera = json::parse(test::http_get(port, "/api/v1/cameras/pets-view001").body);
  EXPECT_TRUE(camera["online"].get<bool>()) << camera.dump();
  EXPECT_LE(camera["outbox_depth"].get<int>(), 20) << "the edge's records were acknowledged all along: " << camera.dump();

  ASSERT_TRUE(broker.start()) << broker.log();
  const auto back = std::chrono::steady_clock::now();
  test::MqttSubscriber sub(broker.port(), std::string(kPrefix) + "#");
  std::vector<std::string> stale;
  ASSERT_TRUE(test::eventually([&] { return (stale = stale_topics(port, sub)).empty(); }, 30s))
      << "stale after the broker's return: " << testing::PrintToString(stale) << "\n" << logs();
  const double current_after_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - back).count();
  std::printf("MQTT: outage %lld s, %.0f heartbeats and %.0f objects ingested during it; every retained topic current %.2f s after the broker's return\n",
              static_cast<long long>(kOutage.count()), health_during, objects_during, current_after_s);
  EXPECT_LE(current_after_s, kPeriodS + 1.0) << "within one update of the broker's return";

  EXPECT_EQ(test::metric(port, "livemap_store_lost_at_edge_total"), 0) << logs();
  EXPECT_EQ(test::metric(port, "livemap_store_failed_total"), 0) << logs();
  EXPECT_EQ(rejected(port), 0) << logs();
  EXPECT_GE(test::metric(port, "livemap_mqtt_full_publishes_total"), 2);

  // A hub that dies without a goodbye: the broker publishes its will.
  hub.signal(SIGKILL);
  ASSERT_TRUE(hub.wait(5s));
  ASSERT_TRUE(test::eventually([&] {
    auto s = sub.get(std::string(kPrefix) + "status");
    return s && s->payload == "{\"online\":false}";
  }, 60s)) << broker.log();
}

}  // namespace
}  // namespace livemap
