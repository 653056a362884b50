// The federation link with DDS Security between real hub processes on loopback: district and
// city hubs with hub identities from `livemap-provision`'s site CA find each other; a district
// hub without an identity, or with another site's, gets nothing to the city; a hub whose
// identity is d0's cannot speak as d1.
#include <optional>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "common/sqlite/sqlite.hpp"
#include "edge/provision/site_ca.hpp"
#include "tests/support/grid.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using nlohmann::json;

struct Federation {
  test::TempDir dir;
  UtcTime now = SystemClock().utc_now();
  int domain = test::claim_domains(6);  // one per hub's cameras, the federation's the last

  Federation() {
    test::write_grid(dir / "city.geojson", 200, 2);
    EXPECT_TRUE(provision::init_ca({.dir = dir / "ca", .site = "test", .now = now}));
    EXPECT_TRUE(provision::init_ca({.dir = dir / "other-ca", .site = "other", .now = now}));
  }
  // A hub identity for the district `district`, or the city hub's when it is empty.
  fs::path identity(const std::string& ca, const std::string& hub, const std::string& district) {
    auto r = provision::issue_identity({.ca = dir / ca, .hub_id = hub, .district = district, .city = district.empty(),
                                        .out = dir / ("sec-" + hub + "-" + ca), .now = now});
    EXPECT_TRUE(r) << r.error().message;
    return dir / ("sec-" + hub + "-" + ca);
  }
  // A hub on its own cameras' domain `own`, in the federation's (domain + 5).
  std::unique_ptr<test::Process> hub(const std::string& id, int own, const std::string& federation, const fs::path& security, uint16_t port,
                                     const std::string& cameras = "[]") {
    const fs::path cfg = config(id, own, federation, security, port, cameras);
    return std::make_unique<test::Process>(test::bin_dir() / "livemap-hub", std::vector<std::string>{"--config", cfg.string()},
                                           dir / (id + ".log"));
  }
  fs::path config(const std::string& id, int own, const std::string& federation, const fs::path& security, uint16_t port,
                  const std::string& cameras = "[]") {
    const fs::path cfg = dir / (id + ".yaml");
    test::write_file(cfg, "id: " + id + "\nsite: {name: s, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
                          "http: {bind_address: 127.0.0.1, port: " + std::to_string(port) + "}\n"
                          "database: {path: " + (dir / (id + ".sqlite3")).string() + "}\n"
                          "road_graph: " + (dir / "city.geojson").string() + "\ncameras: " + cameras + "\n"
                          "ingest: {max_clock_skew_s: 300}\n"
                          "dds: {domain_id: " + std::to_string(domain + own) +
                          (security.empty() ? std::string() : ", security_dir: " + security.string()) + "}\n"
                          "federation: {" + federation + ", domain_id: " + std::to_string(domain + 5) + ", health_period_s: 0.5}\n"
                          "log_level: info\n");
    return cfg;
  }
  std::string log(const std::string& id) { return test::read_file(dir / (id + ".log")); }
};

std::set<std::string> districts_heard(uint16_t port) {
  std::set<std::string> out;
  const auto r = test::http_get(port, "/api/v1/federation");
  const json j = json::parse(r.body, nullptr, false);
  if (r.status != 200 || !j.is_object() || !j.contains("districts")) return out;
  // The city lists every district of its graph; those it heard have a heartbeat.
  for (const auto& d : j["districts"]) {
    if (d.contains("last_heartbeat") && !d["last_heartbeat"].is_null()) out.insert(d.value("id", "") + "/" + d.value("hub_id", ""));
  }
  return out;
}

