#include "hub/ngsi/ngsi_push.hpp"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <fmt/format.h>

#include "hub/api/ngsi_ld.hpp"

namespace livemap::hub::ngsi {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace bhttp = beast::http;
using tcp = asio::ip::tcp;
using nlohmann::json;

Result<BrokerUrl> parse_broker_url(const std::string& url) {
  auto bad = [&](const std::string& why) { return make_error(ErrorCode::kInvalidArgument, "ngsi_ld.broker_url \"" + url + "\": " + why); };
  BrokerUrl u;
  std::string rest;
  if (url.rfind("http://", 0) == 0) {
    rest = url.substr(7);
  } else if (url.rfind("https://", 0) == 0) {
    u.tls = true;
    rest = url.substr(8);
  } else {
    return bad("not an http:// or https:// URL");
  }
  const auto slash = rest.find('/');
  std::string authority = rest.substr(0, slash);
  u.base = slash == std::string::npos ? "" : rest.substr(slash);
  while (!u.base.empty() && u.base.back() == '/') u.base.pop_back();
  if (authority.find('@') != std::string::npos) return bad("credentials in the URL are not supported");
  u.port = u.tls ? 443 : 80;
  std::string host = authority;
  if (!authority.empty() && authority.front() == '[') {  // [IPv6]:port
    const auto close = authority.find(']');
    if (close == std::string::npos) return bad("an unclosed [ in the host");
    host = authority.substr(1, close - 1);
    authority = authority.substr(close + 1);
    if (!authority.empty() && authority.front() != ':') return bad("junk after the [host]");
    if (!authority.empty()) authority = "x" + authority;  // leaves ":port" to the parse below
  }
  if (const auto colon = authority.rfind(':'); colon != std::string::npos) {
    if (host == authority) host = authority.substr(0, colon);
    const std::string port = authority.substr(colon + 1);
    if (port.empty() || port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos || std::stoi(port) < 1 ||
        std::stoi(port) > 65535) {
      return bad("port \"" + port + "\" is not 1–65535");
    }
    u.port = static_cast<uint16_t>(std::stoi(port));
  }
  if (host.empty()) return bad("no host");
  u.host = host;
  return u;
}

Pusher::Pusher(const config::NgsiLdConfig& config, BrokerUrl url, Source source)
    : config_(config), url_(std::move(url)), source_(std::move(source)), log_(log::component("hub.ngsi")) {}

Result<std::unique_ptr<Pusher>> Pusher::create(const config::NgsiLdConfig& config, Source source) {
  auto url = parse_broker_url(config.broker_url);
  if (!url) return std::move(url).error();
  return std::unique_ptr<Pusher>(new Pusher(config, std::move(*url), std::move(source)));
}

Pusher::~Pusher() { stop(); }

void Pusher::start() {
  {
    std::lock_guard lock(mu_);
    if (started_) return;
    started_ = true;
    stopping_ = false;
  }
  thread_ = std::thread([this] { loop(); });
  log_->info("NGSI-LD: pushing entities to {}://{}:{}{}/ngsi-ld/v1/entityOperations/upsert in batches of {}", url_.tls ? "https" : "http",
             url_.host, url_.port, url_.base, config_.batch_size);
}

void Pusher::stop() {
  {
    std::lock_guard lock(mu_);
    if (!started_) return;
    started_ = false;
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

PushStats Pusher::stats() const {
  return {pushes_.load(), batches_.load(), entities_.load(), failures_.load(), entity_errors_.load()};
}

namespace {

template <class Stream>
std::pair<int, std::string> exchange(Stream& stream, asio::io_context& ioc, bhttp::request<bhttp::string_body>& req,
                                     std::chrono::milliseconds timeout, beast::error_code& ec) {
  beast::flat_buffer buffer;
  bhttp::response<bhttp::string_body> res;
  beast::get_lowest_layer(stream).expires_after(timeout);
  bhttp::async_write(stream, req, [&](beast::error_code e, std::size_t) {
    if (e) {
      ec = e;
      return;
    }
    bhttp::async_read(stream, buffer, res, [&](beast::error_code e2, std::size_t) { ec = e2; });
  });
  ioc.restart();
  ioc.run();
  if (ec) return {0, ec.message()};
  return {static_cast<int>(res.result_int()), res.body()};
}

}  // namespace

std::pair<int, std::string> Pusher::post(const std::string& body) {
  const auto timeout = std::chrono::milliseconds(static_cast<int64_t>(config_.timeout_s * 1000));
  asio::io_context ioc;
  beast::error_code ec;
  tcp::resolver resolver(ioc);
  const auto endpoints = resolver.resolve(url_.host, std::to_string(url_.port), ec);
  if (ec) return {0, "cannot resolve " + url_.host + ": " + ec.message()};

  bhttp::request<bhttp::string_body> req{bhttp::verb::post, url_.base + "/ngsi-ld/v1/entityOperations/upsert", 11};
  req.set(bhttp::field::host, url_.host);
  req.set(bhttp::field::user_agent, "livemap-hub");
  req.set(bhttp::field::content_type, "application/json");
  req.set(bhttp::field::accept, "application/json");
  // Plain JSON names its context in a Link header (NGSI-LD §6.3.5).
  req.set(bhttp::field::link, fmt::format("<{}>; rel=\"http://www.w3.org/ns/json-ld#context\"; type=\"application/ld+json\"", kSdmContext));
  if (!config_.tenant.empty()) req.set("NGSILD-Tenant", config_.tenant);
  req.body() = body;
  req.prepare_payload();

  auto connect = [&](beast::tcp_stream& s) {
    s.expires_after(timeout);
    s.async_connect(endpoints, [&](beast::error_code e, const tcp::endpoint&) { ec = e; });
    ioc.run();
    return !ec;
  };
  if (!url_.tls) {
    beast::tcp_stream stream(ioc);
    if (!connect(stream)) return {0, "cannot connect to " + url_.host + ":" + std::to_string(url_.port) + ": " + ec.message()};
    auto r = exchange(stream, ioc, req, timeout, ec);
    stream.socket().shutdown(tcp::socket::shutdown_both, ec);
    return r;
  }
  asio::ssl::context tls(asio::ssl::context::tls_client);
  tls.set_default_verify_paths();
  tls.set_verify_mode(asio::ssl::verify_peer);
  beast::ssl_stream<beast::tcp_stream> stream(ioc, tls);
  // SNI (SSL_set_tlsext_host_name, a macro with a C cast, spelled out).
  SSL_ctrl(stream.native_handle(), SSL_CTRL_SET_TLSEXT_HOSTNAME, TLSEXT_NAMETYPE_host_name, const_cast<char*>(url_.host.c_str()));
  stream.set_verify_callback(asio::ssl::host_name_verification(url_.host));
  if (!connect(beast::get_lowest_layer(stream))) return {0, "cannot connect to " + url_.host + ": " + ec.message()};
  beast::get_lowest_layer(stream).expires_after(timeout);
  stream.async_handshake(asio::ssl::stream_base::client, [&](beast::error_code e) { ec = e; });
  ioc.restart();
  ioc.run();
  if (ec) return {0, "TLS with " + url_.host + ": " + ec.message()};
  return exchange(stream, ioc, req, timeout, ec);
}

bool Pusher::push_all() {
  const std::vector<json> entities = source_.entities();
  const std::size_t batch = static_cast<std::size_t>(std::max(1, config_.batch_size));
  for (std::size_t i = 0; i < entities.size(); i += batch) {
    json body = json::array();
    for (std::size_t k = i; k < std::min(entities.size(), i + batch); ++k) body.push_back(entities[k]);
    const auto [status, answer] = post(body.dump());
    if (status == 201 || status == 204 || status == 200) {
      ++batches_;
      entities_ += body.size();
      continue;
    }
    if (status == 207) {  // some entities were refused: named in "errors"
      ++batches_;
      std::size_t refused = 0;
      try {
        const json j = json::parse(answer);
        if (j.contains("errors") && j["errors"].is_array()) refused = j["errors"].size();
        if (refused) log_->warn("NGSI-LD broker refused {} of {} entities: {}", refused, body.size(), j["errors"].dump().substr(0, 500));
      } catch (const json::exception&) {
        log_->warn("NGSI-LD broker answered 207 with a body that is not JSON");
      }
      entity_errors_ += refused;
      entities_ += body.size() - std::min(refused, body.size());
      continue;
    }
    ++failures_;
    log_->warn("NGSI-LD upsert to {} failed: {}{}", url_.host, status ? "HTTP " + std::to_string(status) + " " : "", answer.substr(0, 300));
    return false;  // the rest goes with the next attempt, with the state of that moment
  }
  ++pushes_;
  return true;
}

void Pusher::loop() {
  bool pushed = false;
  uint64_t pushed_traffic = 0, pushed_live = 0;
  auto last_push = std::chrono::steady_clock::now();
  double backoff_s = 0;  // > 0 after a failed push
  const auto period = std::chrono::duration<double>(config_.period_s);
  for (;;) {
    {
      std::unique_lock lock(mu_);
      if (wake_.wait_for(lock, std::chrono::duration<double>(std::max(1.0, backoff_s)), [this] { return stopping_; })) return;
    }
    const uint64_t traffic = source_.traffic_version(), live = source_.live_version();
    const auto now = std::chrono::steady_clock::now();
    // A traffic update is pushed at once; camera windows at most once a period.
    const bool due = !pushed || backoff_s > 0 || traffic != pushed_traffic || (live != pushed_live && now - last_push >= period);
    if (!due) continue;
    if (push_all()) {
      pushed = true;
      pushed_traffic = traffic;
      pushed_live = live;
      last_push = now;
      backoff_s = 0;
    } else {
      backoff_s = std::min(std::max(1.0, backoff_s * 2), config_.period_s);
    }
  }
}

}  // namespace livemap::hub::ngsi
