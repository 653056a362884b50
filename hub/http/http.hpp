// A small HTTP/1.1 server on Boost.Beast: one port, a fixed pool of threads, keep-alive,
// header and body limits, idle timeouts, and a router of exact paths and {param} segments.
// Handlers are plain functions of a request; they never see sockets.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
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
};

// A JSON error body {"error": message, "status": code}.
Response error_response(int status, const std::string& message);

using Handler = std::function<Response(const Request&)>;

class Router {
 public:
  // `pattern` is an absolute path; a segment "{name}" matches one path segment.
  void add(std::string method, std::string pattern, Handler handler);
  Response dispatch(Request& request) const;

 private:
  struct Route {
    std::string method;
    std::vector<std::string> segments;
    Handler handler;
  };
  std::vector<Route> routes_;
};

// Splits and percent-decodes a target. Errors on malformed escapes.
Status parse_target(const std::string& target, std::string& path, std::map<std::string, std::string>& query);

struct ServerOptions {
  std::string bind_address = "127.0.0.1";
  uint16_t port = 8080;  // 0: any free port
  int threads = 2;
  std::size_t max_header_bytes = 8 * 1024;
  std::size_t max_body_bytes = 1024 * 1024;
  int idle_timeout_s = 30;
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
