#include "hub/http/http.hpp"

#include <algorithm>
#include <array>
#include <deque>
#include <sstream>
#include <thread>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/http/span_body.hpp>
#include <boost/beast/version.hpp>
#include <boost/beast/websocket.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/core/log.hpp"
#include "common/core/version.hpp"

namespace livemap::hub::http {

namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
namespace asio = boost::asio;
namespace websocket = boost::beast::websocket;
using tcp = asio::ip::tcp;

std::optional<std::string> Request::header(const std::string& lower_name) const {
  auto it = headers.find(lower_name);
  if (it == headers.end()) return std::nullopt;
  return it->second;
}

Response error_response(int status, const std::string& message) {
  Response r;
  r.status = status;
  // Replace, not throw: a message can quote what a client sent.
  r.body = nlohmann::json{{"error", message}, {"status", status}}.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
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

// Whether `s` is well-formed UTF-8 (RFC 3629: no overlong forms, no surrogates, nothing past
// U+10FFFF). Written out because none of the hub's libraries offers a validator on its own
// (nlohmann::json finds bad UTF-8 only when it throws while dumping).
bool valid_utf8(std::string_view s) {
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = 0;
    uint32_t cp = 0;
    if (c < 0x80) { ++i; continue; }
    if ((c & 0xe0) == 0xc0) { n = 1; cp = c & 0x1f; }
    else if ((c & 0xf0) == 0xe0) { n = 2; cp = c & 0x0f; }
    else if ((c & 0xf8) == 0xf0) { n = 3; cp = c & 0x07; }
    else return false;
    if (s.size() - i <= n) return false;  // truncated sequence
    for (std::size_t k = 1; k <= n; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xc0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3f);
    }
    static constexpr uint32_t kMin[] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return false;
    i += n + 1;
  }
  return true;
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
  if (!valid_utf8(out)) return make_error(ErrorCode::kInvalidArgument, "not valid UTF-8");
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
    if (!key || !value) {
      return make_error(ErrorCode::kInvalidArgument, "malformed query string: " + (!key ? key.error().message : value.error().message));
    }
    query[std::move(*key)] = std::move(*value);
  }
  return ok();
}

void Router::add(std::string method, std::string pattern, Handler handler, RouteOptions options) {
  auto segments = split_path(pattern);
  routes_.push_back(Route{std::move(method), std::move(pattern), std::move(segments), std::move(handler), options});
}

void Router::add_stream(std::string pattern, std::shared_ptr<Broadcaster> channel) {
  streams_.emplace_back(std::move(pattern), std::move(channel));
}

std::shared_ptr<Broadcaster> Router::stream_for(const std::string& path) const {
  for (const auto& [pattern, channel] : streams_) {
    if (pattern == path) return channel;
  }
  return nullptr;
}

bool Router::match(const Route& r, const std::vector<std::string>& segments, std::map<std::string, std::string>* params) {
  const bool rest = !r.segments.empty() && r.segments.back().rfind("{*", 0) == 0;
  if (rest ? segments.size() < r.segments.size() : r.segments.size() != segments.size()) return false;
  for (std::size_t i = 0; i < r.segments.size(); ++i) {
    const std::string& want = r.segments[i];
    if (rest && i + 1 == r.segments.size()) {
      std::string tail;
      for (std::size_t k = i; k < segments.size(); ++k) tail += (k > i ? "/" : "") + segments[k];
      if (params) (*params)[want.substr(2, want.size() - 3)] = tail;
      return true;
    }
    if (want.size() > 2 && want.front() == '{' && want.back() == '}') {
      if (params) (*params)[want.substr(1, want.size() - 2)] = segments[i];
    } else if (want != segments[i]) {
      return false;
    }
  }
  return true;
}

std::string Router::pattern_for(const std::string& path) const {
  const auto segments = split_path(path);
  for (const Route& r : routes_) {
    if (match(r, segments, nullptr)) return r.pattern;
  }
  for (const auto& [pattern, channel] : streams_) {
    if (pattern == path) return pattern;
  }
  return "";
}

