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
  fs::path db_path;

  explicit Rig(fs::path database = {}) : db_path(database.empty() ? dir / "hub.sqlite3" : std::move(database)) {
    std::ofstream cfg(dir / "hub.yaml");
    cfg << "id: hub-fault\nsite: {name: fault, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
        << "http: {bind_address: 127.0.0.1, port: " << port << "}\n"
        << "database: {path: " << db_path.string() << "}\n"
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
    auto db = sql::Database::open(db_path, true);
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

// A small filesystem of its own for the database; unmounted at the end.
struct SmallDisk {
  fs::path at;
  bool mounted = false;
  SmallDisk(const fs::path& dir, int megabytes) : at(dir / "disk") {
    fs::create_directories(at);
    const std::string cmd = "mount -t tmpfs -o size=" + std::to_string(megabytes) + "m livemap-test " + at.string() + " 2>/dev/null";
    mounted = std::system(cmd.c_str()) == 0;
  }
  ~SmallDisk() {
    if (mounted) (void)std::system(("umount -l " + at.string()).c_str());
  }
  // Fills the disk with `name` until writes fail.
  void fill(const std::string& name) const {
    std::ofstream out(at / name, std::ios::binary);
    const std::string mb(1 << 20, 'x');
    while (out.write(mb.data(), static_cast<std::streamsize>(mb.size())) && out.flush()) {
    }
  }
};

std::size_t count_lines(const fs::path& log, const std::string& needle) {
  std::ifstream in(log);
  std::size_t n = 0;
  for (std::string line; std::getline(in, line);) n += line.find(needle) != std::string::npos ? 1 : 0;
  return n;
}

// libfaketime (Debian's faketime) shifts an edge's wall clock; the monotonic clock stays real.
const fs::path kFaketime = "/usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1";

TEST(Fault, EdgeClocksAheadBehindAndSteppingLoseNothing) {
  if (!fs::exists(kFaketime)) GTEST_SKIP() << kFaketime << " is missing (Debian package faketime): clock fault test skipped";
  Rig rig;
  rig.start_hub();
  // sim-0 an hour ahead for its whole life; sim-1 right at first, then a step back of an hour.
  test::write_file(rig.dir / "sim-1.faketime", "+0");
  auto edge = [&](const std::string& camera, const std::string& faketime_env) {
    return std::make_unique<test::Process>(
        "/usr/bin/env",
        std::vector<std::string>{"LD_PRELOAD=" + kFaketime.string(), faketime_env, "FAKETIME_DONT_FAKE_MONOTONIC=1", "FAKETIME_CACHE_DURATION=1",
                                 (test::bin_dir() / "livemap-bench").string(), "edge-sim", "--camera", camera, "--domain", std::to_string(rig.domain),
                                 "--outbox-dir", (rig.dir / "outbox").string(), "--rate", "100", "--segments", "20", "--resend-after", "2",
                                 "--drain", "120"},
        rig.dir / (camera + "-0.log"));
  };
  rig.edges["sim-0"] = edge("sim-0", "FAKETIME=+1h");
  rig.edges["sim-1"] = edge("sim-1", "FAKETIME_TIMESTAMP_FILE=" + (rig.dir / "sim-1.faketime").string());
  auto cameras = [&] {
    std::map<std::string, nlohmann::json> out;
    const auto r = test::http_get(rig.port, "/api/v1/cameras");
    if (r.status != 200) return out;
    const auto doc = nlohmann::json::parse(r.body);  // kept: a range-for over a temporary's member dangles
    for (const auto& c : doc["cameras"]) out[c["id"].get<std::string>()] = c;
    return out;
  };
  ASSERT_TRUE(test::eventually([&] { auto c = cameras(); return c["sim-0"]["online"] == true && c["sim-1"]["online"] == true; }, 20s))
      << "a camera whose clock is an hour ahead is seen";
  int offline_samples = 0, samples = 0;
  auto watch = [&](std::chrono::seconds for_how_long) {
    const auto until = std::chrono::steady_clock::now() + for_how_long;
    while (std::chrono::steady_clock::now() < until) {
      auto c = cameras();
      ++samples;
      offline_samples += (c["sim-0"]["online"] != true) + (c["sim-1"]["online"] != true);
      std::this_thread::sleep_for(250ms);
    }
  };
  watch(4s);
  test::write_file(rig.dir / "sim-1.faketime", "-1h");  // the step back
  watch(8s);
  EXPECT_EQ(offline_samples, 0) << "of " << samples << " samples: a camera went offline for its clock";
  auto c = cameras();
  EXPECT_NEAR(c["sim-0"]["clock"]["offset_s"].get<double>(), 3600, 2);
  EXPECT_EQ(c["sim-0"]["clock"]["fault"], true);
  EXPECT_NEAR(c["sim-1"]["clock"]["offset_s"].get<double>(), -3600, 2) << "the step back was taken";
  EXPECT_GE(c["sim-1"]["clock"]["steps"].get<int>(), 1);
  const std::string metrics = test::http_get(rig.port, "/metrics").body;
  EXPECT_NE(metrics.find("livemap_camera_clock_fault{camera=\"sim-0\"} 1"), std::string::npos);
  const auto r0 = rig.finish_edge("sim-0");
  const auto r1 = rig.finish_edge("sim-1");
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);
  rig.expect_exactly_once("sim-0", r0);
  rig.expect_exactly_once("sim-1", r1);
  auto db = sql::Database::open(rig.db_path, true);
  ASSERT_TRUE(db);
  const int64_t n0 = *db->query_int("SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'sim-0'");
  const int64_t corrected0 = *db->query_int(
      "SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'sim-0' AND clock_correction_ms BETWEEN 3598000 AND 3602000");
  std::printf("clock +1 h: %lld of %lld records corrected by the camera's offset\n", static_cast<long long>(corrected0), static_cast<long long>(n0));
  EXPECT_EQ(corrected0, n0) << "every record of the camera an hour ahead is corrected and flagged";
  const int64_t late = *db->query_int(
      "SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'sim-1' AND ABS(window_start_ms - t_received_ms) > 120000");
  std::printf("clock stepping back 1 h: %lld records stored more than 2 min from their receipt time\n", static_cast<long long>(late));
  EXPECT_EQ(*db->query_int("SELECT COUNT(*) FROM rejected_record"), 0) << "nothing refused for its clock";
}

