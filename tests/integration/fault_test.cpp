// Fault tests of the edge–hub link (issue: edge–hub link, item 7): the hub killed repeatedly
// during ingest, an edge killed and restarted, the hub down for a while as edges keep
// measuring. After each, every reliable record the edges produced is in the database exactly
// once (by sequence number) and the file passes PRAGMA integrity_check. The edges are
// livemap-bench edge-sim processes: the real outbox, sender and DDS link.
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <map>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/sqlite/sqlite.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

double outage_s() {
  const char* v = std::getenv("LIVEMAP_FAULT_OUTAGE_S");
  return v ? std::atof(v) : 15.0;
}

struct Rig {
  test::TempDir dir;
  int domain = test::unique_domain_id();
  uint16_t port = test::free_port();
  std::unique_ptr<test::Process> hub;
  std::map<std::string, std::unique_ptr<test::Process>> edges;
  int hub_starts = 0;

  Rig() {
    std::ofstream cfg(dir / "hub.yaml");
    cfg << "id: hub-fault\nsite: {name: fault, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
        << "http: {bind_address: 127.0.0.1, port: " << port << "}\n"
        << "database: {path: " << (dir / "hub.sqlite3").string() << "}\n"
        << "cameras: [{id: sim-0}, {id: sim-1}]\ndds: {domain_id: " << domain << "}\nlog_level: info\n";
  }
  void start_hub() {
    hub = std::make_unique<test::Process>(test::bin_dir() / "livemap-hub", std::vector<std::string>{"--config", (dir / "hub.yaml").string()},
                                          dir / ("hub-" + std::to_string(hub_starts++) + ".log"));
    ASSERT_TRUE(test::eventually([&] { return test::http_get(port, "/healthz").status == 200; }, 20s)) << "hub did not start";
  }
  void kill_hub() {
    hub->signal(SIGKILL);
    hub->wait(10s);
  }
  void start_edge(const std::string& camera, double rate = 200) {
    const int n = static_cast<int>(edges.size());
    edges[camera] = std::make_unique<test::Process>(
        test::bin_dir() / "livemap-bench",
        std::vector<std::string>{"edge-sim", "--camera", camera, "--domain", std::to_string(domain), "--outbox-dir", (dir / "outbox").string(),
                                 "--rate", std::to_string(rate), "--segments", "50", "--resend-after", "2", "--drain", "120"},
        dir / (camera + "-" + std::to_string(n) + ".log"));
  }
  // Stops an edge (it drains its outbox first) and returns the first and last seq it assigned.
  std::pair<uint64_t, uint64_t> finish_edge(const std::string& camera) {
    auto& p = edges.at(camera);
    p->signal(SIGTERM);
    auto rc = p->wait(150s);
    EXPECT_TRUE(rc && *rc == 0) << camera << " did not drain and exit";
    // The last line of the newest log of this camera is its JSON summary.
    uint64_t first = 0, last = 0;
    for (const auto& e : fs::directory_iterator(dir.path())) {
      const std::string name = e.path().filename().string();
      if (name.rfind(camera + "-", 0) != 0) continue;
      std::ifstream in(e.path());
      for (std::string line; std::getline(in, line);) {
        if (line.rfind("{\"acked_seq\"", 0) == 0) {
          auto j = nlohmann::json::parse(line);
          EXPECT_EQ(j["depth"], 0) << camera << ": the outbox still held records at exit";
          EXPECT_EQ(j["dropped"], 0);
          last = std::max(last, j["last_seq"].get<uint64_t>());
          first = j["first_seq"].get<uint64_t>();
        }
      }
    }
    std::printf("%s produced seq %llu..%llu\n", camera.c_str(), static_cast<unsigned long long>(first), static_cast<unsigned long long>(last));
    return {first, last};
  }
  // Every seq first..last of the camera is in the database exactly once.
  void expect_exactly_once(const std::string& camera, std::pair<uint64_t, uint64_t> range) {
    const auto [first, last] = range;
    const int64_t n = last >= first && first > 0 ? static_cast<int64_t>(last - first + 1) : 0;
    auto db = sql::Database::open(dir / "hub.sqlite3", true);
    ASSERT_TRUE(db) << db.error().message;
    const std::string where = " FROM segment_observation WHERE camera_id = '" + camera + "'";
    EXPECT_GT(n, 0) << camera;
    EXPECT_EQ(*db->query_int("SELECT COUNT(*)" + where), n) << camera;
    EXPECT_EQ(*db->query_int("SELECT COUNT(DISTINCT seq)" + where), n) << camera;
    EXPECT_EQ(*db->query_int("SELECT COALESCE(MIN(seq), 0)" + where), static_cast<int64_t>(first)) << camera;
    EXPECT_EQ(*db->query_int("SELECT COALESCE(MAX(seq), 0)" + where), static_cast<int64_t>(last)) << camera;
    EXPECT_EQ(*db->query_text("PRAGMA integrity_check"), "ok");
  }
};

