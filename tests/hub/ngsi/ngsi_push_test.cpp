// The NGSI-LD push against a stand-in broker (an HTTP server that records each request and
// answers as told): upsert batches with the headers NGSI-LD asks for, a push after each traffic
// update and at most once a period for live changes, a broker that fails and is retried with
// the state of that moment, a 207 whose refused entities are counted, and broker URLs.
#include <gtest/gtest.h>

#include "hub/http/http.hpp"
#include "hub/ngsi/ngsi_push.hpp"
#include "tests/support/support.hpp"

namespace livemap::hub::ngsi {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

TEST(BrokerUrl, HostPortPathAndSchemeOrANamedError) {
  auto u = parse_broker_url("http://orion.example:1026/broker/");
  ASSERT_TRUE(u) << u.error().message;
  EXPECT_FALSE(u->tls);
  EXPECT_EQ(u->host, "orion.example");
  EXPECT_EQ(u->port, 1026);
  EXPECT_EQ(u->base, "/broker");
  u = parse_broker_url("https://scorpio.example");
  ASSERT_TRUE(u);
  EXPECT_TRUE(u->tls);
  EXPECT_EQ(u->port, 443);
  EXPECT_EQ(u->base, "");
  u = parse_broker_url("http://[::1]:9090");
  ASSERT_TRUE(u) << u.error().message;
  EXPECT_EQ(u->host, "::1");
  EXPECT_EQ(u->port, 9090);
  for (const auto& [bad, why] : std::vector<std::pair<std::string, std::string>>{
           {"ftp://x", "not an http"}, {"http://:80", "no host"}, {"http://x:0", "port"}, {"http://x:99999", "port"},
           {"http://user:pw@x", "credentials"}, {"http://[::1", "unclosed"}}) {
    auto r = parse_broker_url(bad);
    ASSERT_FALSE(r) << bad;
    EXPECT_NE(r.error().message.find(why), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find("ngsi_ld.broker_url"), std::string::npos);
  }
}

// A broker stand-in: records every request; answers with the queued statuses, then 204.
class StandIn {
 public:
  StandIn() {
    http::Router router;
    router.add("POST", "/ctx/ngsi-ld/v1/entityOperations/upsert", [this](const http::Request& req) {
      std::lock_guard lock(mu_);
      requests_.push_back(req);
      http::Response r;
      r.status = 204;
      if (!answers_.empty()) {
        std::tie(r.status, r.body) = answers_.front();
        answers_.erase(answers_.begin());
      }
      return r;
    }, {.scope = http::Scope::kOpen});
    auto s = http::Server::create({.port = 0, .threads = 1}, std::move(router));
    EXPECT_TRUE(s);
    server_ = std::move(*s);
    EXPECT_TRUE(server_->start());
  }
  ~StandIn() { server_->stop(); }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(server_->port()) + "/ctx"; }
  void answer(int status, std::string body = "") {
    std::lock_guard lock(mu_);
    answers_.emplace_back(status, std::move(body));
  }
  std::vector<http::Request> requests() {
    std::lock_guard lock(mu_);
    return requests_;
  }

 private:
  std::unique_ptr<http::Server> server_;
  std::mutex mu_;
  std::vector<http::Request> requests_;
  std::vector<std::pair<int, std::string>> answers_;
};

// What the pusher reads: entities, the traffic update and the live version, set by hand.
struct State {
  std::mutex mu;
  int count = 5;
  int round = 0;
  std::atomic<uint64_t> traffic{1}, live{1};
  std::vector<json> entities() {
    std::lock_guard lock(mu);
    std::vector<json> out;
    for (int i = 0; i < count; ++i) {
      out.push_back({{"id", "urn:ngsi-ld:TrafficFlowObserved:s" + std::to_string(i)},
                     {"type", "TrafficFlowObserved"},
                     {"intensity", {{"type", "Property"}, {"value", round * 10 + i}}}});
    }
    return out;
  }
};

class NgsiPushTest : public ::testing::Test {
 protected:
  std::unique_ptr<Pusher> make(double period_s = 60) {
    config::NgsiLdConfig c;
    c.broker_url = broker.url();
    c.tenant = "city";
    c.batch_size = 2;
    c.period_s = period_s;
    c.timeout_s = 2;
    auto p = Pusher::create(c, {.entities = [this] { return state.entities(); },
                                .traffic_version = [this] { return state.traffic.load(); },
                                .live_version = [this] { return state.live.load(); }});
    EXPECT_TRUE(p) << p.error().message;
    return std::move(*p);
  }
  // Entity id → intensity, over every request so far (the last write wins).
  std::map<std::string, int> upserted() {
    std::map<std::string, int> out;
    for (const auto& r : broker.requests()) {
      for (const auto& e : json::parse(r.body)) out[e["id"]] = e["intensity"]["value"];
    }
    return out;
  }
  StandIn broker;
  State state;
};

