// A real MQTT broker for tests (Debian's mosquitto on a free loopback port, no persistence:
// a restart forgets every retained message) and a subscriber that keeps what it received.
#pragma once

#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "tests/support/support.hpp"

struct mosquitto;
struct mosquitto_message;

namespace livemap::test {

class MqttBroker {
 public:
  // `extra` lines go into mosquitto.conf (a password_file, say).
  explicit MqttBroker(const TempDir& dir, const std::string& extra = "");
  ~MqttBroker();
  uint16_t port() const { return port_; }
  // Starts (or starts again) and waits until it accepts connections.
  bool start();
  void stop();           // SIGTERM, waits
  void pause();          // SIGSTOP: connections stay open, nothing is answered
  void resume();         // SIGCONT
  std::string log() const;

 private:
  const TempDir& dir_;
  uint16_t port_;
  std::optional<Process> process_;
  int runs_ = 0;
};

struct MqttReceived {
  std::string payload;
  bool retained = false;
  std::chrono::steady_clock::time_point at;
  int count = 0;  // messages on this topic so far
};

class MqttSubscriber {
 public:
  // Connects to 127.0.0.1:port and subscribes to `filter` (QoS 1).
  MqttSubscriber(uint16_t port, const std::string& filter);
  ~MqttSubscriber();
  bool connected() const;
  std::map<std::string, MqttReceived> received() const;
  std::optional<MqttReceived> get(const std::string& topic) const;

 private:
  static void on_connect(struct mosquitto*, void* self, int rc);
  static void on_message(struct mosquitto*, void* self, const ::mosquitto_message* m);
  struct mosquitto* mosq_ = nullptr;
  std::string filter_;
  mutable std::mutex mu_;
  bool connected_ = false;
  std::map<std::string, MqttReceived> received_;
};

}  // namespace livemap::test
