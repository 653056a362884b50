// TLS for tests: a throw-away certificate for 127.0.0.1 and an HTTPS client that reports
// what it negotiated.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>

namespace livemap::test {

struct TestCertificate {
  std::filesystem::path cert, key;  // PEM; the certificate is self-signed and its own trust anchor
};
// An ECDSA P-256 certificate for IP 127.0.0.1 and DNS localhost, valid for a day.
TestCertificate make_test_certificate(const std::filesystem::path& dir, const std::string& name = "hub");

struct HttpsOptions {
  std::filesystem::path trust;          // the certificate to trust; empty: verification off
  int max_version = 0;                  // e.g. TLS1_1_VERSION to offer only old protocols; 0: any
  int min_version = 0;
  std::map<std::string, std::string> headers;
};
struct HttpsResult {
  int status = 0;        // 0: no HTTP answer (see error)
  std::string body;
  std::string error;     // the handshake's or connection's failure
  std::string protocol;  // "TLSv1.3", ...
  std::map<std::string, std::string> headers;  // lower-case names
};
HttpsResult https_get(uint16_t port, const std::string& target, const HttpsOptions& options = {});
// Seconds from connect to a finished TLS handshake on a fresh connection (verification off);
// -1 when it failed.
double tls_handshake_seconds(uint16_t port);
// Sends raw bytes over TLS (verification off) and returns what comes back until `until`
// appears in it, the peer closes, or `timeout` passes: for streams that never end.
std::string tls_exchange(uint16_t port, const std::string& bytes, const std::string& until,
                         std::chrono::milliseconds timeout = std::chrono::seconds(5));

}  // namespace livemap::test
