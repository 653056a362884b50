// The MQTT publisher against a real broker (Debian's mosquitto): retained topics, only changes
// between full publishes, a broker that comes late, one that restarts and forgets its retained
// messages, one that stops answering, and the status topic on a clean stop.
#include <gtest/gtest.h>

#include "hub/mqtt/mqtt_publisher.hpp"
#include "hub/mqtt/topics.hpp"
#include "tests/support/mqtt.hpp"

namespace livemap::hub::mqtt {
namespace {

using namespace std::chrono_literals;

TEST(MqttTopics, IdsBecomeOneLevelWithoutWildcards) {
  EXPECT_EQ(topic_level("north-1"), "north-1");
  EXPECT_EQ(topic_level("a/b"), "a%2Fb");
  EXPECT_EQ(topic_level("+#"), "%2B%23");
  EXPECT_EQ(topic_level("50%"), "50%25");
  EXPECT_EQ(topic_level(std::string("x\ny")), "x%0Ay");
  EXPECT_EQ(topic_level(""), "%00");
  EXPECT_EQ(site_slug("PETS 2009 S2 (Reading, Whiteknights)"), "pets-2009-s2-reading-whiteknights");
  EXPECT_EQ(site_slug("  Αθήνα  "), "");
  config::HubConfig c;
  c.id = "hub-7";
  c.site.name = "Athens – centre";
  EXPECT_EQ(topic_prefix(c), "livemap/athens-centre");
  c.site.name = "";
  EXPECT_EQ(topic_prefix(c), "livemap/hub-7");
  c.mqtt.topic_prefix = "city/traffic";
  EXPECT_EQ(topic_prefix(c), "city/traffic");
  EXPECT_EQ(client_id(c), "livemap-hub-7");
}

// The topics a test changes by hand.
class Topics {
 public:
  void set(const std::string& topic, const std::string& payload) {
    std::lock_guard lock(mu_);
    topics_[topic] = payload;
  }
  std::vector<Message> messages() {
    std::lock_guard lock(mu_);
    std::vector<Message> out;
    for (const auto& [t, p] : topics_) out.push_back({t, p});
    return out;
  }

 private:
  std::mutex mu_;
  std::map<std::string, std::string> topics_;
};

class MqttPublisherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    topics.set("segments/a", "{\"flow_vph\":10}");
    topics.set("segments/b", "{\"flow_vph\":20}");
    topics.set("traffic", "{\"t\":1}");
    config.host = "127.0.0.1";
    config.port = broker.port();
    config.period_s = 0.2;
    config.reconnect_max_s = 1;
  }
  std::unique_ptr<Publisher> make() {
    auto p = Publisher::create(config, "livemap/test", "livemap-test", [this] { return topics.messages(); });
    EXPECT_TRUE(p) << p.error().message;
    return p ? std::move(*p) : nullptr;
  }
  // Every topic of `topics` and the status, as a subscriber connecting now receives them.
  bool current(const test::MqttSubscriber& sub) {
    for (const auto& m : topics.messages()) {
      auto r = sub.get("livemap/test/" + m.topic);
      if (!r || r->payload != m.payload) return false;
    }
    auto s = sub.get("livemap/test/status");
    return s && s->payload == "{\"online\":true}";
  }

  test::TempDir dir;
  test::MqttBroker broker{dir};
  Topics topics;
  config::MqttConfig config;
};

TEST_F(MqttPublisherTest, PublishesEveryTopicRetainedThenOnlyWhatChanged) {
  ASSERT_TRUE(broker.start()) << broker.log();
  auto pub = make();
  ASSERT_TRUE(pub->start());
  ASSERT_TRUE(test::eventually([&] { return pub->stats().acknowledged >= 4; }, 5s)) << broker.log();
  // A subscriber that comes afterwards gets the state at once: the messages are retained.
  test::MqttSubscriber late(broker.port(), "livemap/test/#");
  ASSERT_TRUE(test::eventually([&] { return current(late); }, 5s));
  EXPECT_TRUE(late.get("livemap/test/segments/a")->retained);

  // Unchanged payloads are not sent again, period after period.
  std::this_thread::sleep_for(1s);
  EXPECT_EQ(pub->stats().published, 4u);
  topics.set("segments/b", "{\"flow_vph\":25}");
  ASSERT_TRUE(test::eventually([&] { return late.get("livemap/test/segments/b")->payload == "{\"flow_vph\":25}"; }, 5s));
  EXPECT_EQ(pub->stats().published, 5u);
  EXPECT_EQ(late.get("livemap/test/segments/a")->count, 1);
  EXPECT_EQ(pub->stats().full_publishes, 1u);

  // A clean stop leaves "offline" as the retained status.
  pub->stop();
  test::MqttSubscriber after(broker.port(), "livemap/test/status");
  ASSERT_TRUE(test::eventually([&] {
    auto s = after.get("livemap/test/status");
    return s && s->payload == "{\"online\":false}";
  }, 5s));
}