namespace {

// Compares without an early exit, so response times say nothing about the token.
bool same_token(const std::string& a, const std::string& b) {
  unsigned diff = a.size() == b.size() ? 0u : 1u;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned>(a[i] ^ b[i % std::max<std::size_t>(b.size(), 1)]);
  return diff == 0;
}

}  // namespace

Response Router::dispatch(Request& request) const {
  const auto segments = split_path(request.path);
  bool path_matched = false;
  for (const Route& r : routes_) {
    std::map<std::string, std::string> params;
    if (!match(r, segments, &params)) continue;
    path_matched = true;
    if (r.method != request.method && !(r.method == "GET" && request.method == "HEAD")) continue;
    if (r.options.admin) {
      if (admin_token_.empty()) return error_response(403, "admin endpoints are disabled: set http.admin_token_file in the hub config");
      const auto auth = request.header("authorization");
      if (!auth || auth->rfind("Bearer ", 0) != 0) {
        Response denied = error_response(401, "this endpoint needs \"Authorization: Bearer <token>\"");
        denied.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"livemap-hub\"");
        return denied;
      }
      if (!same_token(auth->substr(7), admin_token_)) return error_response(403, "the bearer token is not the hub's admin token");
    }
    request.params = std::move(params);
    return r.handler(request);
  }
  if (path_matched) return error_response(405, "method " + request.method + " is not allowed on " + request.path);
  if (stream_for(request.path)) return error_response(405, "method " + request.method + " is not allowed on " + request.path);
  return error_response(404, "no such resource: " + request.path);
}

void Broadcaster::publish(const std::string& event_type, std::string json_text) {
  auto m = std::make_shared<Message>();
  m->sse_frame = "event: " + event_type + "\ndata: " + json_text + "\n\n";
  m->text = std::move(json_text);
  std::vector<std::shared_ptr<Subscriber>> live;
  {
    std::lock_guard lock(mu_);
    ++published_;
    live.reserve(subs_.size());
    for (auto it = subs_.begin(); it != subs_.end();) {
      if (auto sp = it->lock()) {
        live.push_back(std::move(sp));
        ++it;
      } else {
        it = subs_.erase(it);
      }
    }
  }
  for (auto& sub : live) sub->deliver(m);
}

bool Broadcaster::subscribe(const std::shared_ptr<Subscriber>& s) {
  std::lock_guard lock(mu_);
  std::erase_if(subs_, [](const auto& w) { return w.expired(); });
  if (subs_.size() >= max_subscribers_) return false;
  subs_.push_back(s);
  return true;
}

void Broadcaster::unsubscribe(const Subscriber* s) {
  std::lock_guard lock(mu_);
  std::erase_if(subs_, [s](const auto& w) {
    auto sp = w.lock();
    return !sp || sp.get() == s;
  });
}

void Broadcaster::count_dropped() {
  std::lock_guard lock(mu_);
  ++dropped_;
}

std::size_t Broadcaster::subscribers() const {
  std::lock_guard lock(mu_);
  std::size_t n = 0;
  for (const auto& w : subs_) n += w.expired() ? 0 : 1;
  return n;
}

uint64_t Broadcaster::published() const {
  std::lock_guard lock(mu_);
  return published_;
}

uint64_t Broadcaster::dropped_clients() const {
  std::lock_guard lock(mu_);
  return dropped_;
}

namespace {

// A subscriber on a socket: messages queue on the connection's strand and are written one at
// a time; a client that falls too far behind is closed. SSE writes frames on the raw socket
// after the response header; WebSocket writes text messages.
template <class Derived>
class StreamSession : public Broadcaster::Subscriber, public std::enable_shared_from_this<Derived> {
 public:
  explicit StreamSession(std::shared_ptr<Broadcaster> channel) : channel_(std::move(channel)) {}

