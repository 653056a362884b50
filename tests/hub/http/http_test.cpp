#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "hub/http/http.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub::http {
namespace {

TEST(ParseTarget, DecodesPathAndQuery) {
  std::string path;
  std::map<std::string, std::string> q;
  ASSERT_TRUE(parse_target("/api/v1/segments%2Fx?bbox=1,2,3,4&name=a+b%20c&flag", path, q));
  EXPECT_EQ(path, "/api/v1/segments/x");
  EXPECT_EQ(q.at("bbox"), "1,2,3,4");
  EXPECT_EQ(q.at("name"), "a b c");
  EXPECT_EQ(q.at("flag"), "");
  EXPECT_FALSE(parse_target("no-slash", path, q));
  EXPECT_FALSE(parse_target("/bad%zz", path, q));
  EXPECT_FALSE(parse_target("/truncated%2", path, q));
  EXPECT_FALSE(parse_target("/nul%00byte", path, q));
}

Router test_router() {
  Router r;
  r.add("GET", "/hello", [](const Request&) { return Response{.body = R"({"hello":"world"})"}; });
  r.add("GET", "/items/{id}", [](const Request& req) { return Response{.body = nlohmann::json{{"id", req.params.at("id")}}.dump()}; });
  r.add("POST", "/items", [](const Request& req) { return Response{.status = 201, .body = req.body}; });
  r.add("GET", "/boom", [](const Request&) -> Response { throw std::runtime_error("handler bug"); });
  return r;
}

TEST(Router, MatchesPathsMethodsAndParams) {
  Router r = test_router();
  Request a{.method = "GET", .path = "/items/42"};
  EXPECT_EQ(nlohmann::json::parse(r.dispatch(a).body)["id"], "42");
  Request b{.method = "DELETE", .path = "/hello"};
  EXPECT_EQ(r.dispatch(b).status, 405);
  Request c{.method = "GET", .path = "/nothing/here"};
  const Response nf = r.dispatch(c);
  EXPECT_EQ(nf.status, 404);
  EXPECT_EQ(nlohmann::json::parse(nf.body)["error"], "no such resource: /nothing/here");
  Request d{.method = "HEAD", .path = "/hello"};
  EXPECT_EQ(r.dispatch(d).status, 200);
}

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = Server::create({.bind_address = "127.0.0.1", .port = 0, .threads = 2, .max_header_bytes = 2048,
                             .max_body_bytes = 1024},
                            test_router());
    ASSERT_TRUE(s) << s.error().message;
    server = std::move(*s);
    ASSERT_TRUE(server->start());
  }
  std::unique_ptr<Server> server;
};

TEST_F(ServerTest, ServesJsonOverRealSockets) {
  auto r = test::http_get(server->port(), "/hello");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(nlohmann::json::parse(r.body)["hello"], "world");
  EXPECT_EQ(test::http_get(server->port(), "/missing").status, 404);
}

TEST_F(ServerTest, KeepAliveServesSeveralRequestsOnOneConnection) {
  const std::string two = "GET /hello HTTP/1.1\r\nHost: x\r\n\r\nGET /items/7 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
  const std::string reply = test::raw_exchange(server->port(), two);
  EXPECT_NE(reply.find(R"({"hello":"world"})"), std::string::npos) << reply;
  EXPECT_NE(reply.find(R"({"id":"7"})"), std::string::npos) << reply;
}

TEST_F(ServerTest, HostileRequestsGetClearErrorsAndTheServerKeepsServing) {
  const uint16_t port = server->port();
  EXPECT_NE(test::raw_exchange(port, "THIS IS NOT HTTP\r\n\r\n").find("400"), std::string::npos);
  const std::string huge_header = "GET /hello HTTP/1.1\r\nHost: x\r\nX-Junk: " + std::string(8192, 'a') + "\r\n\r\n";
  EXPECT_NE(test::raw_exchange(port, huge_header).find("431"), std::string::npos);
  const std::string big_body = "POST /items HTTP/1.1\r\nHost: x\r\nContent-Length: 5000\r\n\r\n" + std::string(5000, 'b');
  EXPECT_NE(test::raw_exchange(port, big_body).find("413"), std::string::npos);
  EXPECT_NE(test::raw_exchange(port, "GET /hello%zz HTTP/1.1\r\nHost: x\r\n\r\n").find("400"), std::string::npos);
  const std::string boom = test::raw_exchange(port, "GET /boom HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_NE(boom.find("500"), std::string::npos);
  EXPECT_EQ(boom.find("handler bug"), std::string::npos) << "internals are not leaked to clients";
  EXPECT_EQ(test::http_get(port, "/hello").status, 200) << "still serving";
}

TEST(Server, APortInUseIsAClearError) {
  auto first = Server::create({.port = 0}, Router{});
  ASSERT_TRUE(first);
  auto second = Server::create({.port = (*first)->port()}, Router{});
  ASSERT_FALSE(second);
  EXPECT_NE(second.error().message.find("bind"), std::string::npos) << second.error().message;
  auto bad = Server::create({.bind_address = "not-an-ip"}, Router{});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("not an IP address"), std::string::npos);
}

}  // namespace
}  // namespace livemap::hub::http
