// DDS Security with Cyclone's real plugins between real processes on loopback: a hub
// (livemap-hub) and simulated edges (livemap-bench edge-sim, the real outbox and link) with
// identities from `livemap-provision`'s site CA. Only a provisioned unit speaking as its own
// camera gets a record in; the rest deliver none, and the wire carries no record in clear.
#include <unistd.h>

#include <fstream>
#include <map>
#include <thread>

#include <gtest/gtest.h>

#include "common/sqlite/sqlite.hpp"
#include "edge/provision/site_ca.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

struct Site {
  test::TempDir dir;
  UtcTime now = SystemClock().utc_now();
  int domain = test::unique_domain_id();
  uint16_t port = test::free_port();

  void ca(const std::string& name) {
    ASSERT_TRUE(provision::init_ca({.dir = dir / name, .site = "test", .now = now}));
  }
  fs::path identity(const std::string& ca, const std::string& camera, const std::string& out, int days = 30,
                    std::optional<UtcTime> not_before = std::nullopt) {
    auto r = provision::issue_identity({.ca = dir / ca, .camera_id = camera, .out = dir / out, .days = days, .now = now,
                                        .not_before = not_before});
    EXPECT_TRUE(r) << r.error().message;
    return dir / out;
  }
  void hub_config(const fs::path& security_dir, const std::vector<std::string>& cameras) {
    std::string cams;
    for (const auto& c : cameras) cams += "  - {id: " + c + "}\n";
    test::write_file(dir / "hub.yaml", "id: hub-s\nsite: {name: s, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
                                       "http: {bind_address: 127.0.0.1, port: " + std::to_string(port) + "}\n"
                                       "database: {path: " + (dir / "hub.sqlite3").string() + "}\n"
                                       "cameras:\n" + cams + "ingest: {max_clock_skew_s: 300}\n"
                                       "dds: {domain_id: " + std::to_string(domain) +
                                       (security_dir.empty() ? std::string() : ", security_dir: " + security_dir.string()) + "}\n"
                                       "log_level: info\n");
  }
  // An edge-sim run of `seconds` at 20 records/s, draining its outbox for up to 5 s after.
  std::unique_ptr<test::Process> edge(const std::string& camera, const fs::path& security_dir, double seconds,
                                      const std::string& link_camera = "") {
    std::vector<std::string> args = {"edge-sim", "--camera", camera, "--domain", std::to_string(domain), "--outbox-dir",
                                     (dir / ("outbox-" + camera + link_camera)).string(), "--rate", "20", "--seconds",
                                     std::to_string(seconds), "--drain", "5"};
    if (!security_dir.empty()) args.insert(args.end(), {"--security-dir", security_dir.string()});
    if (!link_camera.empty()) args.insert(args.end(), {"--link-camera", link_camera});
    return std::make_unique<test::Process>(test::bin_dir() / "livemap-bench", args, dir / ("edge-" + camera + link_camera + ".log"));
  }
  std::map<std::string, int64_t> stored() {
    std::map<std::string, int64_t> out;
    auto db = sql::Database::open(dir / "hub.sqlite3", true);
    EXPECT_TRUE(db);
    for (const char* cam : {"cam-a", "cam-b", "cam-c", "cam-d", "cam-e"}) {
      out[cam] = *db->query_int(std::string("SELECT COUNT(*) FROM segment_observation WHERE camera_id = '") + cam + "'");
    }
    return out;
  }
};

