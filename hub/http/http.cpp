#include "hub/http/http.hpp"

#include <algorithm>
#include <array>
#include <sstream>
#include <thread>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/version.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/log.hpp"
#include "common/core/version.hpp"

namespace livemap::hub::http {

namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;

std::optional<std::string> Request::header(const std::string& lower_name) const {
  auto it = headers.find(lower_name);
  if (it == headers.end()) return std::nullopt;
  return it->second;
}

Response error_response(int status, const std::string& message) {
  Response r;
  r.status = status;
  r.body = nlohmann::json{{"error", message}, {"status", status}}.dump();
  return r;
}

namespace {

std::vector<std::string> split_path(const std::string& path) {
  std::vector<std::string> out;
  std::stringstream ss(path);
  for (std::string seg; std::getline(ss, seg, '/');) {
    if (!seg.empty()) out.push_back(seg);
  }
  return out;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

Result<std::string> percent_decode(std::string_view s, bool plus_is_space) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (c == '%') {
      if (i + 2 >= s.size()) {
        return make_error(ErrorCode::kInvalidArgument, "truncated percent escape");
      }
      const int hi = hex_value(s[i + 1]);
      const int lo = hex_value(s[i + 2]);
      if (hi < 0 || lo < 0) return make_error(ErrorCode::kInvalidArgument, "bad percent escape");
      const char decoded = static_cast<char>(hi * 16 + lo);
      if (decoded == '\0') return make_error(ErrorCode::kInvalidArgument, "NUL in request target");
      out.push_back(decoded);
      i += 2;
    } else if (c == '+' && plus_is_space) {
      out.push_back(' ');
    } else {
      out.push_back(c);
    }
  }
  return out;
}

}  // namespace

Status parse_target(const std::string& target, std::string& path, std::map<std::string, std::string>& query) {
  if (target.empty() || target[0] != '/') return make_error(ErrorCode::kInvalidArgument, "request target must start with /");
  const auto q = target.find('?');
  auto p = percent_decode(std::string_view(target).substr(0, q), false);
  if (!p) return std::move(p).error().with_context("path");
  path = std::move(*p);
  query.clear();
  if (q == std::string::npos) return ok();
  std::string_view rest = std::string_view(target).substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    const std::string_view pair = rest.substr(0, amp);
    rest = amp == std::string_view::npos ? std::string_view() : rest.substr(amp + 1);
    if (pair.empty()) continue;
    const auto eq = pair.find('=');
    auto key = percent_decode(pair.substr(0, eq), true);
    auto value = percent_decode(eq == std::string_view::npos ? std::string_view() : pair.substr(eq + 1), true);
    if (!key || !value) return make_error(ErrorCode::kInvalidArgument, "malformed query string");
    query[std::move(*key)] = std::move(*value);
  }
  return ok();
}

void Router::add(std::string method, std::string pattern, Handler handler) {
  routes_.push_back(Route{std::move(method), split_path(pattern), std::move(handler)});
}

Response Router::dispatch(Request& request) const {
  const auto segments = split_path(request.path);
  bool path_matched = false;
  for (const Route& r : routes_) {
    if (r.segments.size() != segments.size()) continue;
    std::map<std::string, std::string> params;
    bool match = true;
    for (std::size_t i = 0; i < segments.size() && match; ++i) {
      const std::string& want = r.segments[i];
      if (want.size() > 2 && want.front() == '{' && want.back() == '}') {
        params[want.substr(1, want.size() - 2)] = segments[i];
      } else {
        match = want == segments[i];
      }
    }
    if (!match) continue;
    path_matched = true;
    if (r.method != request.method && !(r.method == "GET" && request.method == "HEAD")) continue;
    request.params = std::move(params);
    return r.handler(request);
  }
  if (path_matched) return error_response(405, "method " + request.method + " is not allowed on " + request.path);
  return error_response(404, "no such resource: " + request.path);
}

