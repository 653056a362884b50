#include "tests/support/mqtt.hpp"

#include <csignal>
#include <mutex>

#include <mosquitto.h>

namespace livemap::test {

namespace {
std::once_flag lib_once;
}

MqttBroker::MqttBroker(const TempDir& dir, const std::string& extra) : dir_(dir), port_(free_port()) {
  write_file(dir_ / "mosquitto.conf", "listener " + std::to_string(port_) + " 127.0.0.1\nallow_anonymous true\npersistence false\n" +
                                          "log_dest stdout\nlog_type all\n" + extra);
}

MqttBroker::~MqttBroker() { stop(); }

bool MqttBroker::start() {
  process_.reset();
  process_.emplace("/usr/sbin/mosquitto", std::vector<std::string>{"-c", (dir_ / "mosquitto.conf").string()},
                   dir_ / ("mosquitto-" + std::to_string(++runs_) + ".log"));
  return eventually([&] {
    if (!process_->running()) return false;
    MqttSubscriber probe(port_, "probe/none");
    return eventually([&] { return probe.connected(); }, std::chrono::milliseconds(500));
  }, std::chrono::seconds(5));
}

void MqttBroker::stop() {
  if (!process_) return;
  process_->signal(SIGCONT);
  process_->signal(SIGTERM);
  process_->wait(std::chrono::seconds(5));
  process_.reset();
}

void MqttBroker::pause() {
  if (process_) process_->signal(SIGSTOP);
}

void MqttBroker::resume() {
  if (process_) process_->signal(SIGCONT);
}

std::string MqttBroker::log() const {
  std::string out;
  for (int i = 1; i <= runs_; ++i) out += read_file(dir_ / ("mosquitto-" + std::to_string(i) + ".log"));
  return out;
}

MqttSubscriber::MqttSubscriber(uint16_t port, const std::string& filter) : filter_(filter) {
  std::call_once(lib_once, [] { mosquitto_lib_init(); });
  mosq_ = mosquitto_new(nullptr, true, this);
  mosquitto_connect_callback_set(mosq_, &MqttSubscriber::on_connect);
  mosquitto_message_callback_set(mosq_, &MqttSubscriber::on_message);
  mosquitto_connect_async(mosq_, "127.0.0.1", port, 30);
  mosquitto_loop_start(mosq_);
}

MqttSubscriber::~MqttSubscriber() {
  mosquitto_disconnect(mosq_);
  mosquitto_loop_stop(mosq_, true);
  mosquitto_destroy(mosq_);
}

void MqttSubscriber::on_connect(struct mosquitto* m, void* self, int rc) {
  auto* s = static_cast<MqttSubscriber*>(self);
  if (rc != 0) return;
  mosquitto_subscribe(m, nullptr, s->filter_.c_str(), 1);
  std::lock_guard lock(s->mu_);
  s->connected_ = true;
}

void MqttSubscriber::on_message(struct mosquitto*, void* self, const ::mosquitto_message* m) {
  auto* s = static_cast<MqttSubscriber*>(self);
  std::lock_guard lock(s->mu_);
  auto& r = s->received_[m->topic];
  r.payload.assign(static_cast<const char*>(m->payload), static_cast<std::size_t>(m->payloadlen));
  r.retained = m->retain;
  r.at = std::chrono::steady_clock::now();
  ++r.count;
}

bool MqttSubscriber::connected() const {
  std::lock_guard lock(mu_);
  return connected_;
}

std::map<std::string, MqttReceived> MqttSubscriber::received() const {
  std::lock_guard lock(mu_);
  return received_;
}

std::optional<MqttReceived> MqttSubscriber::get(const std::string& topic) const {
  std::lock_guard lock(mu_);
  auto it = received_.find(topic);
  if (it == received_.end()) return std::nullopt;
  return it->second;
}

}  // namespace livemap::test