TEST(DdsSecurity, OnlyAProvisionedUnitSpeakingAsItsOwnCameraGetsRecordsIn) {
  Site site;
  site.ca("ca");
  site.ca("other-ca");
  ASSERT_TRUE(provision::issue_identity({.ca = site.dir / "ca", .hub_id = "hub-s", .out = site.dir / "sec-hub", .now = site.now}));
  const fs::path good = site.identity("ca", "cam-a", "sec-a");
  const fs::path foreign = site.identity("other-ca", "cam-b", "sec-b-foreign");
  // Valid for one day, ten days ago.
  const fs::path expired = site.identity("ca", "cam-c", "sec-c", 1, site.now - std::chrono::hours(24 * 10));
  const fs::path revoked = site.identity("ca", "cam-d", "sec-d");
  auto rv = provision::revoke_identity(site.dir / "ca", "cam-d", std::nullopt, site.now);
  ASSERT_TRUE(rv) << rv.error().message;
  ASSERT_EQ(rv->size(), 1u);
  fs::copy_file(site.dir / "ca/crl.pem", site.dir / "sec-hub/crl.pem", fs::copy_options::overwrite_existing);
  site.hub_config(site.dir / "sec-hub", {"cam-a", "cam-b", "cam-c", "cam-d", "cam-e"});

  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (site.dir / "hub.yaml").string()}, site.dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(site.port, "/healthz").status == 200; }, 20s)) << test::read_file(site.dir / "hub.log");
  EXPECT_NE(test::read_file(site.dir / "hub.log").find("DDS Security on"), std::string::npos);

  auto a = site.edge("cam-a", good, 6);
  auto no_identity = site.edge("cam-e", {}, 6);
  auto other_ca = site.edge("cam-b", foreign, 6);
  auto too_old = site.edge("cam-c", expired, 6);
  auto withdrawn = site.edge("cam-d", revoked, 6);
  // cam-a's identity claiming cam-b: its link cannot even create writers in cam-b's partition.
  auto claims_partition = site.edge("cam-b", good, 6, "cam-b");
  // cam-a's identity in its own partition, with records naming cam-b.
  auto claims_records = site.edge("cam-b", good, 6, "cam-a");
  for (auto* p : {a.get(), no_identity.get(), other_ca.get(), too_old.get(), withdrawn.get(), claims_partition.get(), claims_records.get()}) {
    ASSERT_TRUE(p->wait(60s)) << "an edge-sim did not finish";
  }
  const auto n = site.stored();
  std::printf("records stored by camera: good %lld, no identity %lld, other CA %lld, expired %lld, revoked %lld, cam-b impersonated %lld\n",
              static_cast<long long>(n.at("cam-a")), static_cast<long long>(n.at("cam-e")), static_cast<long long>(n.at("cam-b")),
              static_cast<long long>(n.at("cam-c")), static_cast<long long>(n.at("cam-d")), static_cast<long long>(n.at("cam-b")));
  EXPECT_GE(n.at("cam-a"), 100) << "the provisioned unit's records are stored (6 s at 20/s)";
  EXPECT_EQ(n.at("cam-e"), 0) << "a participant without identity is refused";
  EXPECT_EQ(n.at("cam-b"), 0) << "another CA's identity, and cam-a speaking as cam-b, get nothing in";
  EXPECT_EQ(n.at("cam-c"), 0) << "an expired identity";
  EXPECT_EQ(n.at("cam-d"), 0) << "a revoked identity";
  const std::string a_out = test::read_file(site.dir / "edge-cam-a.log");
  EXPECT_NE(a_out.find("\"depth\":0"), std::string::npos) << "every record of the good unit was acknowledged: " << a_out;
  EXPECT_NE(test::read_file(site.dir / "edge-cam-c.log").find("identity"), std::string::npos)
      << "the expired unit cannot create its participant and names its identity";
  EXPECT_NE(test::read_file(site.dir / "edge-cam-bcam-b.log").find("Not Allowed By Security"), std::string::npos)
      << test::read_file(site.dir / "edge-cam-bcam-b.log");
  const double impersonations = test::metric(site.port, "livemap_ingest_rejected_total{reason=\"impersonation\"}");
  std::printf("impersonating records refused: %.0f\n", impersonations);
  EXPECT_GE(impersonations, 50) << "cam-a's records naming cam-b are counted as impersonation";
  EXPECT_EQ(test::metric(site.port, "livemap_dds_unmatched_writers"), 0);
  hub.signal(SIGTERM);
  EXPECT_TRUE(hub.wait(30s));
}

TEST(DdsSecurity, AUnitRevokedWhileConnectedIsCutOffWhenTheHubReloadsItsList) {
  Site site;
  site.ca("ca");
  ASSERT_TRUE(provision::issue_identity({.ca = site.dir / "ca", .hub_id = "hub-s", .out = site.dir / "sec-hub", .now = site.now}));
  const fs::path a = site.identity("ca", "cam-a", "sec-a");
  site.hub_config(site.dir / "sec-hub", {"cam-a"});
  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (site.dir / "hub.yaml").string()}, site.dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(site.port, "/healthz").status == 200; }, 20s));
  auto edge = site.edge("cam-a", a, 16);
  ASSERT_TRUE(test::eventually([&] { return site.stored().at("cam-a") >= 40; }, 20s)) << "the unit is connected";
  ASSERT_TRUE(provision::revoke_identity(site.dir / "ca", "cam-a", std::nullopt, SystemClock().utc_now()));
  fs::copy_file(site.dir / "ca/crl.pem", site.dir / "sec-hub/crl.pem.new");
  fs::rename(site.dir / "sec-hub/crl.pem.new", site.dir / "sec-hub/crl.pem");  // as an operator's copy should be: atomic
  ASSERT_TRUE(test::eventually([&] { return test::read_file(site.dir / "hub.log").find("DDS link reopened") != std::string::npos; }, 15s))
      << test::read_file(site.dir / "hub.log");
  std::this_thread::sleep_for(2s);  // records the hub had already taken from DDS are committed
  const int64_t at_reload = site.stored().at("cam-a");
  ASSERT_TRUE(edge->wait(60s));
  const int64_t at_end = site.stored().at("cam-a");
  std::printf("revoked while connected: %lld records stored before the reload, %lld after\n", static_cast<long long>(at_reload),
              static_cast<long long>(at_end - at_reload));
  EXPECT_EQ(at_end, at_reload) << "nothing from the revoked unit after the hub reloaded its list";
  EXPECT_EQ(test::http_get(site.port, "/healthz").status, 200);
  hub.signal(SIGTERM);
  EXPECT_TRUE(hub.wait(30s));
}