TEST_F(NgsiPushTest, EveryEntityGoesInUpsertBatchesWithTheContextLinkAndTenant) {
  auto pusher = make();
  pusher->start();
  ASSERT_TRUE(test::eventually([&] { return pusher->stats().pushes == 1; }, 10s));
  const auto requests = broker.requests();
  ASSERT_EQ(requests.size(), 3u) << "5 entities in batches of 2";
  for (const auto& r : requests) {
    EXPECT_EQ(r.method, "POST");
    EXPECT_EQ(r.header("content-type"), "application/json");
    ASSERT_TRUE(r.header("link"));
    EXPECT_NE(r.header("link")->find("rel=\"http://www.w3.org/ns/json-ld#context\""), std::string::npos) << *r.header("link");
    EXPECT_NE(r.header("link")->find("smart-data-models"), std::string::npos);
    EXPECT_EQ(r.header("ngsild-tenant"), "city");
    const json body = json::parse(r.body);
    ASSERT_TRUE(body.is_array());
    EXPECT_LE(body.size(), 2u);
    EXPECT_FALSE(body[0].contains("@context")) << "plain JSON names its context in Link";
  }
  EXPECT_EQ(upserted().size(), 5u);
  EXPECT_EQ(pusher->stats().entities, 5u);

  // Nothing changed: nothing more is sent.
  std::this_thread::sleep_for(2500ms);
  EXPECT_EQ(broker.requests().size(), 3u);
  // A live change alone waits for the period (60 s here); a traffic update goes at once.
  {
    std::lock_guard lock(state.mu);
    state.round = 1;
  }
  ++state.live;
  std::this_thread::sleep_for(2500ms);
  EXPECT_EQ(broker.requests().size(), 3u);
  ++state.traffic;
  ASSERT_TRUE(test::eventually([&] { return pusher->stats().pushes == 2; }, 10s));
  EXPECT_EQ(upserted()["urn:ngsi-ld:TrafficFlowObserved:s4"], 14);
}

TEST_F(NgsiPushTest, ABrokerThatFailsIsRetriedWithTheStateOfThatMoment) {
  broker.answer(503, "{\"type\":\"https://uri.etsi.org/ngsi-ld/errors/InternalError\"}");
  auto pusher = make();
  pusher->start();
  ASSERT_TRUE(test::eventually([&] { return pusher->stats().failures == 1; }, 10s));
  {
    std::lock_guard lock(state.mu);
    state.round = 2;  // changed before the retry
  }
  ASSERT_TRUE(test::eventually([&] { return pusher->stats().pushes == 1; }, 10s));
  const auto got = upserted();
  ASSERT_EQ(got.size(), 5u);
  EXPECT_EQ(got.at("urn:ngsi-ld:TrafficFlowObserved:s0"), 20) << "the retry carries the state of its moment";
}

TEST_F(NgsiPushTest, EntitiesA207RefusesAreCountedAndTheRestGoOn) {
  broker.answer(207, R"({"success": ["urn:ngsi-ld:TrafficFlowObserved:s0"], "errors": [{"entityId": "urn:ngsi-ld:TrafficFlowObserved:s1", "error": {"type": "https://uri.etsi.org/ngsi-ld/errors/BadRequestData"}}]})");
  auto pusher = make();
  pusher->start();
  ASSERT_TRUE(test::eventually([&] { return pusher->stats().pushes == 1; }, 10s));
  EXPECT_EQ(pusher->stats().entity_errors, 1u);
  EXPECT_EQ(pusher->stats().entities, 4u);
  EXPECT_EQ(pusher->stats().failures, 0u);
}

TEST_F(NgsiPushTest, NoBrokerListeningIsAFailureNotAHang) {
  config::NgsiLdConfig c;
  c.broker_url = "http://127.0.0.1:" + std::to_string(test::free_port());
  c.timeout_s = 1;
  auto p = Pusher::create(c, {.entities = [this] { return state.entities(); },
                              .traffic_version = [] { return uint64_t{1}; },
                              .live_version = [] { return uint64_t{1}; }});
  ASSERT_TRUE(p);
  (*p)->start();
  ASSERT_TRUE(test::eventually([&] { return (*p)->stats().failures >= 1; }, 10s));
  const auto t0 = std::chrono::steady_clock::now();
  (*p)->stop();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 3s) << "stop does not wait out the back-off";
}

}  // namespace
}  // namespace livemap::hub::ngsi