  void deliver(std::shared_ptr<const Broadcaster::Message> m) override {
    asio::post(self().executor(), [me = this->shared_from_this(), m = std::move(m)]() mutable {
      if (me->closed_) return;
      if (me->queue_.size() >= me->channel_->max_queued()) {
        me->channel_->count_dropped();
        return me->finish();
      }
      me->queue_.push_back(std::move(m));
      if (!me->writing_) me->write_next();
    });
  }

 protected:
  Derived& self() { return static_cast<Derived&>(*this); }
  void begin() {
    if (!channel_->subscribe(this->shared_from_this())) {
      log::component("hub.http")->warn("stream refused a client: subscriber limit reached");
      return finish();
    }
  }
  void write_next() {
    if (queue_.empty() || closed_) {
      writing_ = false;
      return;
    }
    writing_ = true;
    self().write_message(*queue_.front(), [me = this->shared_from_this()](beast::error_code ec, std::size_t) {
      me->queue_.pop_front();  // the message just written; finish() keeps it while in flight
      if (ec || me->closed_) {
        me->writing_ = false;
        return me->finish();
      }
      me->write_next();
    });
  }
  void finish() {
    if (closed_) return;
    closed_ = true;
    // A message being written must outlive the write: drop only the ones waiting behind it.
    if (writing_) {
      queue_.erase(queue_.begin() + 1, queue_.end());
    } else {
      queue_.clear();
    }
    channel_->unsubscribe(this);
    self().close_transport();
  }

  std::shared_ptr<Broadcaster> channel_;
  std::deque<std::shared_ptr<const Broadcaster::Message>> queue_;
  bool writing_ = false;
  bool closed_ = false;
};

class SseSession final : public StreamSession<SseSession> {
 public:
  SseSession(tcp::socket socket, std::shared_ptr<Broadcaster> channel)
      : StreamSession(std::move(channel)), socket_(std::move(socket)) {}
  auto executor() { return socket_.get_executor(); }

  void run() {
    header_ = std::string("HTTP/1.1 200 OK\r\nServer: livemap-hub/") + kVersion +
              "\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: close\r\n"
              "X-Accel-Buffering: no\r\n\r\n: livemap stream\n\n";
    asio::async_write(socket_, asio::buffer(header_), [me = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return me->finish();
      me->begin();
      me->watch();
    });
  }
  template <class F>
  void write_message(const Broadcaster::Message& m, F&& done) {
    asio::async_write(socket_, asio::buffer(m.sse_frame), std::forward<F>(done));
  }
  void close_transport() {
    beast::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
  }

 private:
  // The client sends nothing more; a read ending means it went away.
  void watch() {
    socket_.async_read_some(asio::buffer(scratch_), [me = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return me->finish();
      me->watch();
    });
  }
  tcp::socket socket_;
  std::string header_;
  std::array<char, 512> scratch_{};
};

class WsSession final : public StreamSession<WsSession> {
 public:
  static constexpr std::size_t kMaxClientMessage = 4096;
  WsSession(tcp::socket socket, std::shared_ptr<Broadcaster> channel)
      : StreamSession(std::move(channel)), ws_(std::move(socket)) {}
  auto executor() { return ws_.get_executor(); }