namespace {

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket socket, const Router& router, const ServerOptions& options)
      : stream_(std::move(socket)), router_(router), options_(options) {}

  void run() {
    asio::dispatch(stream_.get_executor(), beast::bind_front_handler(&Session::read, shared_from_this()));
  }

 private:
  void read() {
    parser_.emplace();
    parser_->header_limit(static_cast<uint32_t>(options_.max_header_bytes));
    parser_->body_limit(options_.max_body_bytes);
    stream_.expires_after(std::chrono::seconds(options_.idle_timeout_s));
    bhttp::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&Session::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == bhttp::error::end_of_stream || ec == beast::error::timeout || ec == asio::error::connection_reset) {
      return close();
    }
    if (ec) {
      // Malformed or oversized requests get an answer, then the connection closes.
      int status = 400;
      if (ec == bhttp::error::header_limit) status = 431;
      if (ec == bhttp::error::body_limit) status = 413;
      Response r = error_response(status, "bad request: " + ec.message());
      linger_ = true;
      return write(std::move(r), false, 11);
    }
    auto& req = parser_->get();
    Request request;
    request.method = std::string(req.method_string());
    request.target = std::string(req.target());
    for (const auto& field : req) {
      std::string name(field.name_string());
      std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
      request.headers[name] = std::string(field.value());
    }
    request.body = std::move(req.body());
    const bool keep_alive = req.keep_alive();
    const unsigned version = req.version();
    Response response;
    if (auto st = parse_target(request.target, request.path, request.query); !st) {
      response = error_response(400, st.error().message);
    } else {
      try {
        response = router_.dispatch(request);
      } catch (const std::exception& e) {
        log::component("hub.http")->error("{} {}: handler failed: {}", request.method, request.target, e.what());
        response = error_response(500, "internal error");
      }
    }
    if (request.method == "HEAD") response.body.clear();
    write(std::move(response), keep_alive, version);
  }

  void write(Response r, bool keep_alive, unsigned version) {
    auto res = std::make_shared<bhttp::response<bhttp::string_body>>(static_cast<bhttp::status>(r.status), version);
    res->set(bhttp::field::server, std::string("livemap-hub/") + kVersion);
    res->set(bhttp::field::content_type, r.content_type);
    res->set(bhttp::field::cache_control, "no-store");
    for (const auto& [k, v] : r.headers) res->set(k, v);
    res->keep_alive(keep_alive);
    res->body() = std::move(r.body);
    res->prepare_payload();
    response_ = res;
    bhttp::async_write(stream_, *res, beast::bind_front_handler(&Session::on_write, shared_from_this(), keep_alive));
  }

  void on_write(bool keep_alive, beast::error_code ec, std::size_t) {
    response_.reset();
    if (!ec && linger_) return drain();
    if (ec || !keep_alive) return close();
    read();
  }

  // After refusing a request the client may still be sending it: closing at once would reset
  // the connection and could destroy the error reply before the client reads it. Stop
  // sending, then read and discard for up to 2 s until the client closes.
  void drain() {
    beast::error_code ignored;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
    stream_.expires_after(std::chrono::seconds(2));
    stream_.async_read_some(asio::buffer(scratch_), [self = shared_from_this()](beast::error_code e, std::size_t) {
      if (!e) self->drain_more();
    });
  }
  void drain_more() {
    stream_.async_read_some(asio::buffer(scratch_), [self = shared_from_this()](beast::error_code e, std::size_t) {
      if (!e) self->drain_more();
    });
  }

  void close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  const Router& router_;
  const ServerOptions& options_;
  std::optional<bhttp::request_parser<bhttp::string_body>> parser_;
  std::shared_ptr<void> response_;
  bool linger_ = false;
  std::array<char, 4096> scratch_{};
};

}  // namespace

struct Server::Impl {
  ServerOptions options;
  Router router;
  asio::io_context ioc;
  tcp::acceptor acceptor{ioc};
  std::vector<std::thread> threads;
  bool running = false;
  log::Logger log = log::component("hub.http");

  void accept() {
    acceptor.async_accept(asio::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec == asio::error::operation_aborted) return;
      if (!ec) {
        beast::error_code nd;
        socket.set_option(tcp::no_delay(true), nd);
        std::make_shared<Session>(std::move(socket), router, options)->run();
      } else {
        log->warn("accept failed: {}", ec.message());
      }
      accept();
    });
  }
};

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() { stop(); }

Result<std::unique_ptr<Server>> Server::create(const ServerOptions& options, Router router) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->router = std::move(router);
  beast::error_code ec;
  const auto address = asio::ip::make_address(options.bind_address, ec);
  if (ec) return make_error(ErrorCode::kInvalidArgument, "http.bind_address \"" + options.bind_address + "\" is not an IP address");
  const tcp::endpoint endpoint(address, options.port);
  auto fail = [&](const char* what) {
    return make_error(ErrorCode::kUnavailable,
                      fmt::format("HTTP {} {}:{}: {}", what, options.bind_address, options.port, ec.message()));
  };
  impl->acceptor.open(endpoint.protocol(), ec);
  if (ec) return fail("open");
  impl->acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  impl->acceptor.bind(endpoint, ec);
  if (ec) return fail("bind");
  impl->acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return fail("listen");
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

uint16_t Server::port() const { return impl_->acceptor.local_endpoint().port(); }

Status Server::start() {
  if (impl_->running) return make_error(ErrorCode::kInternal, "HTTP server started twice");
  impl_->running = true;
  impl_->accept();
  for (int i = 0; i < impl_->options.threads; ++i) impl_->threads.emplace_back([this] { impl_->ioc.run(); });
  impl_->log->info("serving http://{}:{}/", impl_->options.bind_address, port());
  return ok();
}

void Server::stop() {
  if (!impl_ || !impl_->running) return;
  impl_->running = false;
  asio::post(impl_->ioc, [this] {
    beast::error_code ec;
    impl_->acceptor.close(ec);
  });
  impl_->ioc.stop();
  for (auto& t : impl_->threads) t.join();
  impl_->threads.clear();
}

}  // namespace livemap::hub::http
