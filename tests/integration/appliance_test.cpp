// The unit as systemd and a technician see it, with real processes: livemap-edge and
// livemap-hub tell a notify socket (standing in for systemd's) READY only when they are
// up, WATCHDOG while they work and STOPPING on SIGTERM; an edge whose hub is unreachable
// keeps measuring into its outbox, shows the no-hub-link pattern and reports the outage when
// the hub appears.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdlib>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/sqlite/sqlite.hpp"
#include "tests/support/support.hpp"

namespace livemap {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

// A datagram socket where sd_notify's messages arrive, as systemd's would.
class NotifySocket {
 public:
  explicit NotifySocket(const std::filesystem::path& path) : path_(path) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path.c_str());
    if (fd_ < 0 || ::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) ADD_FAILURE() << "cannot bind " << path;
  }
  ~NotifySocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  // The next message within `timeout`, or none.
  std::optional<std::string> next(std::chrono::milliseconds timeout) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return std::nullopt;
    char buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n <= 0) return std::nullopt;
    return std::string(buf, static_cast<std::size_t>(n));
  }
  // Messages until one contains `what` (returned with those before it), or all within `timeout`.
  std::vector<std::string> until(const std::string& what, std::chrono::milliseconds timeout) {
    std::vector<std::string> seen;
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      auto m = next(std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now()));
      if (!m) break;
      seen.push_back(*m);
      if (m->find(what) != std::string::npos) break;
    }
    return seen;
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

bool has(const std::vector<std::string>& messages, const std::string& what) {
  return std::any_of(messages.begin(), messages.end(), [&](const std::string& m) { return m.find(what) != std::string::npos; });
}

std::string joined(const std::vector<std::string>& messages) {
  std::string s;
  for (const auto& m : messages) s += "[" + m + "] ";
  return s;
}

class ApplianceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    domain = test::unique_domain_id();
    port = test::free_port();
  }
  void TearDown() override {
    ::unsetenv("NOTIFY_SOCKET");
    ::unsetenv("WATCHDOG_USEC");
  }
  // The notify environment the child inherits (as systemd sets it for a Type=notify unit).
  void notify_env(const NotifySocket& s, const char* watchdog_usec) {
    ::setenv("NOTIFY_SOCKET", s.path().c_str(), 1);
    ::setenv("WATCHDOG_USEC", watchdog_usec, 1);
  }
  std::vector<std::string> edge_args(const std::string& uri) const {
    return {"--config", (test::source_dir() / "config/cameras/pets-view001.yaml").string(), "--set", "source.uri=" + uri,
            "--set", "dds.domain_id=" + std::to_string(domain), "--set", "georef.cache_dir=" + (dir / "cache").string(),
            "--set", "outbox.dir=" + (dir / "outbox").string()};
  }
  std::vector<std::string> hub_args() const {
    return {"--config", (test::source_dir() / "config/hub.yaml").string(), "--set", "database.path=" + (dir / "hub.sqlite3").string(),
            "--set", "http.port=" + std::to_string(port), "--set", "dds.domain_id=" + std::to_string(domain)};
  }
  std::string video() const { return test::shared_data("video/pets2009-s2l1/vtest.avi").string(); }
  std::string logs() const { return "\nhub log:\n" + test::read_file(dir / "hub.log") + "\nedge log:\n" + test::read_file(dir / "edge.log"); }

  test::TempDir dir;
  int domain = 0;
  uint16_t port = 0;
};