TEST_F(MqttPublisherTest, ConnectsWhenTheBrokerComesLater) {
  auto pub = make();
  ASSERT_TRUE(pub->start());  // no broker yet: not an error
  std::this_thread::sleep_for(1500ms);
  EXPECT_FALSE(pub->stats().connected);
  EXPECT_GE(pub->stats().disconnects, 1u) << "the refused attempts are counted";
  ASSERT_TRUE(broker.start()) << broker.log();
  const auto up = std::chrono::steady_clock::now();
  test::MqttSubscriber sub(broker.port(), "livemap/test/#");
  ASSERT_TRUE(test::eventually([&] { return current(sub); }, 5s)) << broker.log();
  // The back-off is capped at reconnect_max_s (1 s here).
  EXPECT_LT(std::chrono::steady_clock::now() - up, 2500ms);
}

TEST_F(MqttPublisherTest, RepublishesEverythingAfterTheBrokerRestartsWithoutItsRetainedMessages) {
  ASSERT_TRUE(broker.start()) << broker.log();
  auto pub = make();
  ASSERT_TRUE(pub->start());
  {
    test::MqttSubscriber sub(broker.port(), "livemap/test/#");
    ASSERT_TRUE(test::eventually([&] { return current(sub); }, 5s));
  }
  broker.stop();
  ASSERT_TRUE(test::eventually([&] { return !pub->stats().connected; }, 5s));
  topics.set("segments/a", "{\"flow_vph\":11}");  // changed while the broker was away
  std::this_thread::sleep_for(1s);
  ASSERT_TRUE(broker.start()) << broker.log();  // persistence off: it remembers nothing
  const auto up = std::chrono::steady_clock::now();
  test::MqttSubscriber sub(broker.port(), "livemap/test/#");
  ASSERT_TRUE(test::eventually([&] { return current(sub); }, 5s)) << broker.log();
  EXPECT_LT(std::chrono::steady_clock::now() - up, 2500ms) << "within reconnect_max_s + period_s of the broker's return";
  EXPECT_EQ(pub->stats().full_publishes, 2u);
  EXPECT_EQ(pub->stats().connects, 2u);
}

TEST_F(MqttPublisherTest, ABrokerThatStopsAnsweringBoundsWhatIsQueuedAndThenCatchesUp) {
  config.max_queued = 100;
  for (int i = 0; i < 300; ++i) topics.set("segments/s" + std::to_string(i), "0");
  ASSERT_TRUE(broker.start()) << broker.log();
  auto pub = make();
  ASSERT_TRUE(pub->start());
  ASSERT_TRUE(test::eventually([&] { return pub->stats().acknowledged >= 301; }, 5s));
  broker.pause();  // the connection stays open; nothing is confirmed
  for (int round = 1; round <= 5; ++round) {
    for (int i = 0; i < 300; ++i) topics.set("segments/s" + std::to_string(i), std::to_string(round));
    std::this_thread::sleep_for(300ms);
  }
  const Stats paused = pub->stats();
  EXPECT_LE(paused.published - paused.acknowledged, 100u) << "at most max_queued messages wait for the broker";
  EXPECT_GT(paused.deferred, 0u);
  broker.resume();
  test::MqttSubscriber sub(broker.port(), "livemap/test/#");
  ASSERT_TRUE(test::eventually([&] { return current(sub); }, 10s)) << "the latest state reaches the broker once it answers";
  EXPECT_EQ(sub.get("livemap/test/segments/s299")->payload, "5");
}

}  // namespace
}  // namespace livemap::hub::mqtt
