#include <sys/socket.h>
#include <sys/time.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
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
  // Not UTF-8, raw or escaped, in the path or the query: refused by name (a 400, never a 500).
  EXPECT_TRUE(parse_target("/caf%C3%A9?q=%E2%82%AC", path, q)) << "well-formed UTF-8 passes";
  EXPECT_EQ(path, "/caf\xc3\xa9");
  for (const char* bad : {"/bad%FF", "/over%C0%AF", "/x?q=%ED%A0%80", "/x?q=\xc3", "/trunc%E2%82"}) {
    auto st = parse_target(bad, path, q);
    ASSERT_FALSE(st) << bad;
    EXPECT_NE(st.error().message.find("not valid UTF-8"), std::string::npos) << bad << ": " << st.error().message;
  }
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
  const std::string latin1 = test::raw_exchange(port, "GET /caf\xe9?x=%FF HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(latin1.rfind("HTTP/1.1 400", 0), 0u) << latin1;
  EXPECT_EQ(test::http_get(port, "/hello").status, 200) << "still serving";
}

// A server with one live-stream route, started on a free port.
struct StreamServer {
  StreamServer() {
    Router router;
    router.add_stream("/stream", channel);
    auto s = Server::create({.port = 0, .threads = 2}, std::move(router));
    EXPECT_TRUE(s) << s.error().message;
    server = std::move(*s);
    EXPECT_TRUE(server->start());
  }
  ~StreamServer() { server->stop(); }
  std::shared_ptr<Broadcaster> channel = std::make_shared<Broadcaster>(100, 4);
  std::unique_ptr<Server> server;
};

