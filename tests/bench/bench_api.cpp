// livemap-bench api: the HTTP API and the live stream under load.
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <regex>
#include <thread>

#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/log.hpp"
#include "common/dds/link.hpp"
#include "tests/bench/bench.hpp"
#include "tests/bench/sse_clients.hpp"
#include "tests/support/records.hpp"
#include "tests/support/grid.hpp"
#include "tests/support/support.hpp"
#include "tests/support/tls.hpp"

namespace livemap::bench {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct WrkResult {
  double rps = 0, p50_ms = 0, p99_ms = 0;
  std::string raw;
};

double to_ms(double v, const std::string& unit) {
  if (unit == "us") return v / 1000;
  if (unit == "s") return v * 1000;
  return v;
}

WrkResult run_wrk(uint16_t port, const std::string& path, int connections, double seconds, const fs::path& dir, bool gzip, bool tls,
                  const std::string& origin = {}) {
  const fs::path out = dir / "wrk.txt";
  const std::string cmd = fmt::format("wrk -t2 -c{} -d{}s --latency {} {} {}://127.0.0.1:{}{} > {} 2>&1", connections,
                                      static_cast<int>(seconds), gzip ? "-H 'Accept-Encoding: gzip'" : "",
                                      origin.empty() ? std::string() : "-H 'Origin: " + origin + "'", tls ? "https" : "http", port,
                                      path, out.string());
  WrkResult r;
  if (std::system(cmd.c_str()) != 0) return r;
  r.raw = test::read_file(out);
  std::smatch m;
  if (std::regex_search(r.raw, m, std::regex(R"(Requests/sec:\s+([0-9.]+))"))) r.rps = std::stod(m[1]);
  if (std::regex_search(r.raw, m, std::regex(R"(50%\s+([0-9.]+)(us|ms|s))"))) r.p50_ms = to_ms(std::stod(m[1]), m[2]);
  if (std::regex_search(r.raw, m, std::regex(R"(99%\s+([0-9.]+)(us|ms|s))"))) r.p99_ms = to_ms(std::stod(m[1]), m[2]);
  return r;
}

SegmentObservation observation(const std::string& camera, uint64_t seq, const std::string& segment, UtcTime t) {
  return test::segment_observation(camera, seq, segment, t,
                                   {.flow_vph = 1080, .speed_mps = 4 + static_cast<double>(seq % 15), .speed_sd_mps = 1.5, .count = 3,
                                    .window = std::chrono::seconds(10)});
}

double pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5))];
}

}  // namespace