TEST(Fault, ABackupOfARunningHubIsConsistentAndComplete) {
  Rig rig;
  rig.start_hub();
  rig.start_edge("sim-0", 400);
  std::this_thread::sleep_for(4s);
  // A plain copy of the main file misses what is still in the WAL.
  fs::copy_file(rig.db_path, rig.dir / "plain-copy.sqlite3");
  const double committed = test::metric(rig.port, "livemap_store_committed_total");
  const auto r = test::run_cli("livemap-hub", {"backup", "--config", (rig.dir / "hub.yaml").string(), "--to", (rig.dir / "backup.sqlite3").string(), "--json"},
                               rig.dir);
  ASSERT_EQ(r.rc, 0) << r.out;
  const auto summary = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  EXPECT_EQ(summary["integrity"], "ok");
  std::printf("backup of a running hub: %s\n", summary.dump().c_str());
  auto copy = sql::Database::open(rig.dir / "backup.sqlite3", true);
  ASSERT_TRUE(copy) << copy.error().message;
  const int64_t rows = *copy->query_int("SELECT COUNT(*) FROM segment_observation");
  {
    auto plain = sql::Database::open(rig.dir / "plain-copy.sqlite3", true);
    auto n = plain ? plain->query_int("SELECT COUNT(*) FROM segment_observation") : Result<int64_t>(make_error(ErrorCode::kNotFound, ""));
    std::printf("cp of the main file: %s segment rows; the online backup: %lld\n", n ? std::to_string(*n).c_str() : "no table,",
                static_cast<long long>(rows));
  }
  EXPECT_GT(rows, 0);
  EXPECT_GE(static_cast<double>(rows + *copy->query_int("SELECT COUNT(*) FROM edge_health")), committed * 0.9)
      << "the backup holds what was committed when it started";
  // Consistent: acknowledged seqs are all present in the copy.
  const int64_t acked = *copy->query_int("SELECT acked_seq FROM camera_ack WHERE camera_id = 'sim-0'");
  const int64_t first = *copy->query_int("SELECT MIN(seq) FROM segment_observation WHERE camera_id = 'sim-0'");
  EXPECT_EQ(*copy->query_int("SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'sim-0' AND seq <= " + std::to_string(acked)),
            acked - first + 1);
  // Refused: a backup onto the database itself.
  const auto self = test::run_cli("livemap-hub", {"backup", "--database", rig.db_path.string(), "--to", rig.db_path.string()}, rig.dir);
  EXPECT_EQ(self.rc, 2);
  EXPECT_NE(self.out.find("is the database itself"), std::string::npos) << self.out;
  const auto range = rig.finish_edge("sim-0");
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);
  rig.expect_exactly_once("sim-0", range);
  // The restore is the copy put in place of the database while the hub is stopped.
  fs::copy_file(rig.dir / "backup.sqlite3", rig.db_path, fs::copy_options::overwrite_existing);
  fs::remove(rig.db_path.string() + "-wal");
  fs::remove(rig.db_path.string() + "-shm");
  rig.start_hub();
  EXPECT_EQ(test::http_get(rig.port, "/healthz").status, 200) << "a hub starts on the restored copy";
}