TEST(FederationSecurity, OnlyHubsWithTheSitesHubIdentitiesJoinTheFederation) {
  Federation f;
  const uint16_t city_port = test::free_port(), d0_port = test::free_port(), d1_port = test::free_port(), rogue_port = test::free_port(),
                 insider_port = test::free_port();
  auto city = f.hub("hub-city", 0, "role: city", f.identity("ca", "hub-city", ""), city_port);
  auto d0 = f.hub("hub-d0", 1, "role: district, district: d0", f.identity("ca", "hub-d0", "d0"), d0_port, "[{id: cam-a}]");
  // Claims d1 without any identity, and another hub claims it with another site's.
  auto d1 = f.hub("hub-d1", 2, "role: district, district: d1", {}, d1_port);
  auto rogue = f.hub("hub-rogue", 3, "role: district, district: d1", f.identity("other-ca", "hub-rogue", "d1"), rogue_port);
  (void)rogue;  // it may or may not start its own link; either way nothing of it reaches the city
  // A hub of this site whose identity grants d0 claims d1: its link cannot write in d1's
  // partition, and the hub says why and stops.
  auto insider = f.hub("hub-insider", 4, "role: district, district: d1", f.identity("ca", "hub-insider", "d0"), insider_port);
  const auto insider_rc = insider->wait(60s);
  ASSERT_TRUE(insider_rc) << "the insider hub stops\n" << f.log("hub-insider");
  EXPECT_NE(*insider_rc, 0);
  EXPECT_NE(f.log("hub-insider").find("Not Allowed By Security"), std::string::npos) << f.log("hub-insider");
  for (const uint16_t port : {city_port, d0_port, d1_port}) {
    ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 30s))
        << f.log("hub-city") << f.log("hub-d0") << f.log("hub-d1");
  }
  EXPECT_NE(f.log("hub-city").find("DDS Security on"), std::string::npos) << f.log("hub-city");
  ASSERT_TRUE(test::eventually([&] { return districts_heard(city_port).count("d0/hub-d0") == 1; }, 30s))
      << "the provisioned district reaches its city\n" << f.log("hub-city") << f.log("hub-d0");
  // Both intruders have been sending heartbeats all along (every 0.5 s); give them 5 s more.
  std::this_thread::sleep_for(5s);
  EXPECT_EQ(districts_heard(city_port), std::set<std::string>{"d0/hub-d0"}) << f.log("hub-city");
  EXPECT_NE(f.log("hub-d1").find("UNSECURED"), std::string::npos) << "the hub without an identity says so loudly";

  // A provisioned unit of d0 on d0's own secured domain: its windows reach the city, through
  // the district hub's two secured participants (its cameras' link and the federation's).
  auto cam = provision::issue_identity({.ca = f.dir / "ca", .camera_id = "cam-a", .out = f.dir / "sec-cam-a", .now = f.now});
  ASSERT_TRUE(cam) << cam.error().message;
  test::Process edge(test::bin_dir() / "livemap-bench",
                     {"edge-sim", "--camera", "cam-a", "--domain", std::to_string(f.domain + 1), "--outbox-dir", (f.dir / "outbox").string(),
                      "--rate", "10", "--segments", "2", "--seconds", "3", "--drain", "5", "--security-dir", (f.dir / "sec-cam-a").string()},
                     f.dir / "edge.log");
  ASSERT_TRUE(edge.wait(60s));
  auto city_windows = [&] {
    auto db = sql::Database::open(f.dir / "hub-city.sqlite3", true);
    if (!db) return int64_t{-1};
    auto n = db->query_int("SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'cam-a'");
    return n ? *n : int64_t{-1};
  };
  EXPECT_TRUE(test::eventually([&] { return city_windows() >= 20; }, 20s))
      << "cam-a's windows at the city: " << city_windows() << "\n" << test::read_file(f.dir / "edge.log") << f.log("hub-d0");
  for (auto* p : {city.get(), d0.get(), d1.get(), rogue.get()}) p->signal(SIGTERM);
  for (auto* p : {city.get(), d0.get(), d1.get(), rogue.get()}) EXPECT_TRUE(p->wait(30s));
}