TEST(Fault, HubKilledRepeatedlyDuringIngestLosesNothing) {
  Rig rig;
  rig.start_hub();
  rig.start_edge("sim-0");
  rig.start_edge("sim-1");
  std::this_thread::sleep_for(3s);
  for (int i = 0; i < 5; ++i) {
    rig.kill_hub();
    std::this_thread::sleep_for(500ms);
    rig.start_hub();
    std::this_thread::sleep_for(std::chrono::milliseconds(1500 + 500 * i));
  }
  const auto last0 = rig.finish_edge("sim-0");
  const auto last1 = rig.finish_edge("sim-1");
  EXPECT_GT(last0.second - last0.first, 1000u) << "the edge measured through the kills";
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);
  rig.expect_exactly_once("sim-0", last0);
  rig.expect_exactly_once("sim-1", last1);
}

TEST(Fault, EdgeKilledAndRestartedContinuesItsSequence) {
  Rig rig;
  rig.start_hub();
  rig.start_edge("sim-0");
  std::this_thread::sleep_for(3s);
  for (int i = 0; i < 3; ++i) {
    rig.edges.at("sim-0")->signal(SIGKILL);
    rig.edges.at("sim-0")->wait(10s);
    rig.start_edge("sim-0");
    std::this_thread::sleep_for(2s);
  }
  const auto last = rig.finish_edge("sim-0");
  EXPECT_GT(last.second - last.first, 1000u);
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);
  rig.expect_exactly_once("sim-0", last);
}

TEST(Fault, HubDownForAWhileAsEdgesKeepMeasuring) {
  Rig rig;
  rig.start_hub();
  rig.start_edge("sim-0");
  rig.start_edge("sim-1");
  std::this_thread::sleep_for(2s);
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);
  std::this_thread::sleep_for(std::chrono::duration<double>(outage_s()));
  rig.start_hub();
  std::this_thread::sleep_for(2s);
  const auto last0 = rig.finish_edge("sim-0");
  const auto last1 = rig.finish_edge("sim-1");
  EXPECT_GT(last0.second - last0.first, static_cast<uint64_t>(200 * outage_s())) << "records made during the outage count too";
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);
  rig.expect_exactly_once("sim-0", last0);
  rig.expect_exactly_once("sim-1", last1);
}

TEST(Fault, AWipedOutboxLosesNothingAndASecondProcessOnAnOutboxIsRefused) {
  Rig rig;
  rig.start_hub();
  rig.start_edge("sim-0");
  std::this_thread::sleep_for(3s);
  // A second process on the same camera's outbox is refused at once, naming the holder.
  test::Process twin(test::bin_dir() / "livemap-bench",
                     {"edge-sim", "--camera", "sim-0", "--domain", std::to_string(rig.domain), "--outbox-dir", (rig.dir / "outbox").string()},
                     rig.dir / "twin.log");
  auto twin_rc = twin.wait(20s);
  ASSERT_TRUE(twin_rc);
  EXPECT_NE(*twin_rc, 0);
  EXPECT_NE(test::read_file(rig.dir / "twin.log").find("is in use by another process (pid"), std::string::npos);
  const auto first_life = rig.finish_edge("sim-0");

  // The operator wipes the outbox directory and the camera starts again.
  fs::remove_all(rig.dir / "outbox");
  for (const auto& e : fs::directory_iterator(rig.dir.path())) {
    if (e.path().filename().string().rfind("sim-0-", 0) == 0) fs::rename(e.path(), rig.dir / ("first-life-" + e.path().filename().string()));
  }
  rig.edges.erase("sim-0");
  rig.start_edge("sim-0");
  std::this_thread::sleep_for(3s);
  const auto second_life = rig.finish_edge("sim-0");
  EXPECT_GT(second_life.first, first_life.second) << "the new outbox starts past every seq of the old one";
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);

  auto db = sql::Database::open(rig.dir / "hub.sqlite3", true);
  ASSERT_TRUE(db);
  const int64_t produced = static_cast<int64_t>(first_life.second - first_life.first + 1 + second_life.second - second_life.first + 1);
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'sim-0'"), produced)
      << "both lives stored, none taken for a duplicate";
  EXPECT_EQ(*db->query_int("SELECT COUNT(DISTINCT seq) FROM segment_observation WHERE camera_id = 'sim-0'"), produced);
  EXPECT_EQ(*db->query_text("PRAGMA integrity_check"), "ok");
}

}  // namespace
}  // namespace livemap
