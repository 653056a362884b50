#include "hub/http/http.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <charconv>
#include <cmath>
#include <deque>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/http/span_body.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/version.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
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

void Router::add_stream(std::string pattern, std::shared_ptr<Broadcaster> channel, Scope scope) {
  streams_.push_back(StreamRoute{std::move(pattern), std::move(channel), scope});
}

std::shared_ptr<Broadcaster> Router::stream_for(const std::string& path) const {
  for (const auto& s : streams_) {
    if (s.pattern == path) return s.channel;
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

std::vector<Router::RouteInfo> Router::routes() const {
  std::vector<RouteInfo> out;
  for (const Route& r : routes_) out.push_back({r.method, r.pattern, r.options.scope, false});
  for (const auto& s : streams_) out.push_back({"GET", s.pattern, s.scope, true});
  return out;
}

std::string Router::pattern_for(const std::string& path) const {
  const auto segments = split_path(path);
  for (const Route& r : routes_) {
    if (match(r, segments, nullptr)) return r.pattern;
  }
  for (const auto& s : streams_) {
    if (s.pattern == path) return s.pattern;
  }
  return "";
}

std::optional<Response> Router::authorize(Request& request, Scope required) const {
  request.caller = access_->identify(request);
  request.query.erase("access_token");  // a credential, not a parameter of the route
  if (required == Scope::kOpen) return std::nullopt;  // no data: served whatever the credentials
  if (required <= request.caller.scope && request.caller.kind != Caller::Kind::kBadToken) return std::nullopt;
  const std::string need(scope_name(required));
  Response denied;
  // RFC 6750 §3: what was wrong, and the scope that would do.
  switch (request.caller.kind) {
    case Caller::Kind::kBadToken:
      denied = error_response(401, "the bearer token is not one this hub knows (or the Authorization header is not \"Bearer <token>\")");
      denied.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"livemap-hub\", error=\"invalid_token\"");
      break;
    case Caller::Kind::kAnonymous:
      denied = error_response(401, request.path + " needs a token with scope " + need + ": \"Authorization: Bearer <token>\"");
      denied.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"livemap-hub\", scope=\"" + need + "\"");
      break;
    case Caller::Kind::kToken:
      denied = error_response(403, "token \"" + request.caller.name + "\" has scope " + std::string(scope_name(request.caller.scope)) +
                                       "; " + request.path + " needs " + need);
      denied.headers.emplace_back("WWW-Authenticate",
                                  "Bearer realm=\"livemap-hub\", error=\"insufficient_scope\", scope=\"" + need + "\"");
      break;
  }
  return denied;
}

std::optional<Response> Router::authorize_stream(Request& request) const {
  for (const auto& s : streams_) {
    if (s.pattern == request.path) return authorize(request, s.scope);
  }
  return std::nullopt;
}

std::string Router::allowed_methods(const std::string& path) const {
  const auto segments = split_path(path);
  std::set<std::string> methods;
  for (const Route& r : routes_) {
    if (!match(r, segments, nullptr)) continue;
    methods.insert(r.method);
    if (r.method == "GET") methods.insert("HEAD");
  }
  if (stream_for(path)) methods.insert("GET");
  if (methods.empty()) return "";
  std::string out;
  for (const auto& m : methods) out += m + ", ";
  return out + "OPTIONS";
}

Response Router::dispatch(Request& request) const {
  if (request.method == "OPTIONS") {
    // RFC 9110 §9.3.7: what the resource allows; no data, so no scope is needed.
    const std::string allow = allowed_methods(request.path);
    if (allow.empty()) return error_response(404, "no such resource: " + request.path);
    Response r;
    r.status = 204;
    r.headers.emplace_back("Allow", allow);
    return r;
  }
  const auto segments = split_path(request.path);
  bool path_matched = false;
  for (const Route& r : routes_) {
    std::map<std::string, std::string> params;
    if (!match(r, segments, &params)) continue;
    path_matched = true;
    if (r.method != request.method && !(r.method == "GET" && request.method == "HEAD")) continue;
    if (auto denied = authorize(request, r.options.scope)) return std::move(*denied);
    request.params = std::move(params);
    return r.handler(request);
  }
  if (path_matched || stream_for(request.path)) {
    Response r = error_response(405, "method " + request.method + " is not allowed on " + request.path);
    r.headers.emplace_back("Allow", allowed_methods(request.path));
    return r;
  }
  return error_response(404, "no such resource: " + request.path);
}