  void run(bhttp::request<bhttp::string_body> req) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator([](websocket::response_type& res) {
      res.set(bhttp::field::server, std::string("livemap-hub/") + kVersion);
    }));
    ws_.text(true);
    // Clients only send pings and the close: a message over 4 KiB (or a frame announcing one)
    // ends the session before its payload is buffered.
    ws_.read_message_max(kMaxClientMessage);
    ws_.async_accept(req, [me = shared_from_this()](beast::error_code ec) {
      if (ec) return me->finish();
      me->begin();
      me->read();
    });
  }
  template <class F>
  void write_message(const Broadcaster::Message& m, F&& done) {
    ws_.async_write(asio::buffer(m.text), std::forward<F>(done));
  }
  void close_transport() {
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

 private:
  // Reads (and drops) what the client sends; this also answers pings and sees the close.
  void read() {
    ws_.async_read(buffer_, [me = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return me->finish();
      me->buffer_.consume(me->buffer_.size());
      me->read();
    });
  }
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
};

}  // namespace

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
    const auto t_start = std::chrono::steady_clock::now();
    if (req.method() == bhttp::verb::get) {
      std::string path;
      std::map<std::string, std::string> query;
      if (parse_target(std::string(req.target()), path, query)) {
        if (auto channel = router_.stream_for(path)) {
          stream_.expires_never();
          if (options_.observer) options_.observer("GET", path, websocket::is_upgrade(req) ? 101 : 200, 0.0);
          if (websocket::is_upgrade(req)) {
            std::make_shared<WsSession>(stream_.release_socket(), channel)->run(parser_->release());
          } else {
            std::make_shared<SseSession>(stream_.release_socket(), channel)->run();
          }
          return;
        }
      }
    }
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
    if (request.method == "HEAD") {
      response.body.clear();
      response.shared_body.reset();
    }
    if (options_.observer) {
      options_.observer(request.method, router_.pattern_for(request.path), response.status,
                        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count());
    }
    write(std::move(response), keep_alive, version);
  }

  template <class Body>
  void send(std::shared_ptr<bhttp::response<Body>> res, const Response& r, bool keep_alive) {
    res->set(bhttp::field::server, std::string("livemap-hub/") + kVersion);
    res->set(bhttp::field::content_type, r.content_type);
    bool cache_set = false;
    for (const auto& [k, v] : r.headers) {
      res->set(k, v);
      cache_set |= beast::iequals(k, "cache-control");
    }
    if (!cache_set) res->set(bhttp::field::cache_control, "no-store");
    res->keep_alive(keep_alive);
    res->prepare_payload();
    response_ = res;
    bhttp::async_write(stream_, *res, beast::bind_front_handler(&Session::on_write, shared_from_this(), keep_alive));
  }

  void write(Response r, bool keep_alive, unsigned version) {
    const auto status = static_cast<bhttp::status>(r.status);
    if (r.shared_body) {
      // A cached representation: sent from the shared buffer, which the session keeps alive.
      auto res = std::make_shared<bhttp::response<bhttp::span_body<const char>>>(status, version);
      res->body() = beast::span<const char>(r.shared_body->data(), r.shared_body->size());
      shared_body_ = r.shared_body;
      return send(std::move(res), r, keep_alive);
    }
    auto res = std::make_shared<bhttp::response<bhttp::string_body>>(status, version);
    res->body() = std::move(r.body);
    send(std::move(res), r, keep_alive);
  }

  void on_write(bool keep_alive, beast::error_code ec, std::size_t) {
    response_.reset();
    shared_body_.reset();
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
  std::shared_ptr<const std::string> shared_body_;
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

  asio::steady_timer accept_pause{ioc};
  std::chrono::steady_clock::time_point last_accept_log{};
  uint64_t accept_failures = 0;

  void accept() {
    acceptor.async_accept(asio::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec == asio::error::operation_aborted) return;
      if (!ec) {
        beast::error_code nd;
        socket.set_option(tcp::no_delay(true), nd);
        std::make_shared<Session>(std::move(socket), router, options)->run();
        accept();
        return;
      }
      // Out of descriptors (EMFILE/ENFILE) or memory: the pending connection stays in the
      // backlog, so accepting again at once would spin. Pause, and log once a second at most.
      ++accept_failures;
      const auto now = std::chrono::steady_clock::now();
      if (now - last_accept_log >= std::chrono::seconds(1)) {
        log->warn("accept failed: {} ({} failures so far; pausing 100 ms each; raise LimitNOFILE= if this persists)", ec.message(),
                  accept_failures);
        last_accept_log = now;
      }
      accept_pause.expires_after(std::chrono::milliseconds(100));
      accept_pause.async_wait([this](beast::error_code wait_ec) {
        if (wait_ec != asio::error::operation_aborted) accept();
      });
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