TEST(Fault, DiskFullIsReportedAndRecoversOnceSpaceReturnsLosingNothing) {
  test::TempDir scratch;
  SmallDisk disk(scratch.path(), 8);
  if (!disk.mounted) GTEST_SKIP() << "mounting a tmpfs is not allowed here (needs root or CAP_SYS_ADMIN): disk-full test skipped";
  Rig rig(disk.at / "hub.sqlite3");
  rig.start_hub();
  // 1 MB set aside to free later; the rest of the disk filled but for what the database holds.
  { std::ofstream spare(disk.at / "spare-1m", std::ios::binary); spare << std::string(1 << 20, 's'); }
  rig.start_edge("sim-0", 400);
  std::this_thread::sleep_for(2s);
  disk.fill("filler");
  const auto t_filled = std::chrono::steady_clock::now();
  ASSERT_TRUE(test::eventually([&] { return test::http_get(rig.port, "/healthz").status == 503; }, 60s, 50ms))
      << "/healthz never reported the full disk";
  const auto t_reported = std::chrono::steady_clock::now();
  const auto body = nlohmann::json::parse(test::http_get(rig.port, "/healthz").body);
  EXPECT_EQ(body["status"], "degraded");
  EXPECT_NE(body["store"]["fault"].get<std::string>().find("disk full"), std::string::npos);
  EXPECT_EQ(test::metric(rig.port, "livemap_store_fault"), 1);
  const fs::path hub_log = rig.dir / "hub-0.log";
  const std::size_t lines_at_fault = count_lines(hub_log, "hub.store");
  std::this_thread::sleep_for(10s);
  const std::size_t store_lines = count_lines(hub_log, "hub.store") - lines_at_fault;
  EXPECT_LE(store_lines, 10u) << "at most one store log line a second while the disk stays full";

  // 1 MB comes back: the hub checkpoints, writes and acknowledges again within 10 s.
  const double committed_before = test::metric(rig.port, "livemap_store_committed_total");
  fs::remove(disk.at / "spare-1m");
  const auto t_freed = std::chrono::steady_clock::now();
  ASSERT_TRUE(test::eventually([&] { return test::metric(rig.port, "livemap_store_committed_total") > committed_before; }, 10s, 50ms))
      << "no write committed within 10 s of freeing 1 MB";
  const auto t_resumed = std::chrono::steady_clock::now();
  std::printf("disk full: /healthz 503 %.2f s after the disk filled; %zu store log lines in 10 s full; first commit %.2f s after 1 MB was freed\n",
              std::chrono::duration<double>(t_reported - t_filled).count(), store_lines,
              std::chrono::duration<double>(t_resumed - t_freed).count());
  // Room for the rest, then every record the edge made is in the database exactly once.
  fs::remove(disk.at / "filler");
  ASSERT_TRUE(test::eventually([&] { return test::http_get(rig.port, "/healthz").status == 200; }, 30s, 100ms));
  const auto range = rig.finish_edge("sim-0");
  rig.hub->signal(SIGTERM);
  rig.hub->wait(30s);
  rig.expect_exactly_once("sim-0", range);
}

}  // namespace
}  // namespace livemap