TEST_F(ApplianceTest, EdgeIsReadyOnceFramesFlowPingsTheWatchdogAndSaysStopping) {
  if (!std::filesystem::exists(video())) GTEST_SKIP() << "no PETS video in ../shared";
  NotifySocket sock(dir / "notify.sock");
  notify_env(sock, "1000000");  // WatchdogSec=1
  test::Process edge(test::bin_dir() / "livemap-edge", edge_args(video()), dir / "edge.log");
  const auto to_ready = sock.until("READY=1", 60s);
  ASSERT_TRUE(has(to_ready, "READY=1")) << joined(to_ready) << logs();
  EXPECT_FALSE(has(to_ready, "WATCHDOG=1")) << "no ping before READY: " << joined(to_ready);
  EXPECT_TRUE(has(to_ready, "STATUS=preparing georeferencing"));
  EXPECT_TRUE(has({to_ready.back()}, "STATUS=capturing camera pets-view001")) << to_ready.back();
  EXPECT_TRUE(has({to_ready.back()}, "; hub link down")) << "no hub runs: " << to_ready.back();
  // WatchdogSec=1: pings at least every half second while the video plays.
  int pings = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < 2s) {
    if (auto m = sock.next(1s); m && m->find("WATCHDOG=1") != std::string::npos) ++pings;
  }
  EXPECT_GE(pings, 4) << "pings in 2 s with a 1 s watchdog";
  edge.signal(SIGTERM);
  const auto at_stop = sock.until("STOPPING=1", 10s);
  EXPECT_TRUE(has(at_stop, "STOPPING=1")) << joined(at_stop);
  EXPECT_EQ(edge.wait(15s), 0) << logs();
}

TEST_F(ApplianceTest, EdgeWithoutItsCameraIsNeverReadyAndNeverPings) {
  NotifySocket sock(dir / "notify.sock");
  notify_env(sock, "1000000");
  // Nothing listens on this port: the stream never opens and the runner keeps retrying.
  test::Process edge(test::bin_dir() / "livemap-edge",
                     {"--config", (test::source_dir() / "config/cameras/pets-view001.yaml").string(), "--set", "source.kind=url",
                      "--set", "source.uri=rtsp://127.0.0.1:" + std::to_string(test::free_port()) + "/none", "--set",
                      "dds.domain_id=" + std::to_string(domain), "--set", "georef.cache_dir=" + (dir / "cache").string(), "--set",
                      "outbox.dir=" + (dir / "outbox").string()},
                     dir / "edge.log");
  const auto seen = sock.until("READY=1", 8s);
  EXPECT_FALSE(has(seen, "READY=1")) << joined(seen) << logs();
  EXPECT_FALSE(has(seen, "WATCHDOG=1")) << joined(seen);
  EXPECT_TRUE(has(seen, "STATUS=waiting for the first frame")) << joined(seen);
  EXPECT_TRUE(edge.running()) << "it keeps trying rather than exiting" << logs();
  edge.signal(SIGTERM);
  EXPECT_EQ(edge.wait(15s), 0) << logs();
}

TEST_F(ApplianceTest, HubIsReadyWhenServingAndPingsTheWatchdog) {
  NotifySocket sock(dir / "notify.sock");
  notify_env(sock, "600000");
  test::Process hub(test::bin_dir() / "livemap-hub", hub_args(), dir / "hub.log");
  const auto to_ready = sock.until("READY=1", 30s);
  ASSERT_TRUE(has(to_ready, "READY=1")) << joined(to_ready) << logs();
  EXPECT_EQ(test::http_get(port, "/healthz").status, 200) << "READY means the port answers";
  const auto pings = sock.until("WATCHDOG=1", 2s);
  EXPECT_TRUE(has(pings, "WATCHDOG=1")) << joined(pings);
  hub.signal(SIGTERM);
  EXPECT_TRUE(has(sock.until("STOPPING=1", 10s), "STOPPING=1"));
  EXPECT_EQ(hub.wait(15s), 0) << logs();
}

