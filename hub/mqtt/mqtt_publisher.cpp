#include "hub/mqtt/mqtt_publisher.hpp"

#include <cstring>
#include <fstream>
#include <set>

#include <fmt/format.h>
#include <mosquitto.h>

namespace livemap::hub::mqtt {

namespace {

constexpr const char* kOnline = "{\"online\":true}";
constexpr const char* kOffline = "{\"online\":false}";

std::once_flag lib_once;

Result<std::string> read_password(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) return make_error(ErrorCode::kNotFound, "mqtt.password_file " + file.string() + " cannot be read");
  std::string line;
  std::getline(in, line);
  while (!line.empty() && (line.back() == '\r' || line.back() == '\n' || line.back() == ' ')) line.pop_back();
  if (line.empty()) return make_error(ErrorCode::kInvalidArgument, "mqtt.password_file " + file.string() + " is empty");
  return line;
}

Error mosq_error(const std::string& what, int rc) {
  return make_error(ErrorCode::kInvalidArgument, what + ": " + mosquitto_strerror(rc));
}

}  // namespace

std::string topic_level(const std::string& id) {
  if (id.empty()) return "%00";
  std::string out;
  out.reserve(id.size());
  for (const unsigned char c : id) {
    if (c == '/' || c == '+' || c == '#' || c == '%' || c < 0x20 || c == 0x7f) {
      out += fmt::format("%{:02X}", c);
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}

// Message ids the broker has not confirmed yet, kept apart from libmosquitto's own locks: an
// acknowledgement can arrive before mosquitto_publish has returned its id.
struct Publisher::Pending {
  std::mutex mu;
  std::set<int> waiting, early;
  void sent(int mid) {
    std::lock_guard lock(mu);
    if (!early.erase(mid)) waiting.insert(mid);
  }
  void confirmed(int mid) {
    std::lock_guard lock(mu);
    if (!waiting.erase(mid)) {
      if (early.size() > 4096) early.clear();  // acks of an earlier connection's messages
      early.insert(mid);
    }
  }
  std::size_t size() {
    std::lock_guard lock(mu);
    return waiting.size();
  }
  void clear() {
    std::lock_guard lock(mu);
    waiting.clear();
    early.clear();
  }
};

Publisher::Publisher(const config::MqttConfig& config, std::string prefix, Source source)
    : config_(config), prefix_(std::move(prefix)), source_(std::move(source)), log_(log::component("hub.mqtt")),
      pending_(std::make_unique<Pending>()) {}

Result<std::unique_ptr<Publisher>> Publisher::create(const config::MqttConfig& config, std::string prefix, std::string client_id,
                                                     Source source) {
  if (config.host.empty()) return make_error(ErrorCode::kInvalidArgument, "mqtt.host is empty: MQTT is off");
  std::call_once(lib_once, [] { mosquitto_lib_init(); });
  std::unique_ptr<Publisher> p(new Publisher(config, std::move(prefix), std::move(source)));
  p->mosq_ = mosquitto_new(client_id.c_str(), true, p.get());
  if (!p->mosq_) return make_error(ErrorCode::kInternal, "mqtt: libmosquitto could not create a client");
  mosquitto_int_option(p->mosq_, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
  if (!config.username.empty()) {
    std::string password;
    if (!config.password_file.empty()) {
      auto pw = read_password(config.password_file);
      if (!pw) return std::move(pw).error();
      password = std::move(*pw);
    }
    if (int rc = mosquitto_username_pw_set(p->mosq_, config.username.c_str(), password.empty() ? nullptr : password.c_str());
        rc != MOSQ_ERR_SUCCESS) {
      return mosq_error("mqtt.username", rc);
    }
  }
  if (!config.tls_ca_file.empty()) {
    if (int rc = mosquitto_tls_set(p->mosq_, config.tls_ca_file.c_str(), nullptr, nullptr, nullptr, nullptr); rc != MOSQ_ERR_SUCCESS) {
      return mosq_error("mqtt.tls_ca_file " + config.tls_ca_file.string(), rc);
    }
    if (int rc = mosquitto_tls_opts_set(p->mosq_, 1, nullptr, nullptr); rc != MOSQ_ERR_SUCCESS) return mosq_error("mqtt TLS options", rc);
  }
  // The broker tells subscribers the hub is gone when its connection drops without a goodbye.
  const std::string status = p->prefix_ + "/status";
  if (int rc = mosquitto_will_set(p->mosq_, status.c_str(), static_cast<int>(std::strlen(kOffline)), kOffline, config.qos, true);
      rc != MOSQ_ERR_SUCCESS) {
    return mosq_error("mqtt will on " + status, rc);
  }
  mosquitto_reconnect_delay_set(p->mosq_, 1, static_cast<unsigned>(std::max(1.0, config.reconnect_max_s)), true);
  mosquitto_connect_callback_set(p->mosq_, &Publisher::on_connect);
  mosquitto_disconnect_callback_set(p->mosq_, &Publisher::on_disconnect);
  mosquitto_publish_callback_set(p->mosq_, &Publisher::on_publish);
  return p;
}

Publisher::~Publisher() {
  stop();
  if (mosq_) mosquitto_destroy(mosq_);
}

Status Publisher::start() {
  {
    std::lock_guard lock(mu_);
    stopping_ = false;
    started_ = true;
  }
  thread_ = std::thread([this] { loop(); });
  log_->info("MQTT: publishing {}/# to {}:{} every {} s (QoS {}, retained)", prefix_, config_.host, config_.port, config_.period_s,
             config_.qos);
  return ok();
}

bool Publisher::first_connect() {
  const int keepalive = static_cast<int>(std::max(5.0, config_.keepalive_s));
  // libmosquitto's network thread reconnects a connection it has had; until the first one is
  // made, this thread retries with the same back-off.
  double delay_s = 1;
  for (bool warned = false;;) {
    const int rc = mosquitto_connect_async(mosq_, config_.host.c_str(), config_.port, keepalive);
    if (rc == MOSQ_ERR_SUCCESS) break;
    if (!warned) {
      log_->warn("MQTT broker {}:{} not reached ({}); retrying with back-off up to {} s", config_.host, config_.port,
                 rc == MOSQ_ERR_ERRNO ? std::strerror(errno) : mosquitto_strerror(rc), config_.reconnect_max_s);
      warned = true;
    }
    ++disconnects_;
    std::unique_lock lock(mu_);
    if (wake_.wait_for(lock, std::chrono::duration<double>(delay_s), [this] { return stopping_; })) return false;
    delay_s = std::min(delay_s * 2, std::max(1.0, config_.reconnect_max_s));
  }
  if (int rc = mosquitto_loop_start(mosq_); rc != MOSQ_ERR_SUCCESS) {
    log_->error("MQTT network thread not started: {}", mosquitto_strerror(rc));
    return false;
  }
  loop_running_ = true;
  return true;
}

void Publisher::stop() {
  {
    std::lock_guard lock(mu_);
    if (!started_) return;
    started_ = false;
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (connected_) {
    const std::string status = prefix_ + "/status";
    mosquitto_publish(mosq_, nullptr, status.c_str(), static_cast<int>(std::strlen(kOffline)), kOffline, config_.qos, true);
  }
  if (loop_running_) {
    mosquitto_disconnect(mosq_);
    mosquitto_loop_stop(mosq_, false);
    loop_running_ = false;
  }
}

void Publisher::poke() {
  {
    std::lock_guard lock(mu_);
    poked_ = true;
  }
  wake_.notify_all();
}

Stats Publisher::stats() const {
  return {.connected = connected_.load(),
          .connects = connects_.load(),
          .disconnects = disconnects_.load(),
          .published = published_.load(),
          .acknowledged = acknowledged_.load(),
          .deferred = deferred_.load(),
          .full_publishes = full_publishes_.load()};
}

void Publisher::on_connect(struct mosquitto*, void* self, int rc) {
  auto* p = static_cast<Publisher*>(self);
  if (rc != 0) {
    p->log_->warn("MQTT broker {}:{} refused the connection: {}", p->config_.host, p->config_.port, mosquitto_connack_string(rc));
    return;
  }
  p->pending_->clear();
  p->resync_ = true;
  p->connected_ = true;
  ++p->connects_;
  p->log_->info("MQTT connected to {}:{}; publishing every topic", p->config_.host, p->config_.port);
  p->poke();
}

void Publisher::on_disconnect(struct mosquitto*, void* self, int rc) {
  auto* p = static_cast<Publisher*>(self);
  const bool was = p->connected_.exchange(false);
  ++p->disconnects_;
  if (was && rc != 0) {
    p->log_->warn("MQTT connection to {}:{} lost ({}); reconnecting with back-off up to {} s", p->config_.host, p->config_.port,
                  mosquitto_strerror(rc), p->config_.reconnect_max_s);
  }
}

void Publisher::on_publish(struct mosquitto*, void* self, int mid) {
  auto* p = static_cast<Publisher*>(self);
  ++p->acknowledged_;
  p->pending_->confirmed(mid);
}

bool Publisher::publish(const std::string& topic, const std::string& payload) {
  int mid = 0;
  const int rc = mosquitto_publish(mosq_, &mid, topic.c_str(), static_cast<int>(payload.size()), payload.data(), config_.qos, true);
  if (rc != MOSQ_ERR_SUCCESS) {
    if (rc != MOSQ_ERR_NO_CONN) log_->warn("MQTT publish on {} failed: {}", topic, mosquitto_strerror(rc));
    return false;
  }
  ++published_;
  pending_->sent(mid);
  return true;
}

void Publisher::update() {
  if (!connected_) return;  // nothing queued while away: the next connect brings the state of that moment
  const bool full = resync_.exchange(false);
  if (full) {
    sent_.clear();
    ++full_publishes_;
    if (!publish(prefix_ + "/status", kOnline)) {
      resync_ = true;
      return;
    }
  }
  for (auto& m : source_()) {
    const std::string topic = prefix_ + "/" + m.topic;
    auto it = sent_.find(topic);
    if (it != sent_.end() && it->second == m.payload) continue;
    if (pending_->size() >= static_cast<std::size_t>(config_.max_queued)) {
      ++deferred_;  // the rest waits for the broker; later states replace what is not sent
      return;
    }
    if (!publish(topic, m.payload)) return;
    sent_[topic] = std::move(m.payload);
  }
}

void Publisher::loop() {
  const auto period = std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::duration<double>(config_.period_s));
  if (!first_connect()) return;
  for (;;) {
    {
      std::unique_lock lock(mu_);
      wake_.wait_for(lock, period, [this] { return stopping_ || poked_; });
      if (stopping_) return;
      poked_ = false;
    }
    update();
  }
}

}  // namespace livemap::hub::mqtt