Broadcaster::Broadcaster(std::size_t max_subscribers, std::size_t max_queued)
    : max_subscribers_(max_subscribers), max_queued_(max_queued) {
  std::random_device rd;
  epoch_ = fmt::format("{:08x}", rd());
}

std::optional<uint64_t> Broadcaster::sequence_of(std::string_view event_id) const {
  if (event_id.size() <= epoch_.size() + 1 || event_id.substr(0, epoch_.size()) != epoch_ || event_id[epoch_.size()] != '-') {
    return std::nullopt;
  }
  const std::string_view digits = event_id.substr(epoch_.size() + 1);
  uint64_t n = 0;
  const auto [p, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), n);
  if (ec != std::errc() || p != digits.data() + digits.size()) return std::nullopt;
  return n;
}

void Broadcaster::publish(const std::string& event_type, std::string json_text) {
  auto m = std::make_shared<Message>();
  m->text = std::move(json_text);
  std::vector<std::shared_ptr<Subscriber>> live;
  {
    std::lock_guard lock(mu_);
    ++published_;
    m->id = published_;
    m->sse_frame = "id: " + epoch_ + "-" + std::to_string(m->id) + "\nevent: " + event_type + "\ndata: " + m->text + "\n\n";
    recent_.push_back(m);
    if (recent_.size() > kReplay) recent_.pop_front();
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

bool Broadcaster::subscribe(const std::shared_ptr<Subscriber>& s, std::optional<uint64_t> after, bool* resumed) {
  std::lock_guard lock(mu_);
  std::erase_if(subs_, [](const auto& w) { return w.expired(); });
  if (subs_.size() >= max_subscribers_) return false;
  subs_.push_back(s);
  if (after) {
    // Held: ids recent_.front()->id … published_; resumable from front − 1 on, and at most
    // half a subscriber's queue at once (more would drop the client it is meant to help).
    uint64_t oldest = recent_.empty() ? published_ + 1 : recent_.front()->id;
    const uint64_t room = std::max<uint64_t>(1, max_queued_ / 2);
    if (published_ >= room) oldest = std::max(oldest, published_ - room + 1);
    const bool ok = *after <= published_ && *after + 1 >= oldest;
    if (resumed) *resumed = ok;
    // Delivered under the lock: a message published from now on reaches this subscriber
    // only after these (publish takes the lock before it delivers).
    if (ok) {
      for (const auto& m : recent_) {
        if (m->id > *after) s->deliver(m);
      }
    }
  }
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
  // `after`: the client's Last-Event-ID; false when it asked to resume and cannot.
  bool begin(std::optional<uint64_t> after = std::nullopt) {
    bool resumed = true;
    if (!channel_->subscribe(this->shared_from_this(), after, &resumed)) {
      log::component("hub.http")->warn("stream refused a client: subscriber limit reached");
      finish();
      return true;
    }
    return resumed;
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

// The lowest layer of a stream: the TCP socket under TLS, or the plain one.
template <class Stream>
void close_socket(Stream& stream) {
  beast::error_code ec;
  auto& socket = beast::get_lowest_layer(stream).socket();
  socket.shutdown(tcp::socket::shutdown_both, ec);
  socket.close(ec);
}

template <class Stream>
class SseSession final : public StreamSession<SseSession<Stream>> {
 public:
  SseSession(Stream stream, std::shared_ptr<Broadcaster> channel)
      : StreamSession<SseSession<Stream>>(std::move(channel)), stream_(std::move(stream)) {}
  auto executor() { return stream_.get_executor(); }

  // `last_event_id`: the Last-Event-ID header of a reconnecting EventSource. The messages
  // since it follow at once; when they are gone, a `reset` event first tells the client to
  // load the state again (GET /api/v1/objects) before it applies updates.
  void run(std::optional<std::string> last_event_id = std::nullopt) {
    std::optional<uint64_t> after;
    bool unreadable = false;
    if (last_event_id) {
      after = this->channel_->sequence_of(*last_event_id);
      unreadable = !after;  // another hub process's id, or none this hub gives
    }
    header_ = std::string("HTTP/1.1 200 OK\r\nServer: livemap-hub/") + kVersion +
              "\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: close\r\n"
              "X-Accel-Buffering: no\r\n\r\n: livemap stream\nretry: 2000\n\n";
    asio::async_write(stream_, asio::buffer(header_), [me = this->shared_from_this(), after, unreadable](beast::error_code ec, std::size_t) {
      if (ec) return me->finish();
      if (!me->begin(after) || unreadable) {
        auto reset = std::make_shared<Broadcaster::Message>();
        reset->sse_frame = "event: reset\ndata: {\"reason\":\"the messages after Last-Event-ID are no longer held: load the state again\"}\n\n";
        me->queue_.push_front(std::move(reset));
        if (!me->writing_) me->write_next();
      }
      me->watch();
    });
  }
  template <class F>
  void write_message(const Broadcaster::Message& m, F&& done) {
    asio::async_write(stream_, asio::buffer(m.sse_frame), std::forward<F>(done));
  }
  void close_transport() { close_socket(stream_); }

 private:
  // The client sends nothing more; a read ending means it went away.
  void watch() {
    stream_.async_read_some(asio::buffer(scratch_), [me = this->shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return me->finish();
      me->watch();
    });
  }
  Stream stream_;
  std::string header_;
  std::array<char, 512> scratch_{};
};

template <class Stream>
class WsSession final : public StreamSession<WsSession<Stream>> {
 public:
  static constexpr std::size_t kMaxClientMessage = 4096;
  WsSession(Stream stream, std::shared_ptr<Broadcaster> channel)
      : StreamSession<WsSession<Stream>>(std::move(channel)), ws_(std::move(stream)) {}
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
    ws_.async_accept(req, [me = this->shared_from_this()](beast::error_code ec) {
      if (ec) return me->finish();
      me->begin();
      me->read();
    });
  }
  template <class F>
  void write_message(const Broadcaster::Message& m, F&& done) {
    ws_.async_write(asio::buffer(m.text), std::forward<F>(done));
  }
  void close_transport() { close_socket(ws_); }

 private:
  // Reads (and drops) what the client sends; this also answers pings and sees the close.
  void read() {
    ws_.async_read(buffer_, [me = this->shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return me->finish();
      me->buffer_.consume(me->buffer_.size());
      me->read();
    });
  }
  websocket::stream<Stream> ws_;
  beast::flat_buffer buffer_;
};

// What every connection shares: the routes, the limits and the rate limiter.
struct SessionEnv {
  const Router& router;
  const ServerOptions& options;
  RateLimiter& limiter;
  std::atomic<uint64_t>& tls_handshake_failures;
};

std::string client_address(const tcp::socket& socket) {
  beast::error_code ec;
  const auto ep = socket.remote_endpoint(ec);
  return ec ? std::string("unknown") : ep.address().to_string();
}

// One HTTP/1.1 connection, plain or over TLS (`Derived` owns the stream): reads requests,
// answers them in order, and hands stream subscriptions over to an SSE or WebSocket session.
template <class Derived>
class HttpSession {
 public:
  HttpSession(const SessionEnv& env, std::string client) : env_(env), client_(std::move(client)) {}

 protected:
  Derived& derived() { return static_cast<Derived&>(*this); }

  void read() {
    parser_.emplace();
    parser_->header_limit(static_cast<uint32_t>(env_.options.max_header_bytes));
    parser_->body_limit(env_.options.max_body_bytes);
    beast::get_lowest_layer(derived().stream()).expires_after(std::chrono::seconds(env_.options.idle_timeout_s));
    bhttp::async_read(derived().stream(), buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, derived().shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == bhttp::error::end_of_stream || ec == beast::error::timeout || ec == asio::error::connection_reset ||
        ec == asio::ssl::error::stream_truncated) {
      return derived().close();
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
    Request request;
    request.method = std::string(req.method_string());
    request.target = std::string(req.target());
    for (const auto& field : req) {
      std::string name(field.name_string());
      std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
      request.headers[name] = std::string(field.value());
    }
    const bool keep_alive = req.keep_alive();
    const unsigned version = req.version();
    Response response;
    const Status parsed = parse_target(request.target, request.path, request.query);
    if (const double wait = env_.limiter.admit(client_, t_start); wait > 0) {
      response = error_response(429, fmt::format("too many requests from {}: at most {:g} a second, bursts of {:g}", client_,
                                                 env_.options.rate_limit_per_s, env_.options.rate_limit_burst));
      response.headers.emplace_back("Retry-After", std::to_string(static_cast<long>(std::ceil(wait))));
    } else if (!parsed) {
      response = error_response(400, parsed.error().message);
    } else if (auto channel = req.method() == bhttp::verb::get ? env_.router.stream_for(request.path) : nullptr) {
      if (auto denied = env_.router.authorize_stream(request)) {
        response = std::move(*denied);
      } else {
        beast::get_lowest_layer(derived().stream()).expires_never();
        const bool upgrade = websocket::is_upgrade(req);
        if (env_.options.observer) env_.options.observer("GET", request.path, upgrade ? 101 : 200, 0.0);
        using Stream = std::remove_reference_t<decltype(derived().stream())>;
        if (upgrade) {
          std::make_shared<WsSession<Stream>>(derived().release_stream(), channel)->run(parser_->release());
        } else {
          std::make_shared<SseSession<Stream>>(derived().release_stream(), channel)->run(request.header("last-event-id"));
        }
        return;
      }
    } else {
      request.body = std::move(req.body());
      try {
        response = env_.router.dispatch(request);
      } catch (const std::exception& e) {
        log::component("hub.http")->error("{} {}: handler failed: {}", request.method, request.target, e.what());
        response = error_response(500, "internal error");
      }
    }
    if (request.method == "HEAD") {
      // RFC 9110 §9.3.2: the header GET would send, Content-Length included, without the body.
      head_length_ = response.shared_body ? response.shared_body->size() : response.body.size();
      response.body.clear();
      response.shared_body.reset();
    }
    add_cors(request, response);
    if (env_.options.observer) {
      env_.options.observer(request.method, env_.router.pattern_for(request.path), response.status,
                            std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count());
    }
    write(std::move(response), keep_alive, version);
  }

  // CORS (Fetch standard): an allowed Origin may read the response; a preflight learns what
  // the route allows, that Authorization may be sent, and how long to remember it.
  void add_cors(const Request& request, Response& response) const {
    const auto origin = request.header("origin");
    const auto& allowed = env_.options.cors_allow_origins;
    if (!origin || allowed.empty()) return;
    const bool any = std::find(allowed.begin(), allowed.end(), "*") != allowed.end();
    if (!any && std::find(allowed.begin(), allowed.end(), *origin) == allowed.end()) return;
    response.headers.emplace_back("Access-Control-Allow-Origin", any ? "*" : *origin);
    if (!any) response.headers.emplace_back("Vary", "Origin");
    if (request.method == "OPTIONS" && request.header("access-control-request-method")) {
      for (const auto& [k, v] : response.headers) {
        if (k == "Allow") response.headers.emplace_back("Access-Control-Allow-Methods", v);
        if (k == "Allow") break;
      }
      response.headers.emplace_back("Access-Control-Allow-Headers", "Authorization, Accept, Content-Type, Last-Event-ID");
      response.headers.emplace_back("Access-Control-Max-Age", "600");
    } else {
      response.headers.emplace_back("Access-Control-Expose-Headers", "Link, Retry-After, WWW-Authenticate, NGSILD-Results-Count");
    }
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
    if (head_length_) res->content_length(*std::exchange(head_length_, std::nullopt));
    response_ = res;
    bhttp::async_write(derived().stream(), *res,
                       beast::bind_front_handler(&HttpSession::on_write, derived().shared_from_this(), keep_alive));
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
    if (!ec && linger_) return derived().linger();
    if (ec || !keep_alive) return derived().close();
    read();
  }

  const SessionEnv& env_;
  std::string client_;
  beast::flat_buffer buffer_;
  std::optional<bhttp::request_parser<bhttp::string_body>> parser_;
  std::shared_ptr<void> response_;
  std::shared_ptr<const std::string> shared_body_;
  bool linger_ = false;
  std::optional<std::size_t> head_length_;  // a HEAD request: the length GET's body has
};

class PlainSession final : public HttpSession<PlainSession>, public std::enable_shared_from_this<PlainSession> {
 public:
  PlainSession(tcp::socket socket, const SessionEnv& env) : HttpSession(env, client_address(socket)), stream_(std::move(socket)) {}
  void run() { asio::dispatch(stream_.get_executor(), beast::bind_front_handler(&PlainSession::read, shared_from_this())); }
  beast::tcp_stream& stream() { return stream_; }
  beast::tcp_stream release_stream() { return std::move(stream_); }
  void close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }
  // After refusing a request the client may still be sending it: closing at once would reset
  // the connection and could destroy the error reply before the client reads it. Stop
  // sending, then read and discard for up to 2 s until the client closes.
  void linger() {
    beast::error_code ignored;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
    stream_.expires_after(std::chrono::seconds(2));
    drain_more();
  }

 private:
  void drain_more() {
    stream_.async_read_some(asio::buffer(scratch_), [self = shared_from_this()](beast::error_code e, std::size_t) {
      if (!e) self->drain_more();
    });
  }
  beast::tcp_stream stream_;
  std::array<char, 4096> scratch_{};
};

using TlsStream = beast::ssl_stream<beast::tcp_stream>;

class TlsSession final : public HttpSession<TlsSession>, public std::enable_shared_from_this<TlsSession> {
 public:
  static constexpr auto kHandshakeTimeout = std::chrono::seconds(10);
  TlsSession(tcp::socket socket, std::shared_ptr<asio::ssl::context> ctx, const SessionEnv& env)
      : HttpSession(env, client_address(socket)), ctx_(std::move(ctx)), stream_(std::move(socket), *ctx_) {}
  void run() {
    asio::dispatch(stream_.get_executor(), [self = shared_from_this()] {
      beast::get_lowest_layer(self->stream_).expires_after(kHandshakeTimeout);
      self->stream_.async_handshake(asio::ssl::stream_base::server, [self](beast::error_code ec) {
        if (ec) {
          // Port scanners, plain-HTTP clients and untrusting clients end here: counted, logged at debug.
          ++self->env_.tls_handshake_failures;
          log::component("hub.http")->debug("TLS handshake with {} failed: {}", self->client_, ec.message());
          return close_socket(self->stream_);
        }
        self->read();
      });
    });
  }
  TlsStream& stream() { return stream_; }
  TlsStream release_stream() { return std::move(stream_); }
  // Sends close_notify, waiting at most 5 s for the peer's.
  void close() {
    beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(5));
    stream_.async_shutdown([self = shared_from_this()](beast::error_code) { close_socket(self->stream_); });
  }
  void linger() { close(); }

 private:
  std::shared_ptr<asio::ssl::context> ctx_;  // outlives the stream that refers to it
  TlsStream stream_;
};

// TLS 1.2 and 1.3 only, with the forward-secret AEAD suites of Mozilla's "intermediate" profile.
Result<std::shared_ptr<asio::ssl::context>> make_tls_context(const std::filesystem::path& cert, const std::filesystem::path& key) {
  auto ctx = std::make_shared<asio::ssl::context>(asio::ssl::context::tls_server);
  ctx->set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 | asio::ssl::context::no_sslv3 |
                   asio::ssl::context::no_tlsv1 | asio::ssl::context::no_tlsv1_1 | asio::ssl::context::single_dh_use);
  SSL_CTX* native = ctx->native_handle();
  SSL_CTX_set_min_proto_version(native, TLS1_2_VERSION);
  SSL_CTX_set_options(native, SSL_OP_NO_RENEGOTIATION | SSL_OP_NO_COMPRESSION | SSL_OP_CIPHER_SERVER_PREFERENCE);
  // AES-128-GCM first: as strong as the web needs and a third less work per byte than AES-256.
  SSL_CTX_set_ciphersuites(native, "TLS_AES_128_GCM_SHA256:TLS_AES_256_GCM_SHA384:TLS_CHACHA20_POLY1305_SHA256");
  SSL_CTX_set_cipher_list(native,
                          "ECDHE-ECDSA-AES128-GCM-SHA256:ECDHE-RSA-AES128-GCM-SHA256:ECDHE-ECDSA-AES256-GCM-SHA384:"
                          "ECDHE-RSA-AES256-GCM-SHA384:ECDHE-ECDSA-CHACHA20-POLY1305:ECDHE-RSA-CHACHA20-POLY1305");
  beast::error_code ec;
  if (!std::filesystem::exists(cert)) return make_error(ErrorCode::kNotFound, "http.tls_cert_file " + cert.string() + " does not exist");
  if (!std::filesystem::exists(key)) return make_error(ErrorCode::kNotFound, "http.tls_key_file " + key.string() + " does not exist");
  ctx->use_certificate_chain_file(cert.string(), ec);
  if (ec) return make_error(ErrorCode::kInvalidArgument, "http.tls_cert_file " + cert.string() + " is not a PEM certificate chain: " + ec.message());
  ctx->use_private_key_file(key.string(), asio::ssl::context::pem, ec);
  if (ec) return make_error(ErrorCode::kInvalidArgument, "http.tls_key_file " + key.string() + " is not a PEM private key: " + ec.message());
  if (SSL_CTX_check_private_key(native) != 1) {
    return make_error(ErrorCode::kInvalidArgument, "http.tls_key_file " + key.string() + " is not the key of " + cert.string());
  }
  return ctx;
}

}  // namespace

