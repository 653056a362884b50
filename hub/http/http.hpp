// A small HTTP/1.1 server on Boost.Beast: one port, a fixed pool of threads, keep-alive,
// header and body limits, idle timeouts, and a router of exact paths and {param} segments.
// Handlers are plain functions of a request; they never see sockets.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "common/core/result.hpp"

namespace livemap::hub::http {

struct Request {
  std::string method;
  std::string target;  // as sent
  std::string path;    // decoded, without the query
  std::map<std::string, std::string> query;   // decoded; a repeated key keeps the last value
  std::map<std::string, std::string> params;  // from {name} segments of the route
  std::map<std::string, std::string> headers; // lower-case names
  std::string body;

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
    std::string text;       // the JSON payload (WebSocket text frame)
    std::string sse_frame;  // "event: <type>\ndata: <text>\n\n"
  };
  class Subscriber {
   public:
    virtual ~Subscriber() = default;
    virtual void deliver(std::shared_ptr<const Message> m) = 0;
  };
  explicit Broadcaster(std::size_t max_subscribers = 10'000, std::size_t max_queued = 256)
      : max_subscribers_(max_subscribers), max_queued_(max_queued) {}
  void publish(const std::string& event_type, std::string json_text);
  std::size_t subscribers() const;
  uint64_t published() const;
  uint64_t dropped_clients() const;
  std::size_t max_queued() const { return max_queued_; }

  // For the server's sessions.
  bool subscribe(const std::shared_ptr<Subscriber>& s);
  void unsubscribe(const Subscriber* s);
  void count_dropped();

 private:
  std::size_t max_subscribers_;
  std::size_t max_queued_;
  mutable std::mutex mu_;
  std::vector<std::weak_ptr<Subscriber>> subs_;
  uint64_t published_ = 0;
  uint64_t dropped_ = 0;
};

// A JSON error body {"error": message, "status": code}.
Response error_response(int status, const std::string& message);

using Handler = std::function<Response(const Request&)>;

struct RouteOptions {
  bool admin = false;  // requires "Authorization: Bearer <admin token>"
};

class Router {
 public:
  // `pattern` is an absolute path; a segment "{name}" matches one path segment; a last
  // segment "{*name}" matches the rest of the path.
  void add(std::string method, std::string pattern, Handler handler, RouteOptions options = {});
  // GET on `pattern` subscribes to `channel` (SSE, or WebSocket on upgrade).
  void add_stream(std::string pattern, std::shared_ptr<Broadcaster> channel);
  // The admin token; empty: admin routes answer 403.
  void set_admin_token(std::string token) { admin_token_ = std::move(token); }
  Response dispatch(Request& request) const;
  // The stream channel for a path, if it is one.
  std::shared_ptr<Broadcaster> stream_for(const std::string& path) const;
  // The route pattern a path matches ("" when none): bounded labels for metrics.
  std::string pattern_for(const std::string& path) const;

 private:
  struct Route {
    std::string method;
    std::string pattern;
    std::vector<std::string> segments;
    Handler handler;
    RouteOptions options;
  };
  static bool match(const Route& r, const std::vector<std::string>& segments, std::map<std::string, std::string>* params);
  std::vector<Route> routes_;
  std::vector<std::pair<std::string, std::shared_ptr<Broadcaster>>> streams_;
  std::string admin_token_;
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
  RequestObserver observer;
};

class Server {
 public:
  static Result<std::unique_ptr<Server>> create(const ServerOptions& options, Router router);
  ~Server();
  Status start();
  void stop();
  uint16_t port() const;  // the bound port

  struct Impl;

 private:
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace livemap::hub::http
