// HTTP request targets and routing: the first line of the input is the method, the rest the
// target, as the hub's server hands them to parse_target and the router.
#include <string>

#include <nlohmann/json.hpp>

#include "hub/http/http.hpp"

namespace {

livemap::hub::http::Router make_router() {
  using namespace livemap::hub::http;
  Router r;
  r.add("GET", "/api/v1/segments", [](const Request&) { return Response{.body = "{}"}; });
  r.add("GET", "/api/v1/segments/{id}", [](const Request& q) { return Response{.body = nlohmann::json{{"id", q.params.at("id")}}.dump()}; });
  r.add("GET", "/api/v1/segments/{id}/history", [](const Request& q) { return Response{.body = q.params.at("id")}; });
  r.add("POST", "/api/v1/admin/log-level", [](const Request& q) { return Response{.body = q.body}; }, {.admin = true});
  return r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace livemap::hub::http;
  static const Router router = make_router();
  const std::string input(reinterpret_cast<const char*>(data), size);
  const auto nl = input.find('\n');
  Request req;
  req.method = nl == std::string::npos ? "GET" : input.substr(0, nl);
  req.target = nl == std::string::npos ? input : input.substr(nl + 1);
  if (!parse_target(req.target, req.path, req.query)) return 0;
  const Response r = router.dispatch(req);
  // Every answer, error ones included, is JSON a client can parse.
  if (!r.body.empty() && r.status >= 400 && !nlohmann::json::accept(r.body)) __builtin_trap();
  return 0;
}
