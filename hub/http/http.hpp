// A small HTTP/1.1 server on Boost.Beast: one port, a fixed pool of threads, keep-alive,
// header and body limits, idle timeouts, and a router of exact paths and {param} segments.
// Handlers are plain functions of a request; they never see sockets.
#pragma once

#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/core/result.hpp"
#include "hub/http/access.hpp"

namespace livemap::hub::http {

struct Request {
  std::string method;
  std::string target;  // as sent
  std::string path;    // decoded, without the query
  std::map<std::string, std::string> query;   // decoded; a repeated key keeps the last value
  std::map<std::string, std::string> params;  // from {name} segments of the route
  std::map<std::string, std::string> headers; // lower-case names
  std::string body;
  Caller caller;  // set by the router before the handler runs

  std::optional<std::string> header(const std::string& lower_name) const;
};

struct Response {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  // When set, sent instead of `body`: a cached representation shared by many responses.
  std::shared_ptr<const std::string> shared_body;
};

// A live channel. Clients subscribe with GET on a stream route, as Server-Sent Events or, when
// they ask to upgrade, as a WebSocket; every published message reaches every subscriber. A
// client that falls `max_queued` messages behind is disconnected rather than buffered.
class Broadcaster {
 public:
  struct Message {
    uint64_t id = 0;        // 1, 2, … in the order published
    std::string text;       // the JSON payload (WebSocket text frame)
    std::string sse_frame;  // "id: <epoch>-<id>\nevent: <type>\ndata: <text>\n\n"
  };
  class Subscriber {
   public:
    virtual ~Subscriber() = default;
    virtual void deliver(std::shared_ptr<const Message> m) = 0;
  };
  explicit Broadcaster(std::size_t max_subscribers = 10'000, std::size_t max_queued = 256);
  void publish(const std::string& event_type, std::string json_text);
  std::size_t subscribers() const;
  uint64_t published() const;
  uint64_t dropped_clients() const;
  std::size_t max_queued() const { return max_queued_; }
  // SSE ids are "<epoch>-<n>", the epoch random per channel (per hub process), so an id
  // given by an earlier process is never taken for one of this one's.
  const std::string& epoch() const { return epoch_; }
  // n of an SSE id this channel gave; nullopt for another epoch or an unreadable id.
  std::optional<uint64_t> sequence_of(std::string_view event_id) const;

  // For the server's sessions. With `after` (an SSE client's Last-Event-ID), the messages
  // published since that id are delivered first, in order and without a gap before the live
  // ones; when they are no longer held (the last `kReplay`, and at most half of
  // `max_queued`), or the id is not one this channel gave, `*resumed` is set false (the
  // client must reload the state).
  static constexpr std::size_t kReplay = 256;
  bool subscribe(const std::shared_ptr<Subscriber>& s, std::optional<uint64_t> after = std::nullopt, bool* resumed = nullptr);
  void unsubscribe(const Subscriber* s);
  void count_dropped();

 private:
  std::size_t max_subscribers_;
  std::size_t max_queued_;
  std::string epoch_;
  mutable std::mutex mu_;
  std::vector<std::weak_ptr<Subscriber>> subs_;
  std::deque<std::shared_ptr<const Message>> recent_;  // the last kReplay messages
  uint64_t published_ = 0;
  uint64_t dropped_ = 0;
};

// A JSON error body {"error": message, "status": code}.
Response error_response(int status, const std::string& message);

using Handler = std::function<Response(const Request&)>;

struct RouteOptions {
  Scope scope = Scope::kPublic;  // what a caller needs (see access.hpp)
};

class Router {
 public:
  // `pattern` is an absolute path; a segment "{name}" matches one path segment; a last
  // segment "{*name}" matches the rest of the path.
  void add(std::string method, std::string pattern, Handler handler, RouteOptions options = {});
  // GET on `pattern` subscribes to `channel` (SSE, or WebSocket on upgrade).
  void add_stream(std::string pattern, std::shared_ptr<Broadcaster> channel, Scope scope = Scope::kObjects);
  // Who may call: the scope without a token and the token set (default: public, no tokens).
  void set_access(std::shared_ptr<Access> access) { access_ = std::move(access); }
  const std::shared_ptr<Access>& access() const { return access_; }
  Response dispatch(Request& request) const;
  // Identifies the caller (request.caller) and answers 401 or 403 when it may not call a
  // route needing `required`; nullopt: go ahead.
  std::optional<Response> authorize(Request& request, Scope required) const;
  // The same for the stream route at request.path.
  std::optional<Response> authorize_stream(Request& request) const;
  // The stream channel for a path, if it is one.
  std::shared_ptr<Broadcaster> stream_for(const std::string& path) const;
  // Every route, streams included: for documentation and the access tests.
  struct RouteInfo {
    std::string method, pattern;
    Scope scope;
    bool stream;
  };
  std::vector<RouteInfo> routes() const;
  // The route pattern a path matches ("" when none): bounded labels for metrics.
  std::string pattern_for(const std::string& path) const;
  // The methods a path allows ("GET, HEAD, OPTIONS"), for Allow; empty when no route matches.
  std::string allowed_methods(const std::string& path) const;

 private:
  struct Route {
    std::string method;
    std::string pattern;
    std::vector<std::string> segments;
    Handler handler;
    RouteOptions options;
  };
  struct StreamRoute {
    std::string pattern;
    std::shared_ptr<Broadcaster> channel;
    Scope scope;
  };
  static bool match(const Route& r, const std::vector<std::string>& segments, std::map<std::string, std::string>* params);
  std::vector<Route> routes_;
  std::vector<StreamRoute> streams_;
  std::shared_ptr<Access> access_ = std::make_shared<Access>();
};

// Splits and percent-decodes a target. Errors on malformed escapes.
Status parse_target(const std::string& target, std::string& path, std::map<std::string, std::string>& query);

// Called after each response: method, route pattern ("" when none matched), status, seconds.
using RequestObserver = std::function<void(const std::string&, const std::string&, int, double)>;

struct ServerOptions {
  std::string bind_address = "127.0.0.1";
  uint16_t port = 8080;  // 0: any free port
  int threads = 2;
  std::size_t max_header_bytes = 8 * 1024;
  std::size_t max_body_bytes = 1024 * 1024;
  int idle_timeout_s = 30;
  // TLS (1.2 and 1.3) on the port when both are set: a PEM certificate chain and its key.
  std::filesystem::path tls_cert_file, tls_key_file;
  // Requests a second per client address (token bucket, bursts of `rate_limit_burst`);
  // over it: 429 with Retry-After. 0: no limit.
  double rate_limit_per_s = 0;
  double rate_limit_burst = 0;
  // Cross-origin reads from browsers (CORS): origins whose pages may read the responses,
  // "*" any; empty: no CORS headers. A preflight (OPTIONS) on a route gets its methods.
  std::vector<std::string> cors_allow_origins;
  RequestObserver observer;
};

class Server {
 public:
  static Result<std::unique_ptr<Server>> create(const ServerOptions& options, Router router);
  ~Server();
  Status start();
  void stop();
  uint16_t port() const;  // the bound port
  bool tls() const;
  // Reads the certificate and key files again; new connections use them, open ones keep
  // theirs. An error (the old pair stays) names the file.
  Status reload_tls();
  uint64_t rate_limited() const;           // requests answered 429
  uint64_t tls_handshake_failures() const;

  struct Impl;

 private:
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace livemap::hub::http