TEST_F(ApplianceTest, WithItsHubUnreachableTheEdgeKeepsMeasuringAndReportsTheOutage) {
  if (!std::filesystem::exists(video())) GTEST_SKIP() << "no PETS video in ../shared";
  auto args = edge_args(video());
  for (const char* s : {"measure.window_s=5", "appliance.hub_link_grace_s=1", "source.loop=true"}) {
    args.push_back("--set");
    args.push_back(s);
  }
  // The edge's notifications, read as systemd reads them: all the time (a full datagram
  // queue would block the edge's sd_notify).
  NotifySocket sock(dir / "notify.sock");
  notify_env(sock, "10000000");
  std::mutex notified_mu;
  std::vector<std::string> notified;
  std::atomic<bool> reading{true};
  std::thread reader([&] {
    while (reading) {
      if (auto m = sock.next(200ms)) {
        std::lock_guard lock(notified_mu);
        notified.push_back(*m);
      }
    }
  });
  struct StopReading {
    std::atomic<bool>& reading;
    std::thread& reader;
    ~StopReading() {
      reading = false;
      if (reader.joinable()) reader.join();
    }
  } stop_reading{reading, reader};
  test::Process edge(test::bin_dir() / "livemap-edge", args, dir / "edge.log");
  ::unsetenv("NOTIFY_SOCKET");  // the hub's are not the edge's
  ::unsetenv("WATCHDOG_USEC");
  const auto statuses = [&] {
    std::lock_guard lock(notified_mu);
    return notified;
  };
  ASSERT_TRUE(test::eventually([&] { return test::read_file(dir / "edge.log").find("hub link lost") != std::string::npos; }, 60s)) << logs();
  EXPECT_NE(test::read_file(dir / "edge.log").find("-> no-hub-link"), std::string::npos) << "the status pattern says so" << logs();
  // Measuring goes on: segment windows pile up in the outbox.
  const auto outbox = dir / "outbox" / "pets-view001.sqlite3";
  int64_t held = 0;
  ASSERT_TRUE(test::eventually([&] {
    auto db = sql::Database::open(outbox, true);
    if (!db) return false;
    auto n = db->query_int("SELECT COUNT(*) FROM outbox");
    held = n ? *n : 0;
    return held >= 2;
  }, 30s, 500ms)) << logs();
  const auto t_hub = std::chrono::system_clock::now();
  test::Process hub(test::bin_dir() / "livemap-hub", hub_args(), dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::read_file(dir / "edge.log").find("hub link back after") != std::string::npos; }, 30s)) << logs();
  // The unit's status line follows the link (the update health check waits for "hub link up").
  EXPECT_TRUE(test::eventually([&] { return has(statuses(), "; hub link up"); }, 20s)) << joined(statuses());
  EXPECT_TRUE(has(statuses(), "READY=1\nSTATUS=capturing camera pets-view001 from ")) << joined(statuses());
  EXPECT_TRUE(has(statuses(), "; hub link down")) << "READY came with no hub: " << joined(statuses());

  // The hub hears of the outage in the next heartbeat, and receives what was measured during it.
  json cam;
  std::string last_body;
  ASSERT_TRUE(test::eventually([&] {
    auto r = test::http_get(port, "/api/v1/cameras");
    last_body = r.body;
    if (r.status != 200) return false;
    const json body = json::parse(r.body);  // alive for the loop
    for (const auto& c : body["cameras"]) {
      if (c["id"] == "pets-view001" && c.contains("hub_outages") && c["hub_outages"].get<int>() == 1) {
        cam = c;
        return true;
      }
    }
    return false;
  }, 20s)) << last_body << logs();
  EXPECT_GE(cam["last_outage_s"].get<int>(), 1);
  const int64_t t_hub_ms = std::chrono::duration_cast<std::chrono::milliseconds>(t_hub.time_since_epoch()).count();
  ASSERT_TRUE(test::eventually([&] {
    auto db = sql::Database::open(dir / "hub.sqlite3", true);
    if (!db) return false;
    auto n = db->query_int("SELECT COUNT(*) FROM segment_observation WHERE camera_id = 'pets-view001' AND window_start_ms < " +
                           std::to_string(t_hub_ms - 5000));
    return n && *n >= 2;
  }, 20s, 500ms)) << "windows measured while the hub was away reach it" << logs();
  EXPECT_NE(test::read_file(dir / "edge.log").find("-> running"), std::string::npos) << logs();
  edge.signal(SIGTERM);
  hub.signal(SIGTERM);
  EXPECT_EQ(edge.wait(15s), 0);
  EXPECT_EQ(hub.wait(15s), 0);
}

}  // namespace
}  // namespace livemap
