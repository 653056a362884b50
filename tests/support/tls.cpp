#include "tests/support/tls.hpp"

#include <sys/socket.h>
#include <sys/time.h>

#include <algorithm>
#include <array>
#include <functional>
#include <cstdio>
#include <ctime>
#include <memory>
#include <stdexcept>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509v3.h>

namespace livemap::test {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
using tcp = asio::ip::tcp;

namespace {

void write_pem(const std::filesystem::path& file, const std::function<int(FILE*)>& write) {
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(file.c_str(), "w"), &std::fclose);
  if (!f || write(f.get()) != 1) throw std::runtime_error("cannot write " + file.string());
}

// Sync reads ignore a tcp_stream's expiry: a receive timeout on the socket bounds them.
void receive_timeout(beast::tcp_stream& s, std::chrono::milliseconds t) {
  timeval tv{static_cast<time_t>(t.count() / 1000), static_cast<suseconds_t>((t.count() % 1000) * 1000)};
  setsockopt(s.socket().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  setsockopt(s.socket().native_handle(), SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
}

void add_ext(X509* cert, int nid, const char* value) {
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, cert, cert, nullptr, nullptr, 0);
  X509_EXTENSION* ext = X509V3_EXT_conf_nid(nullptr, &ctx, nid, value);
  if (!ext) throw std::runtime_error("certificate extension");
  X509_add_ext(cert, ext, -1);
  X509_EXTENSION_free(ext);
}

}  // namespace

TestCertificate make_test_certificate(const std::filesystem::path& dir, const std::string& name) {
  std::unique_ptr<EVP_PKEY, void (*)(EVP_PKEY*)> key(EVP_EC_gen("P-256"), &EVP_PKEY_free);
  std::unique_ptr<X509, void (*)(X509*)> cert(X509_new(), &X509_free);
  X509_set_version(cert.get(), 2);
  ASN1_INTEGER_set(X509_get_serialNumber(cert.get()), static_cast<long>(std::time(nullptr)));
  X509_gmtime_adj(X509_getm_notBefore(cert.get()), -3600);
  X509_gmtime_adj(X509_getm_notAfter(cert.get()), 86400);
  X509_NAME* subject = X509_get_subject_name(cert.get());
  X509_NAME_add_entry_by_txt(subject, "CN", MBSTRING_UTF8, reinterpret_cast<const unsigned char*>(name.c_str()), -1, -1, 0);
  X509_set_issuer_name(cert.get(), subject);
  X509_set_pubkey(cert.get(), key.get());
  add_ext(cert.get(), NID_basic_constraints, "critical,CA:TRUE");
  add_ext(cert.get(), NID_subject_alt_name, "IP:127.0.0.1,DNS:localhost");
  add_ext(cert.get(), NID_ext_key_usage, "serverAuth");
  if (X509_sign(cert.get(), key.get(), EVP_sha256()) == 0) throw std::runtime_error("signing the test certificate");
  TestCertificate out{dir / (name + "-cert.pem"), dir / (name + "-key.pem")};
  write_pem(out.cert, [&](FILE* f) { return PEM_write_X509(f, cert.get()); });
  write_pem(out.key, [&](FILE* f) { return PEM_write_PrivateKey(f, key.get(), nullptr, nullptr, 0, nullptr, nullptr); });
  return out;
}

HttpsResult https_get(uint16_t port, const std::string& target, const HttpsOptions& options) {
  HttpsResult out;
  try {
    asio::io_context ioc;
    asio::ssl::context ctx(asio::ssl::context::tls_client);
    if (options.max_version) SSL_CTX_set_max_proto_version(ctx.native_handle(), options.max_version);
    if (options.min_version) SSL_CTX_set_min_proto_version(ctx.native_handle(), options.min_version);
    // Old protocols need the lowest security level to be offered at all by OpenSSL 3.
    if (options.max_version && options.max_version < TLS1_2_VERSION) SSL_CTX_set_security_level(ctx.native_handle(), 0);
    if (!options.trust.empty()) {
      ctx.load_verify_file(options.trust.string());
      ctx.set_verify_mode(asio::ssl::verify_peer);
    } else {
      ctx.set_verify_mode(asio::ssl::verify_none);
    }
    beast::ssl_stream<beast::tcp_stream> stream(ioc, ctx);
    if (!options.trust.empty()) SSL_set1_host(stream.native_handle(), "127.0.0.1");
    beast::get_lowest_layer(stream).expires_after(std::chrono::seconds(5));
    beast::get_lowest_layer(stream).connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    receive_timeout(beast::get_lowest_layer(stream), std::chrono::seconds(5));
    beast::error_code ec;
    stream.handshake(asio::ssl::stream_base::client, ec);
    if (ec) {
      out.error = ec.message();
      return out;
    }
    out.protocol = SSL_get_version(stream.native_handle());
    bhttp::request<bhttp::string_body> req{bhttp::verb::get, target, 11};
    req.set(bhttp::field::host, "127.0.0.1");
    for (const auto& [k, v] : options.headers) req.set(k, v);
    bhttp::write(stream, req);
    beast::flat_buffer buffer;
    bhttp::response<bhttp::string_body> res;
    bhttp::read(stream, buffer, res);
    out.status = static_cast<int>(res.result_int());
    out.body = res.body();
    for (const auto& f : res) {
      std::string n(f.name_string());
      std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return std::tolower(c); });
      out.headers[n] = std::string(f.value());
    }
    stream.shutdown(ec);
  } catch (const std::exception& e) {
    if (out.error.empty()) out.error = e.what();
  }
  return out;
}

double tls_handshake_seconds(uint16_t port) {
  try {
    asio::io_context ioc;
    asio::ssl::context ctx(asio::ssl::context::tls_client);
    ctx.set_verify_mode(asio::ssl::verify_none);
    beast::ssl_stream<beast::tcp_stream> stream(ioc, ctx);
    const auto t0 = std::chrono::steady_clock::now();
    beast::get_lowest_layer(stream).connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    receive_timeout(beast::get_lowest_layer(stream), std::chrono::seconds(5));
    stream.handshake(asio::ssl::stream_base::client);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    beast::error_code ec;
    stream.shutdown(ec);
    return s;
  } catch (const std::exception&) {
    return -1;
  }
}

std::string tls_exchange(uint16_t port, const std::string& bytes, const std::string& until, std::chrono::milliseconds timeout) {
  std::string out;
  try {
    asio::io_context ioc;
    asio::ssl::context ctx(asio::ssl::context::tls_client);
    ctx.set_verify_mode(asio::ssl::verify_none);
    beast::ssl_stream<beast::tcp_stream> stream(ioc, ctx);
    beast::get_lowest_layer(stream).expires_after(timeout);
    beast::get_lowest_layer(stream).connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    receive_timeout(beast::get_lowest_layer(stream), timeout);
    stream.handshake(asio::ssl::stream_base::client);
    asio::write(stream, asio::buffer(bytes));
    std::array<char, 4096> buf{};
    while (out.find(until) == std::string::npos) {
      beast::error_code ec;
      const std::size_t n = stream.read_some(asio::buffer(buf), ec);
      out.append(buf.data(), n);
      if (ec) break;
    }
  } catch (const std::exception& e) {
    out += std::string("connection failed: ") + e.what();
  }
  return out;
}

}  // namespace livemap::test
