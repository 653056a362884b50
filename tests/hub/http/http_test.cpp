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
#include "tests/support/tls.hpp"

#include <openssl/ssl.h>
#include <algorithm>
#include <atomic>
#include <sstream>
#include <thread>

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

// The value of a header in a raw reply (case-insensitive name), "" when absent.
std::string header_of(const std::string& reply, std::string name) {
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  std::istringstream in(reply);
  for (std::string line; std::getline(in, line) && line != "\r";) {
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string key = line.substr(0, colon);
    std::transform(key.begin(), key.end(), key.begin(), [](unsigned char c) { return std::tolower(c); });
    if (key != name) continue;
    std::string value = line.substr(colon + 1);
    while (!value.empty() && (value.front() == ' ')) value.erase(value.begin());
    while (!value.empty() && (value.back() == '\r' || value.back() == ' ')) value.pop_back();
    return value;
  }
  return "";
}

// RFC 9110 §9.3.2: HEAD answers with GET's header, Content-Length included, and no body.
TEST_F(ServerTest, HeadSendsTheLengthGetWouldSendAndNoBody) {
  const std::string get = test::raw_exchange(server->port(), "GET /items/12345 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  const std::string head = test::raw_exchange(server->port(), "HEAD /items/12345 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  const std::string body = R"({"id":"12345"})";
  EXPECT_EQ(header_of(get, "content-length"), std::to_string(body.size())) << get;
  EXPECT_EQ(header_of(head, "content-length"), std::to_string(body.size())) << head;
  EXPECT_EQ(header_of(head, "content-type"), header_of(get, "content-type"));
  EXPECT_EQ(head.substr(head.find("\r\n\r\n") + 4), "") << "no body after HEAD's header";
  // Keep-alive after a HEAD: the next response on the connection is read whole, so nothing of
  // a body was sent in between.
  const std::string both = test::raw_exchange(server->port(),
                                              "HEAD /hello HTTP/1.1\r\nHost: x\r\n\r\nGET /items/7 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(both.find(R"({"hello")"), std::string::npos) << both;
  EXPECT_NE(both.find("HTTP/1.1 200 OK\r\n", both.find("\r\n\r\n")), std::string::npos) << both;
  EXPECT_NE(both.find(R"({"id":"7"})"), std::string::npos) << both;
}

// OPTIONS names what a path allows; a method it does not allow gets 405 with Allow too.
TEST_F(ServerTest, OptionsAndRefusedMethodsNameTheAllowedOnes) {
  const std::string opt = test::raw_exchange(server->port(), "OPTIONS /items/3 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(opt.substr(0, 12), "HTTP/1.1 204") << opt;
  EXPECT_EQ(header_of(opt, "allow"), "GET, HEAD, OPTIONS") << opt;
  const std::string put = test::raw_exchange(server->port(), "PUT /hello HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(put.substr(0, 12), "HTTP/1.1 405") << put;
  EXPECT_EQ(header_of(put, "allow"), "GET, HEAD, OPTIONS") << put;
  const std::string none = test::raw_exchange(server->port(), "OPTIONS /nothing HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(none.substr(0, 12), "HTTP/1.1 404") << none;
  EXPECT_EQ(header_of(opt, "access-control-allow-origin"), "") << "no CORS unless configured";
}

// CORS: an allowed origin's page may read responses (also errors, so it can show them) and a
// preflight learns the methods and that Authorization may be sent; another origin gets
// nothing; "*" allows any.
TEST(Server, CorsHeadersGoToAllowedOriginsAndPreflightsAreAnswered) {
  auto s = Server::create({.bind_address = "127.0.0.1", .port = 0, .cors_allow_origins = {"https://dash.example"}}, test_router());
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_TRUE((*s)->start());
  const uint16_t port = (*s)->port();
  const std::string get = test::raw_exchange(port, "GET /hello HTTP/1.1\r\nHost: x\r\nOrigin: https://dash.example\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(header_of(get, "access-control-allow-origin"), "https://dash.example") << get;
  EXPECT_EQ(header_of(get, "vary"), "Origin") << get;
  EXPECT_NE(header_of(get, "access-control-expose-headers").find("Retry-After"), std::string::npos) << get;
  const std::string missing = test::raw_exchange(port, "GET /gone HTTP/1.1\r\nHost: x\r\nOrigin: https://dash.example\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(missing.substr(0, 12), "HTTP/1.1 404");
  EXPECT_EQ(header_of(missing, "access-control-allow-origin"), "https://dash.example");
  const std::string pre = test::raw_exchange(port,
                                             "OPTIONS /items/9 HTTP/1.1\r\nHost: x\r\nOrigin: https://dash.example\r\n"
                                             "Access-Control-Request-Method: GET\r\nAccess-Control-Request-Headers: authorization\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(pre.substr(0, 12), "HTTP/1.1 204") << pre;
  EXPECT_EQ(header_of(pre, "access-control-allow-origin"), "https://dash.example") << pre;
  EXPECT_EQ(header_of(pre, "access-control-allow-methods"), "GET, HEAD, OPTIONS") << pre;
  EXPECT_NE(header_of(pre, "access-control-allow-headers").find("Authorization"), std::string::npos) << pre;
  EXPECT_EQ(header_of(pre, "access-control-max-age"), "600") << pre;
  const std::string other = test::raw_exchange(port, "GET /hello HTTP/1.1\r\nHost: x\r\nOrigin: https://evil.example\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(other.substr(0, 12), "HTTP/1.1 200") << "served, but its page may not read it";
  EXPECT_EQ(header_of(other, "access-control-allow-origin"), "") << other;

  auto any = Server::create({.bind_address = "127.0.0.1", .port = 0, .cors_allow_origins = {"*"}}, test_router());
  ASSERT_TRUE(any) << any.error().message;
  ASSERT_TRUE((*any)->start());
  const std::string star = test::raw_exchange((*any)->port(), "GET /hello HTTP/1.1\r\nHost: x\r\nOrigin: http://localhost:3000\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(header_of(star, "access-control-allow-origin"), "*") << star;
  EXPECT_EQ(header_of(star, "vary"), "");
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
    router.add_stream("/stream", channel, Scope::kPublic);
    auto s = Server::create({.port = 0, .threads = 2}, std::move(router));
    EXPECT_TRUE(s) << s.error().message;
    server = std::move(*s);
    EXPECT_TRUE(server->start());
  }
  ~StreamServer() { server->stop(); }
  std::shared_ptr<Broadcaster> channel = std::make_shared<Broadcaster>(100, 4);
  std::unique_ptr<Server> server;
};

// SSE frames carry ids; an EventSource reconnecting with Last-Event-ID gets what it missed,
// in order, or a reset event when that is no longer held (or the id is not one given).
TEST(Stream, SseClientsResumeAfterLastEventIdOrAreToldToReload) {
  StreamServer srv;  // max_queued 4: at most 2 messages are replayed
  for (int i = 1; i <= 3; ++i) srv.channel->publish("update", "{\"n\":" + std::to_string(i) + "}");
  const uint16_t port = srv.server->port();
  auto connect = [&](const std::string& last_id) {
    std::string req = "GET /stream HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n";
    if (!last_id.empty()) req += "Last-Event-ID: " + last_id + "\r\n";
    // An EventSource keeps its side open (the server takes a closed one for a client gone):
    // what arrives within a second.
    boost::asio::io_context ioc;
    boost::asio::ip::tcp::socket sock(ioc);
    sock.connect({boost::asio::ip::make_address("127.0.0.1"), port});
    timeval tv{.tv_sec = 1, .tv_usec = 0};
    ::setsockopt(sock.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    boost::asio::write(sock, boost::asio::buffer(req + "\r\n"));
    std::string out;
    std::array<char, 4096> buf{};
    for (;;) {
      const ssize_t n = ::recv(sock.native_handle(), buf.data(), buf.size(), 0);
      if (n <= 0) break;
      out.append(buf.data(), static_cast<std::size_t>(n));
    }
    return out;
  };
  const std::string e = srv.channel->epoch();
  ASSERT_EQ(e.size(), 8u);
  const std::string resumed = connect(e + "-1");
  EXPECT_NE(resumed.find("retry: 2000\n"), std::string::npos) << resumed;
  const auto two = resumed.find("id: " + e + "-2\nevent: update\ndata: {\"n\":2}\n\n"),
             three = resumed.find("id: " + e + "-3\nevent: update\ndata: {\"n\":3}\n\n");
  ASSERT_NE(two, std::string::npos) << resumed;
  ASSERT_NE(three, std::string::npos) << resumed;
  EXPECT_LT(two, three);
  EXPECT_EQ(resumed.find("id: " + e + "-1\n"), std::string::npos) << "the client had it";
  EXPECT_EQ(resumed.find("event: reset"), std::string::npos);
  const std::string current = connect(e + "-3");
  EXPECT_EQ(current.find("id: "), std::string::npos) << "nothing missed: " << current;
  EXPECT_EQ(current.find("event: reset"), std::string::npos);
  // Too old to replay (0: three missed, two are replayed at most), never given, an earlier
  // hub process's epoch, unreadable.
  const std::string other_epoch = e == "00000000" ? "00000001" : "00000000";
  for (const std::string& gone : {e + "-0", e + "-99", other_epoch + "-2", std::string("2"), std::string("yesterday")}) {
    const std::string r = connect(gone);
    EXPECT_NE(r.find("event: reset\n"), std::string::npos) << gone << ": " << r;
    EXPECT_EQ(r.find("id: "), std::string::npos) << gone << ": nothing replayed after a reset: " << r;
  }
  const std::string fresh = connect("");
  EXPECT_EQ(fresh.find("event: reset"), std::string::npos) << "a first connection needs no reset";
  EXPECT_EQ(fresh.find("id: "), std::string::npos) << "and gets only what is published from now on";
}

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

std::shared_ptr<Access> test_access(Scope anonymous) {
  TokenSet tokens;
  EXPECT_TRUE(tokens.add_plain("ops", Scope::kAdmin, "admin-token-0123456789"));
  EXPECT_TRUE(tokens.add_plain("tracker", Scope::kObjects, "objects-token-0123456789"));
  EXPECT_TRUE(tokens.add_plain("dashboard", Scope::kPublic, "public-token-0123456789"));
  return std::make_shared<Access>(anonymous, std::move(tokens));
}

std::string www_authenticate(const Response& r) {
  for (const auto& [k, v] : r.headers) {
    if (k == "WWW-Authenticate") return v;
  }
  return "";
}

TEST(Router, ScopedRoutesAnswer401Or403AsRfc6750Says) {
  Router r;
  r.add("POST", "/admin", [](const Request&) { return Response{.body = "{}"}; }, {.scope = Scope::kAdmin});
  r.add("GET", "/objects", [](const Request& q) { return Response{.body = nlohmann::json{{"caller", q.caller.name}}.dump()}; },
        {.scope = Scope::kObjects});
  r.add("GET", "/page", [](const Request&) { return Response{.body = "{}"}; }, {.scope = Scope::kOpen});
  r.set_access(test_access(Scope::kPublic));
  auto call = [&](const std::string& method, const std::string& path, std::optional<std::string> auth) {
    Request q{.method = method, .path = path};
    if (auth) q.headers["authorization"] = *auth;
    return r.dispatch(q);
  };
  const Response none = call("POST", "/admin", std::nullopt);
  EXPECT_EQ(none.status, 401);
  EXPECT_EQ(www_authenticate(none), R"(Bearer realm="livemap-hub", scope="admin")");
  const Response wrong = call("POST", "/admin", "Bearer admin-token-012345678X");
  EXPECT_EQ(wrong.status, 401);
  EXPECT_NE(www_authenticate(wrong).find(R"(error="invalid_token")"), std::string::npos);
  EXPECT_EQ(call("POST", "/admin", "Basic YWRtaW46YWRtaW4=").status, 401);
  const Response low = call("POST", "/admin", "Bearer objects-token-0123456789");
  EXPECT_EQ(low.status, 403);
  EXPECT_NE(www_authenticate(low).find(R"(error="insufficient_scope", scope="admin")"), std::string::npos);
  EXPECT_NE(nlohmann::json::parse(low.body)["error"].get<std::string>().find("token \"tracker\" has scope objects"), std::string::npos);
  EXPECT_EQ(call("POST", "/admin", "Bearer admin-token-0123456789").status, 200);
  EXPECT_EQ(call("POST", "/admin", "bearer admin-token-0123456789").status, 200) << "the scheme is case-insensitive";
  // Scopes include the ones below: an admin token reads objects.
  const Response as_admin = call("GET", "/objects", "Bearer admin-token-0123456789");
  EXPECT_EQ(as_admin.status, 200);
  EXPECT_EQ(nlohmann::json::parse(as_admin.body)["caller"], "ops");
  EXPECT_EQ(call("GET", "/objects", "Bearer public-token-0123456789").status, 403);
  EXPECT_EQ(call("GET", "/objects", std::nullopt).status, 401);
  EXPECT_EQ(call("GET", "/page", "Bearer stale-token").status, 200) << "the open routes carry no data";
  EXPECT_EQ(r.pattern_for("/admin"), "/admin");
  EXPECT_EQ(r.pattern_for("/elsewhere"), "");
}

TEST(Tokens, TheTokenFileIsReadStrictlyAndHoldsOnlyHashes) {
  auto token = new_token();
  ASSERT_TRUE(token);
  EXPECT_EQ(token->size(), 43u) << "32 random bytes, base64url";
  EXPECT_NE(*token, *new_token());
  EXPECT_EQ(token->find_first_of("+/="), std::string::npos);
  const std::string yaml = "tokens:\n  - name: dashboard\n    scope: public\n    sha256: " + sha256_hex(*token) + "\n";
  auto set = TokenSet::parse(yaml, "tokens.yaml");
  ASSERT_TRUE(set) << set.error().message;
  ASSERT_NE(set->find(*token), nullptr);
  EXPECT_EQ(set->find(*token)->name, "dashboard");
  EXPECT_EQ(set->find(sha256_hex(*token)), nullptr) << "the hash itself is not a token";
  EXPECT_EQ(set->find(""), nullptr);
  auto again = TokenSet::parse(set->to_yaml(), "round trip");
  ASSERT_TRUE(again) << again.error().message;
  EXPECT_NE(again->find(*token), nullptr);
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad") << "FIPS 180-2 test vector";
  const std::string h = sha256_hex("x");
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"tokens: {a: 1}", "`tokens` must be a list"},
      {"- a", "expected a map with a `tokens` list"},
      {"tokens:\n  - {name: a, scope: root, sha256: " + h + "}", "\"root\" is not public, objects or admin"},
      {"tokens:\n  - {name: a, scope: public, sha256: abc}", "sha256 must be 64 lower-case hex digits"},
      {"tokens:\n  - {name: a, scope: public, sha256: " + h + ", token: x}", "unknown key \"token\""},
      {"tokens:\n  - {name: a, scope: public}", "needs name, scope and sha256"},
      {"tokens:\n  - {name: a, scope: public, sha256: " + h + "}\n  - {name: a, scope: admin, sha256: " + sha256_hex("y") + "}",
       "token name \"a\" appears twice"},
      {"tokens:\n  - {name: a, scope: public, sha256: " + h + "}\n  - {name: b, scope: admin, sha256: " + h + "}",
       "has the same token as \"a\""},
      {"tokens: [", "not YAML"},
  };
  for (const auto& [text, why] : bad) {
    auto r = TokenSet::parse(text, "tokens.yaml");
    ASSERT_FALSE(r) << text;
    EXPECT_NE(r.error().message.find(why), std::string::npos) << text << ": " << r.error().message;
    EXPECT_NE(r.error().message.find("tokens.yaml"), std::string::npos) << "names the file: " << r.error().message;
  }
  EXPECT_TRUE(TokenSet::parse("", "empty")) << "an empty file: no tokens";
  EXPECT_FALSE(TokenSet::load("/nonexistent/tokens.yaml"));
}

TEST(RateLimiter, ATokenBucketPerClient) {
  RateLimiter limiter(2, 3, 4);
  const auto t0 = std::chrono::steady_clock::time_point{} + std::chrono::hours(1);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(limiter.admit("10.0.0.1", t0), 0) << "the burst: " << i;
  const double wait = limiter.admit("10.0.0.1", t0);
  EXPECT_NEAR(wait, 0.5, 1e-9) << "one token comes back every 1/2 s";
  EXPECT_EQ(limiter.admit("10.0.0.2", t0), 0) << "another client has its own bucket";
  EXPECT_GT(limiter.admit("10.0.0.1", t0 + std::chrono::milliseconds(400)), 0);
  EXPECT_EQ(limiter.admit("10.0.0.1", t0 + std::chrono::milliseconds(900)), 0);
  EXPECT_EQ(limiter.limited(), 2u);
  // The table holds 4 clients; more forget the ones whose buckets refilled, not the busy one.
  for (int i = 3; i < 10; ++i) EXPECT_EQ(limiter.admit("10.0.0." + std::to_string(i), t0 + std::chrono::seconds(10)), 0);
  RateLimiter off(0, 1);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(off.admit("x", t0), 0);
}

TEST(Server, OverTheLimitAClientGets429WithRetryAfterAndOthersAreServed) {
  auto s = Server::create({.bind_address = "127.0.0.1", .port = 0, .threads = 2, .rate_limit_per_s = 0.5, .rate_limit_burst = 3},
                          test_router());
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_TRUE((*s)->start());
  const uint16_t port = (*s)->port();
  for (int i = 0; i < 3; ++i) EXPECT_EQ(test::http_get(port, "/hello").status, 200) << i;
  const std::string reply = test::raw_exchange(port, "GET /hello HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(reply.rfind("HTTP/1.1 429", 0), 0u) << reply;
  EXPECT_NE(reply.find("Retry-After: 2\r\n"), std::string::npos) << "a token every 2 s: " << reply;
  EXPECT_NE(reply.find("too many requests from 127.0.0.1"), std::string::npos) << reply;
  EXPECT_EQ((*s)->rate_limited(), 1u);
}

class TlsServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    cert = test::make_test_certificate(dir.path(), "hub");
    Router r = test_router();
    stream = std::make_shared<Broadcaster>();
    r.add_stream("/stream", stream, Scope::kPublic);
    auto s = Server::create({.bind_address = "127.0.0.1", .port = 0, .threads = 2, .tls_cert_file = cert.cert, .tls_key_file = cert.key},
                            std::move(r));
    ASSERT_TRUE(s) << s.error().message;
    server = std::move(*s);
    ASSERT_TRUE(server->start());
  }
  test::TempDir dir;
  test::TestCertificate cert;
  std::shared_ptr<Broadcaster> stream;
  std::unique_ptr<Server> server;
};

TEST_F(TlsServerTest, ServesHttpsWithTls12AndUpOnly) {
  EXPECT_TRUE(server->tls());
  const auto r = test::https_get(server->port(), "/hello", {.trust = cert.cert});
  ASSERT_EQ(r.status, 200) << r.error;
  EXPECT_EQ(nlohmann::json::parse(r.body)["hello"], "world");
  EXPECT_EQ(r.protocol, "TLSv1.3");
  const auto v12 = test::https_get(server->port(), "/hello", {.trust = cert.cert, .max_version = TLS1_2_VERSION});
  EXPECT_EQ(v12.status, 200) << v12.error;
  EXPECT_EQ(v12.protocol, "TLSv1.2");
  for (int old : {TLS1_VERSION, TLS1_1_VERSION}) {
    const auto r_old = test::https_get(server->port(), "/hello", {.max_version = old});
    EXPECT_EQ(r_old.status, 0) << "TLS " << std::hex << old << " is refused";
    EXPECT_FALSE(r_old.error.empty());
  }
  const auto other = test::make_test_certificate(dir.path(), "stranger");
  const auto untrusted = test::https_get(server->port(), "/hello", {.trust = other.cert});
  EXPECT_EQ(untrusted.status, 0) << "a client trusting another certificate refuses the hub";
  // Plain HTTP on the TLS port gets no HTTP answer; the server counts the failed handshake.
  const std::string plain = test::raw_exchange(server->port(), "GET /hello HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(plain.find("world"), std::string::npos) << plain;
  EXPECT_TRUE(test::eventually([&] { return server->tls_handshake_failures() >= 1; }, std::chrono::seconds(5)));
  EXPECT_EQ(test::https_get(server->port(), "/hello").status, 200) << "and keeps serving";
}

TEST_F(TlsServerTest, StreamsGoOverTlsAsSseAndWebSocket) {
  std::atomic<bool> done{false};
  std::thread publisher([&] {
    while (!done) {
      stream->publish("update", R"({"n":"over-tls"})");
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  const std::string sse = test::tls_exchange(server->port(), "GET /stream HTTP/1.1\r\nHost: x\r\n\r\n", "over-tls");
  EXPECT_EQ(sse.rfind("HTTP/1.1 200 OK", 0), 0u) << sse;
  EXPECT_NE(sse.find("text/event-stream"), std::string::npos);
  EXPECT_NE(sse.find("data: {\"n\":\"over-tls\"}"), std::string::npos) << sse;
  const std::string ws = test::tls_exchange(server->port(),
                                            "GET /stream HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                                            "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
                                            "over-tls");
  EXPECT_EQ(ws.rfind("HTTP/1.1 101", 0), 0u) << ws;
  EXPECT_NE(ws.find("s3pPLMBiTxaQ9kYGzzhZRbK+xOo="), std::string::npos) << "RFC 6455's accept key: " << ws;
  EXPECT_NE(ws.find(R"({"n":"over-tls"})"), std::string::npos) << "a text frame arrived";
  done = true;
  publisher.join();
}

TEST_F(TlsServerTest, ANewCertificateIsTakenOnReloadAndABrokenOneIsRefused) {
  const auto next = test::make_test_certificate(dir.path(), "next");
  std::filesystem::copy_file(next.cert, cert.cert, std::filesystem::copy_options::overwrite_existing);
  std::filesystem::copy_file(next.key, cert.key, std::filesystem::copy_options::overwrite_existing);
  ASSERT_TRUE(server->reload_tls());
  EXPECT_EQ(test::https_get(server->port(), "/hello", {.trust = next.cert}).status, 200);
  test::write_file(cert.key, "not a key");
  auto st = server->reload_tls();
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("http.tls_key_file"), std::string::npos) << st.error().message;
  EXPECT_EQ(test::https_get(server->port(), "/hello", {.trust = next.cert}).status, 200) << "the previous pair stays";
  auto bad = Server::create({.bind_address = "127.0.0.1", .port = 0, .tls_cert_file = cert.cert, .tls_key_file = cert.key}, test_router());
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("is not a PEM private key"), std::string::npos) << bad.error().message;
}

}  // namespace
}  // namespace livemap::hub::http