TEST(Stream, AWebSocketClientSendingAHugeFrameIsClosedBeforeItIsBuffered) {
  StreamServer srv;
  const auto& channel = srv.channel;
  boost::asio::io_context ioc;
  boost::beast::websocket::stream<boost::asio::ip::tcp::socket> ws(ioc);
  ws.next_layer().connect({boost::asio::ip::make_address("127.0.0.1"), srv.server->port()});
  ws.handshake("127.0.0.1", "/stream");
  ASSERT_TRUE(test::eventually([&] { return channel->subscribers() == 1; }, std::chrono::seconds(5)));
  // The header of one 15 MiB masked text frame, and a little of its payload; never finished.
  std::string frame = {static_cast<char>(0x81), static_cast<char>(0x80 | 127)};
  const uint64_t len = 15ULL << 20;
  for (int i = 7; i >= 0; --i) frame.push_back(static_cast<char>((len >> (8 * i)) & 0xff));
  frame += std::string(4, '\x11') + std::string(1024, 'a');
  boost::asio::write(ws.next_layer(), boost::asio::buffer(frame));
  // The hub answers at the frame header (read_message_max) with a close frame, code 1009
  // "message too big", instead of buffering the 15 MiB.
  std::string reply;
  std::array<char, 64> buf{};
  boost::system::error_code ec;
  const timeval five_s{5, 0};  // a hub that buffers instead fails the test rather than hanging it
  ASSERT_EQ(setsockopt(ws.next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &five_s, sizeof five_s), 0);
  while (reply.size() < 4 && !ec) reply.append(buf.data(), ws.next_layer().read_some(boost::asio::buffer(buf), ec));
  ASSERT_GE(reply.size(), 4u) << ec.message();
  EXPECT_EQ(static_cast<unsigned char>(reply[0]), 0x88) << "a close frame";
  EXPECT_EQ((static_cast<unsigned char>(reply[2]) << 8) | static_cast<unsigned char>(reply[3]), 1009);
  ws.next_layer().close();
  EXPECT_TRUE(test::eventually([&] { return channel->subscribers() == 0; }, std::chrono::seconds(5)));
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

TEST(Stream, SseAndWebSocketClientsReceiveEveryMessageAndSlowOnesAreDropped) {
  StreamServer srv;
  const auto& channel = srv.channel;
  const uint16_t port = srv.server->port();

  boost::asio::io_context ioc;
  // SSE: a raw socket reading the event stream.
  boost::asio::ip::tcp::socket sse(ioc);
  sse.connect({boost::asio::ip::make_address("127.0.0.1"), port});
  boost::asio::write(sse, boost::asio::buffer(std::string("GET /stream HTTP/1.1\r\nHost: x\r\n\r\n")));
  // WebSocket through Beast's client.
  boost::beast::websocket::stream<boost::asio::ip::tcp::socket> ws(ioc);
  ws.next_layer().connect({boost::asio::ip::make_address("127.0.0.1"), port});
  ws.handshake("127.0.0.1", "/stream");
  ASSERT_TRUE(test::eventually([&] { return channel->subscribers() == 2; }, std::chrono::seconds(5)));

  for (int i = 0; i < 3; ++i) channel->publish("update", nlohmann::json{{"n", i}}.dump());
  for (int i = 0; i < 3; ++i) {
    boost::beast::flat_buffer b;
    ws.read(b);
    EXPECT_EQ(nlohmann::json::parse(boost::beast::buffers_to_string(b.data()))["n"], i);
  }
  std::string got;
  std::array<char, 4096> buf{};
  while (got.find("data: {\"n\":2}") == std::string::npos) {
    const std::size_t n = sse.read_some(boost::asio::buffer(buf));
    got.append(buf.data(), n);
  }
  EXPECT_NE(got.find("Content-Type: text/event-stream"), std::string::npos) << got;
  EXPECT_NE(got.find("event: update\ndata: {\"n\":0}\n\n"), std::string::npos) << got;
  EXPECT_LT(got.find("{\"n\":0}"), got.find("{\"n\":1}"));

  // A client that stops reading falls behind and is disconnected; the other one stays.
  ws.next_layer().close();  // the WebSocket client goes away abruptly
  const std::string big(256 * 1024, 'x');
  for (int i = 0; i < 200; ++i) channel->publish("update", "\"" + big + "\"");
  EXPECT_TRUE(test::eventually([&] { return channel->subscribers() <= 1; }, std::chrono::seconds(10)));
  EXPECT_TRUE(test::eventually([&] { return channel->subscribers() == 0; }, std::chrono::seconds(10)))
      << "the SSE client that never reads is dropped once its queue is full";
  EXPECT_GE(channel->dropped_clients(), 1u);
  const std::string again = test::raw_exchange(port, "GET /stream HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(again.rfind("HTTP/1.1 200 OK", 0), 0u) << "the stream still takes clients: " << again;
  EXPECT_NE(test::raw_exchange(port, "POST /stream HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n").find("405"), std::string::npos);
}

TEST(Router, AdminRoutesAndTheStreamPath) {
  Router r;
  r.add("POST", "/admin", [](const Request&) { return Response{.body = "{}"}; }, {.admin = true});
  Request a{.method = "POST", .path = "/admin"};
  EXPECT_EQ(r.dispatch(a).status, 403) << "no token configured: admin routes are off";
  r.set_admin_token("a-long-enough-token");
  Request b{.method = "POST", .path = "/admin", .headers = {{"authorization", "Bearer a-long-enough-token"}}};
  EXPECT_EQ(r.dispatch(b).status, 200);
  Request c{.method = "POST", .path = "/admin", .headers = {{"authorization", "Bearer a-long-enough-tokeN"}}};
  EXPECT_EQ(r.dispatch(c).status, 403);
  Request d{.method = "POST", .path = "/admin", .headers = {{"authorization", "Basic abc"}}};
  EXPECT_EQ(r.dispatch(d).status, 401);
  EXPECT_EQ(r.pattern_for("/admin"), "/admin");
  EXPECT_EQ(r.pattern_for("/elsewhere"), "");
}

}  // namespace
}  // namespace livemap::hub::http
