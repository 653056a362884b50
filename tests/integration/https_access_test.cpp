// The hub process over HTTPS: scoped tokens from a token file that livemap-hub token edits
// while the hub runs, the object routes and the stream closed to anonymous and public
// callers, the per-client rate limit, and the certificate reloaded from disk.
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support/support.hpp"
#include "tests/support/tls.hpp"

namespace livemap {
namespace {

using namespace std::chrono_literals;

std::string new_token(const test::TempDir& dir, const std::string& name, const std::string& scope) {
  const auto r = test::run_cli("livemap-hub", {"token", "new", "--file", (dir / "tokens.yaml").string(), "--name", name, "--scope", scope}, dir);
  EXPECT_EQ(r.rc, 0) << r.out;
  std::istringstream lines(r.out);
  for (std::string line; std::getline(lines, line);) {
    if (line.size() == 43 && line.find(' ') == std::string::npos) return line;
  }
  ADD_FAILURE() << "no token printed: " << r.out;
  return "";
}

test::HttpsOptions bearer(const test::TestCertificate& cert, const std::string& token) {
  return {.trust = cert.cert, .headers = {{"Authorization", "Bearer " + token}}};
}

TEST(HttpsAccess, TheHubServesEachCallerWhatItsTokenAllowsOverTls) {
  test::TempDir dir;
  const auto cert = test::make_test_certificate(dir.path(), "hub");
  const std::string ops = new_token(dir, "ops", "admin");
  const std::string tracker = new_token(dir, "tracker", "objects");
  const std::string dashboard = new_token(dir, "dashboard", "public");
  ASSERT_FALSE(ops.empty());
  const std::string tokens_file = test::read_file(dir / "tokens.yaml");
  EXPECT_EQ(tokens_file.find(ops), std::string::npos) << "the file holds hashes, not tokens";
  EXPECT_NE(tokens_file.find("name: tracker"), std::string::npos);

  const uint16_t port = test::free_port();
  test::write_file(dir / "hub.yaml",
                   "id: hub-https\nsite: {name: h, crs_epsg: 27700, origin: [473600, 171600, 0]}\n"
                   "http: {bind_address: 127.0.0.1, port: " + std::to_string(port) + ", token_file: " + (dir / "tokens.yaml").string() +
                       ", tls_cert_file: " + cert.cert.string() + ", tls_key_file: " + cert.key.string() +
                       ", rate_limit_per_s: 5, rate_limit_burst: 200}\n"
                       "database: {path: " + (dir / "hub.sqlite3").string() + "}\ncameras: [{id: cam-a}]\n"
                       "dds: {domain_id: " + std::to_string(test::unique_domain_id()) + "}\nlog_level: info\n");
  test::Process hub(test::bin_dir() / "livemap-hub", {"--config", (dir / "hub.yaml").string()}, dir / "hub.log");
  ASSERT_TRUE(test::eventually([&] { return test::https_get(port, "/healthz", {.trust = cert.cert}).status == 200; }, 20s))
      << test::read_file(dir / "hub.log");
  EXPECT_NE(test::read_file(dir / "hub.log").find("serving https://127.0.0.1:" + std::to_string(port)), std::string::npos);

  // The figure: without a token 401, public 403, objects 200; and the stream likewise.
  EXPECT_EQ(test::https_get(port, "/api/v1/objects", {.trust = cert.cert}).status, 401);
  EXPECT_EQ(test::https_get(port, "/api/v1/objects", bearer(cert, dashboard)).status, 403);
  EXPECT_EQ(test::https_get(port, "/api/v1/objects", bearer(cert, tracker)).status, 200);
  EXPECT_EQ(test::https_get(port, "/api/v1/objects", bearer(cert, ops)).status, 200);
  EXPECT_EQ(test::https_get(port, "/api/v1/segments", {.trust = cert.cert}).status, 200) << "aggregates are public by default";
  EXPECT_EQ(test::https_get(port, "/api/v1/admin/database", bearer(cert, tracker)).status, 403);
  EXPECT_EQ(test::https_get(port, "/api/v1/admin/database", bearer(cert, ops)).status, 200);
  const std::string anonymous_stream = test::tls_exchange(port, "GET /api/v1/stream HTTP/1.1\r\nHost: x\r\n\r\n", "\r\n\r\n");
  EXPECT_EQ(anonymous_stream.rfind("HTTP/1.1 401", 0), 0u) << anonymous_stream;
  const std::string public_stream = test::tls_exchange(
      port, "GET /api/v1/stream HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + dashboard + "\r\n\r\n", "\r\n\r\n");
  EXPECT_EQ(public_stream.rfind("HTTP/1.1 403", 0), 0u) << public_stream;
  const std::string stream = test::tls_exchange(port, "GET /api/v1/stream?access_token=" + tracker + " HTTP/1.1\r\nHost: x\r\n\r\n",
                                                ": livemap stream");
  EXPECT_EQ(stream.rfind("HTTP/1.1 200 OK", 0), 0u) << stream;

  // A token added while the hub runs works within the reload period; a revoked one stops.
  const std::string late = new_token(dir, "late", "objects");
  EXPECT_TRUE(test::eventually([&] { return test::https_get(port, "/api/v1/objects", bearer(cert, late)).status == 200; }, 10s));
  const auto revoked = test::run_cli("livemap-hub", {"token", "revoke", "--file", (dir / "tokens.yaml").string(), "--name", "tracker"}, dir);
  EXPECT_EQ(revoked.rc, 0) << revoked.out;
  EXPECT_TRUE(test::eventually([&] { return test::https_get(port, "/api/v1/objects", bearer(cert, tracker)).status == 401; }, 10s));
  // A broken token file is refused by name and the tokens before it stay.
  test::write_file(dir / "tokens.yaml", "tokens: [");
  EXPECT_TRUE(test::eventually([&] { return test::read_file(dir / "hub.log").find("tokens not reloaded") != std::string::npos; }, 10s));
  EXPECT_EQ(test::https_get(port, "/api/v1/objects", bearer(cert, late)).status, 200);

  // The rate limit: 5 a second after a burst of 200 from one address; then 429 with Retry-After.
  int ok = 0, limited = 0;
  std::string retry_after;
  for (int i = 0; i < 260 && limited == 0; ++i) {
    const auto r = test::https_get(port, "/api/v1/segments", {.trust = cert.cert});
    ok += r.status == 200;
    if (r.status == 429) {
      ++limited;
      retry_after = r.headers.count("retry-after") ? r.headers.at("retry-after") : "";
    }
  }
  EXPECT_EQ(limited, 1);
  EXPECT_GE(ok, 150) << "the burst, less what the calls above spent of it";
  EXPECT_EQ(retry_after, "1");

  // A new certificate on disk is served to new connections.
  const auto next = test::make_test_certificate(dir.path(), "next");
  std::filesystem::copy_file(next.key, cert.key, std::filesystem::copy_options::overwrite_existing);
  std::filesystem::copy_file(next.cert, cert.cert, std::filesystem::copy_options::overwrite_existing);
  EXPECT_TRUE(test::eventually([&] { return test::https_get(port, "/healthz", {.trust = next.cert}).status == 200; }, 10s))
      << test::read_file(dir / "hub.log");
  hub.signal(SIGTERM);
  EXPECT_EQ(hub.wait(20s), 0);
}

}  // namespace
}  // namespace livemap
