// Publishes the hub's live state to an MQTT broker (libmosquitto): every topic is a retained
// message, so a client that subscribes later gets the current state at once. Each period the
// publisher asks its source for the current topics and publishes those whose payload changed;
// after every (re)connect it publishes all of them, since a restarted broker may have lost
// its retained messages. While the broker is away nothing is queued (the next connect brings
// the state of that moment), reconnects back off exponentially, and nothing here waits on the
// broker: libmosquitto's network thread does the I/O, the hub's ingest never sees it.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/core/result.hpp"

struct mosquitto;

namespace livemap::hub::mqtt {

// One retained topic: `topic` relative to the prefix ("segments/north-1").
struct Message {
  std::string topic;
  std::string payload;
};

struct Stats {
  bool connected = false;
  uint64_t connects = 0;      // successful connects (the first one included)
  uint64_t disconnects = 0;   // connections lost or refused
  uint64_t published = 0;     // messages handed to the broker connection
  uint64_t acknowledged = 0;  // QoS 1/2 messages the broker confirmed (QoS 0: sent)
  uint64_t deferred = 0;      // updates held back because max_queued messages were unconfirmed
  uint64_t full_publishes = 0;  // times every topic was published (after each connect)
};

// A topic level from a free-form id: '/', '+', '#', '%' and control characters are
// percent-encoded (so an id can never add a level or a wildcard); empty becomes "%00".
std::string topic_level(const std::string& id);

class Publisher {
 public:
  using Source = std::function<std::vector<Message>()>;
  // `prefix`: the first levels of every topic (mqtt.topic_prefix, resolved). Connects in the
  // background: a broker that is not there yet is retried with back-off.
  static Result<std::unique_ptr<Publisher>> create(const config::MqttConfig& config, std::string prefix, std::string client_id,
                                                   Source source);
  ~Publisher();
  Publisher(const Publisher&) = delete;
  Publisher& operator=(const Publisher&) = delete;

  Status start();
  // Publishes the status topic as offline, disconnects and joins the threads.
  void stop();
  // Runs the next update now rather than at the end of the period.
  void poke();
  Stats stats() const;
  const std::string& prefix() const { return prefix_; }

 private:
  Publisher(const config::MqttConfig& config, std::string prefix, Source source);
  void loop();
  bool first_connect();  // false: stopped before a connection was started
  void update();
  bool publish(const std::string& topic, const std::string& payload);
  static void on_connect(struct mosquitto*, void* self, int rc);
  static void on_disconnect(struct mosquitto*, void* self, int rc);
  static void on_publish(struct mosquitto*, void* self, int mid);
  struct Pending;

  config::MqttConfig config_;
  std::string prefix_;
  Source source_;
  log::Logger log_;
  struct mosquitto* mosq_ = nullptr;

  std::atomic<bool> connected_{false};
  std::atomic<bool> resync_{true};  // set by each connect: publish every topic
  std::atomic<uint64_t> connects_{0}, disconnects_{0}, published_{0}, acknowledged_{0}, deferred_{0}, full_publishes_{0};
  std::atomic<int> last_disconnect_rc_{0};

  std::unique_ptr<Pending> pending_;          // message ids the broker has not confirmed
  std::map<std::string, std::string> sent_;  // topic → payload last published (loop thread only)
  std::mutex mu_;
  std::condition_variable wake_;
  bool stopping_ = false, poked_ = false, started_ = false;
  bool loop_running_ = false;  // libmosquitto's network thread (set by the loop thread before stop joins it)
  std::thread thread_;
};

}  // namespace livemap::hub::mqtt