// The loopback traffic of one edge-hub exchange, captured with tcpdump: unsecured, the
// segment ids the edge measures ("seg-0" ...) are on the wire in clear; secured, none is.
std::string capture_exchange(Site& site, const fs::path& hub_security, const fs::path& edge_security, const std::string& tag) {
  site.hub_config(hub_security, {"cam-a"});
  const fs::path pcap = site.dir / (tag + ".pcap");
  // Only this domain's ports (DDSI: 7400 + 250 x domain, 250 ports), so that tests running
  // beside this one on loopback are not captured.
  const int base = 7400 + 250 * site.domain;
  test::Process dump("/usr/bin/tcpdump",
                     {"-i", "lo", "-U", "-s", "0", "-w", pcap.string(), "udp", "portrange", std::to_string(base) + "-" + std::to_string(base + 249)},
                     site.dir / (tag + "-tcpdump.log"));
  if (!test::eventually([&] { return test::read_file(site.dir / (tag + "-tcpdump.log")).find("listening") != std::string::npos; }, 10s)) {
    return "";
  }
  {
    test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (site.dir / "hub.yaml").string()}, site.dir / (tag + "-hub.log"));
    EXPECT_TRUE(test::eventually([&] { return test::http_get(site.port, "/healthz").status == 200; }, 20s));
    auto edge = site.edge("cam-a", edge_security, 3);
    EXPECT_TRUE(edge->wait(30s));
    hub.signal(SIGTERM);
    EXPECT_TRUE(hub.wait(30s));
  }
  std::this_thread::sleep_for(500ms);
  dump.signal(SIGTERM);
  dump.wait(10s);
  return test::read_file(pcap);
}

TEST(DdsSecurity, NoRecordFieldIsOnTheWireInClear) {
  if (::geteuid() != 0 || !fs::exists("/usr/bin/tcpdump")) GTEST_SKIP() << "needs root and tcpdump to capture loopback traffic";
  Site site;
  site.ca("ca");
  ASSERT_TRUE(provision::issue_identity({.ca = site.dir / "ca", .hub_id = "hub-s", .out = site.dir / "sec-hub", .now = site.now}));
  const fs::path edge = site.identity("ca", "cam-a", "sec-a");
  const std::string plain = capture_exchange(site, {}, {}, "plain");
  ASSERT_FALSE(plain.empty()) << "the capture did not start: " << test::read_file(site.dir / "plain-tcpdump.log");
  // Stored in clear: the control shows the capture sees the records.
  auto count = [](const std::string& bytes, const std::string& needle) {
    std::size_t n = 0;
    for (auto at = bytes.find(needle); at != std::string::npos; at = bytes.find(needle, at + 1)) ++n;
    return n;
  };
  const std::size_t plain_hits = count(plain, "seg-");
  site.port = test::free_port();
  const std::string secured = capture_exchange(site, site.dir / "sec-hub", edge, "secured");
  const std::size_t secured_hits = count(secured, "seg-");
  std::printf("loopback capture: unsecured %zu bytes, %zu segment ids in clear; secured %zu bytes, %zu in clear\n", plain.size(), plain_hits,
              secured.size(), secured_hits);
  EXPECT_GT(plain_hits, 20u) << "the control capture sees the records";
  EXPECT_GT(secured.size(), 10'000u) << "the secured exchange was captured";
  EXPECT_EQ(secured_hits, 0u) << "no segment id in clear";
  // What stays readable is what DDS Security sends in clear by design: participant discovery
  // and the authentication handshake, which carry each identity's certificate (its subject
  // names the camera) and its permissions document (topic and partition names). Endpoint
  // discovery, liveliness and every sample are encrypted.
  std::printf("topic names in clear (permissions documents in the handshake): %zu\n", count(secured, "livemap_SegmentObservation"));
}

}  // namespace
}  // namespace livemap