// Whether the city holds district `id` live; nullopt when it does not say.
std::optional<bool> district_live(uint16_t port, const std::string& id) {
  const auto r = test::http_get(port, "/api/v1/federation");
  const json j = json::parse(r.body, nullptr, false);
  if (r.status != 200 || !j.is_object() || !j.contains("districts")) return std::nullopt;
  for (const auto& d : j["districts"]) {
    if (d.value("id", "") == id) return d.value("live", false);
  }
  return std::nullopt;
}

// The last heartbeat the city heard from district `id` (empty: none).
std::string heartbeat_of(uint16_t port, const std::string& id) {
  const auto r = test::http_get(port, "/api/v1/federation");
  const json j = json::parse(r.body, nullptr, false);
  if (r.status != 200 || !j.is_object() || !j.contains("districts")) return {};
  for (const auto& d : j["districts"]) {
    if (d.value("id", "") == id && d.contains("last_heartbeat") && d["last_heartbeat"].is_string()) return d["last_heartbeat"].get<std::string>();
  }
  return {};
}

TEST(FederationSecurity, ARevokedDistrictHubIsCutOffWhenTheCityReloadsItsRevocationList) {
  Federation f;
  const uint16_t city_port = test::free_port(), d0_port = test::free_port(), d1_port = test::free_port();
  auto d0_identity = provision::issue_identity({.ca = f.dir / "ca", .hub_id = "hub-d0", .district = "d0", .out = f.dir / "sec-d0", .now = f.now});
  ASSERT_TRUE(d0_identity) << d0_identity.error().message;
  const fs::path city_security = f.identity("ca", "hub-city", "");
  auto city = f.hub("hub-city", 0, "role: city, stale_after_s: 3", city_security, city_port);
  auto d0 = f.hub("hub-d0", 1, "role: district, district: d0", f.dir / "sec-d0", d0_port);
  auto d1 = f.hub("hub-d1", 2, "role: district, district: d1", f.identity("ca", "hub-d1", "d1"), d1_port);
  ASSERT_TRUE(test::eventually([&] { return districts_heard(city_port) == std::set<std::string>{"d0/hub-d0", "d1/hub-d1"}; }, 40s))
      << f.log("hub-city") << f.log("hub-d0") << f.log("hub-d1");
  ASSERT_TRUE(test::eventually([&] { return district_live(city_port, "d0") == true && district_live(city_port, "d1") == true; }, 10s));

  // d0's identity revoked; the new list copied to the city hub, as an operator does.
  auto revoked = provision::revoke_identity(f.dir / "ca", "", d0_identity->serial, f.now);
  ASSERT_TRUE(revoked) << revoked.error().message;
  fs::copy_file(f.dir / "ca/crl.pem", city_security / "crl.pem.new", fs::copy_options::overwrite_existing);
  fs::rename(city_security / "crl.pem.new", city_security / "crl.pem");
  EXPECT_TRUE(test::eventually([&] { return f.log("hub-city").find("reopened with the new revocation list") != std::string::npos; }, 20s))
      << f.log("hub-city");
  EXPECT_TRUE(test::eventually([&] { return district_live(city_port, "d0") == false; }, 30s)) << "the revoked district is cut off\n"
                                                                                               << f.log("hub-city");
  // The city's new link still hears the district whose identity stands (its heartbeats, every
  // 0.5 s, arrive again), and keeps d0 out.
  const std::string d1_heartbeat = heartbeat_of(city_port, "d1");
  EXPECT_TRUE(test::eventually([&] { return heartbeat_of(city_port, "d1") != d1_heartbeat && district_live(city_port, "d1") == true; }, 30s))
      << f.log("hub-city") << f.log("hub-d1");
  std::this_thread::sleep_for(2s);
  EXPECT_EQ(district_live(city_port, "d0"), std::optional<bool>(false)) << f.log("hub-city");
  for (auto* p : {city.get(), d0.get(), d1.get()}) p->signal(SIGTERM);
  for (auto* p : {city.get(), d0.get(), d1.get()}) EXPECT_TRUE(p->wait(30s));
}

}  // namespace
}  // namespace livemap