int run_api(const ApiOptions& o) {
  ensure_loopback_dds();
  log::set_level("warn");
  test::TempDir dir;
  const uint16_t port = test::free_port();
  const int domain = test::unique_domain_id();
  write_grid(dir / "roads.geojson", o.segments);
  std::string tls_keys;
  test::TestCertificate cert;
  if (o.tls) {
    cert = test::make_test_certificate(dir.path(), "hub");
    tls_keys = ", tls_cert_file: " + cert.cert.string() + ", tls_key_file: " + cert.key.string();
  }
  // One client (this bench) sends every request: no rate limit; the stream clients read objects.
  {
    std::ofstream cfg(dir / "hub.yaml");
    cfg << "id: hub-bench\nsite: {name: bench, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
        << "http: {bind_address: 127.0.0.1, port: " << port << ", threads: 2, rate_limit_per_s: 0, anonymous_scope: objects"
        << tls_keys << "}\n"
        << "database: {path: " << (dir / "hub.sqlite3").string() << "}\ncameras: [{id: bench-cam}]\n"
        << "road_graph: " << (dir / "roads.geojson").string() << "\ndds: {domain_id: " << domain << "}\nlog_level: warn\n";
  }
  test::Process hub(self_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  auto get = [&](const std::string& target) {
    if (!o.tls) return test::http_get(port, target);
    const auto r = test::https_get(port, target);
    return test::HttpResult{r.status, r.body};
  };
  if (!test::eventually([&] { return get("/healthz").status == 200; }, std::chrono::seconds(20))) {
    std::fprintf(stderr, "livemap-bench api: the hub did not start: %s\n", test::read_file(dir / "hub.log").c_str());
    return 1;
  }
  auto link = dds::EdgeLink::open({domain, {}}, "bench-cam", [](const HubAck&) {});
  if (!link || !(*link)->start()) return 1;
  test::eventually([&] { return (*link)->hub_connected(); }, std::chrono::seconds(20));
  uint64_t seq = 0;
  const UtcTime t0 = SystemClock().utc_now();
  for (int i = 0; i < o.segments; ++i) (void)(*link)->publish(observation("bench-cam", ++seq, "seg-" + std::to_string(i), t0));
  int observed_count = 0;
  const bool observed = test::eventually([&] {
    const auto r = get("/api/v1/segments");
    if (r.status != 200) return false;
    int n = 0;
    const json fc = json::parse(r.body);
    for (const auto& f : fc["features"]) n += f["properties"]["status"] == "observed";
    observed_count = n;
    return n == o.segments;
  }, std::chrono::seconds(30), std::chrono::milliseconds(200));
  const std::size_t body_bytes = get("/api/v1/segments").body.size();

  // Fresh connections, one after another: each a full handshake (no session resumption).
  std::vector<double> handshakes_ms;
  std::size_t handshake_failures = 0;
  if (o.tls) {
    for (int i = 0; i < o.handshakes; ++i) {
      const double s = test::tls_handshake_seconds(port);
      if (s < 0) {
        ++handshake_failures;
      } else {
        handshakes_ms.push_back(s * 1000);
      }
    }
  }

  const WrkResult base = run_wrk(port, "/healthz", o.connections, o.seconds, dir.path(), true, o.tls);
  const WrkResult seg = run_wrk(port, "/api/v1/segments", o.connections, o.seconds, dir.path(), true, o.tls);
  const WrkResult identity = run_wrk(port, "/api/v1/segments", o.connections, o.seconds, dir.path(), false, o.tls);
  // A browser dashboard on another origin: every request carries Origin and every answer
  // Access-Control-Allow-Origin (the hub's default http.cors_allow_origins is "*").
  const std::string origin = "https://dashboard.example";
  const WrkResult cors = run_wrk(port, "/api/v1/segments", o.connections, o.seconds, dir.path(), true, o.tls, origin);
  const bool cors_header = std::system(fmt::format("curl -sk -o /dev/null -D - -H 'Origin: {}' {}://127.0.0.1:{}/api/v1/segments | "
                                                   "grep -qi '^access-control-allow-origin:'",
                                                   origin, o.tls ? "https" : "http", port)
                                           .c_str()) == 0;

  // The stream clients speak plain HTTP: with --tls they are not run.
  const int stream_clients = o.tls ? 0 : o.stream_clients;
  // Per client: when it saw each probe update (delay ms by probe window_start_ms).
  std::mutex seen_mu;
  std::vector<std::map<int64_t, double>> seen_by(static_cast<std::size_t>(stream_clients));
  SseClients clients(port, stream_clients, [&](std::size_t client, std::string_view event) {
    const int64_t now = SystemClock().utc_now().ms();
    const auto data = event.find("data: ");
    if (data == std::string_view::npos) return;
    const json j = json::parse(event.substr(data + 6), nullptr, false);
    if (!j.is_object() || !j.contains("segments")) return;
    for (const auto& s : j["segments"]) {
      if (s.value("id", "") != "probe" || !s.contains("window_start_ms")) continue;
      const int64_t t = s["window_start_ms"].get<int64_t>();
      std::lock_guard l(seen_mu);
      seen_by[client].emplace(t, static_cast<double>(now - t));
    }
  });
  clients.start();
  test::eventually([&] { return clients.connected() == stream_clients; }, std::chrono::seconds(30));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  std::vector<int64_t> probes;
  for (int k = 0; k < (o.tls ? 0 : o.stream_updates); ++k) {
    const UtcTime t = SystemClock().utc_now();
    probes.push_back(t.ms());
    (void)(*link)->publish(observation("bench-cam", ++seq, "probe", t));
    // Longer than the stream period, so that no two probes share a stream message (the stream
    // sends each segment's latest state per period).
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
  }
  if (!o.tls) std::this_thread::sleep_for(std::chrono::seconds(2));
  clients.stop();
  std::vector<double> delays;
  std::size_t complete_clients = 0, missing = 0;
  for (const auto& seen : seen_by) {
    std::size_t got = 0;
    for (int64_t p : probes) {
      auto it = seen.find(p);
      if (it != seen.end()) {
        delays.push_back(it->second);
        ++got;
      }
    }
    missing += probes.size() - got;
    complete_clients += got == probes.size();
  }
  const std::string metrics = get("/metrics").body;
  hub.signal(SIGTERM);
  hub.wait(std::chrono::seconds(20));
  (*link)->stop();

  json out{{"bench", "api"},
           {"tls", o.tls},
           {"segments", o.segments},
           {"all_observed", observed},
           {"observed", observed_count},
           {"segments_body_bytes", body_bytes},
           {"connections", o.connections},
           {"healthz_rps", base.rps},
           {"healthz_p99_ms", base.p99_ms},
           {"segments_rps", seg.rps},
           {"segments_p50_ms", seg.p50_ms},
           {"segments_p99_ms", seg.p99_ms},
           {"segments_vs_healthz_rps", base.rps > 0 ? seg.rps / base.rps : 0},
           {"segments_uncompressed_rps", identity.rps},
           {"segments_cors_rps", cors.rps},
           {"segments_cors_p99_ms", cors.p99_ms},
           {"segments_cors_vs_plain_rps", seg.rps > 0 ? cors.rps / seg.rps : 0},
           {"cors_header_seen", cors_header},
           {"segments_uncompressed_p99_ms", identity.p99_ms},
           {"tls_handshakes", handshakes_ms.size()},
           {"tls_handshake_failures", handshake_failures},
           {"tls_handshake_p50_ms", pct(handshakes_ms, 0.5)},
           {"tls_handshake_p99_ms", pct(handshakes_ms, 0.99)},
           {"stream_clients", stream_clients},
           {"stream_connected", clients.connected()},
           {"stream_updates", probes.size()},
           {"stream_clients_with_every_update", complete_clients},
           {"stream_updates_missing", missing},
           {"stream_p50_delay_ms", pct(delays, 0.5)},
           {"stream_p99_delay_ms", pct(delays, 0.99)},
           {"stream_max_delay_ms", pct(delays, 1.0)}};
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  if (seg.rps == 0) std::fprintf(stderr, "wrk failed:\n%s\n", seg.raw.c_str());
  return observed && seg.rps > 0 && complete_clients == static_cast<std::size_t>(stream_clients) && handshake_failures == 0 ? 0 : 1;
}

}  // namespace livemap::bench