struct Server::Impl {
  Impl(const ServerOptions& o, Router r)
      : options(o), router(std::move(r)), limiter(options.rate_limit_per_s, options.rate_limit_burst) {}
  ServerOptions options;
  Router router;
  RateLimiter limiter;
  std::atomic<uint64_t> tls_handshake_failures{0};
  SessionEnv env{router, options, limiter, tls_handshake_failures};
  std::mutex tls_mu;
  std::shared_ptr<asio::ssl::context> tls;  // null: plain HTTP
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
        std::shared_ptr<asio::ssl::context> ctx;
        {
          std::lock_guard lock(tls_mu);
          ctx = tls;
        }
        if (ctx) {
          std::make_shared<TlsSession>(std::move(socket), std::move(ctx), env)->run();
        } else {
          std::make_shared<PlainSession>(std::move(socket), env)->run();
        }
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
  auto impl = std::make_unique<Impl>(options, std::move(router));
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return make_error(ErrorCode::kInvalidArgument, "http.tls_cert_file and http.tls_key_file go together: give both or neither");
  }
  if (!options.tls_cert_file.empty()) {
    auto ctx = make_tls_context(options.tls_cert_file, options.tls_key_file);
    if (!ctx) return std::move(ctx).error();
    impl->tls = std::move(*ctx);
  }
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
bool Server::tls() const {
  std::lock_guard lock(impl_->tls_mu);
  return impl_->tls != nullptr;
}
uint64_t Server::rate_limited() const { return impl_->limiter.limited(); }
uint64_t Server::tls_handshake_failures() const { return impl_->tls_handshake_failures.load(); }

Status Server::reload_tls() {
  if (!tls()) return make_error(ErrorCode::kInvalidArgument, "the server runs without TLS");
  auto ctx = make_tls_context(impl_->options.tls_cert_file, impl_->options.tls_key_file);
  if (!ctx) return std::move(ctx).error();
  std::lock_guard lock(impl_->tls_mu);
  impl_->tls = std::move(*ctx);  // connections already open keep the context they started with
  return ok();
}

Status Server::start() {
  if (impl_->running) return make_error(ErrorCode::kInternal, "HTTP server started twice");
  impl_->running = true;
  impl_->accept();
  for (int i = 0; i < impl_->options.threads; ++i) impl_->threads.emplace_back([this] { impl_->ioc.run(); });
  impl_->log->info("serving {}://{}:{}/", tls() ? "https" : "http", impl_->options.bind_address, port());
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
