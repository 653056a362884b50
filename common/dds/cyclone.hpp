// Thin RAII over Cyclone DDS's C API, used only inside common/dds (and its tests).
// All dds_return_t codes become Status here, in one place.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <dds/dds.h>

#include "common/core/result.hpp"

namespace livemap::dds {

// The one translation of Cyclone return codes.
Status check(dds_return_t rc, const std::string& what);
Result<dds_entity_t> check_entity(dds_entity_t e, const std::string& what);

// An owned entity handle; deleting it deletes its children.
class Entity {
 public:
  Entity() = default;
  explicit Entity(dds_entity_t e) : e_(e) {}
  ~Entity() { reset(); }
  Entity(Entity&& o) noexcept : e_(o.e_) { o.e_ = 0; }
  Entity& operator=(Entity&& o) noexcept {
    if (this != &o) {
      reset();
      e_ = o.e_;
      o.e_ = 0;
    }
    return *this;
  }
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;
  dds_entity_t get() const { return e_; }
  void reset();

 private:
  dds_entity_t e_ = 0;
};

// How a topic behaves (ARCHITECTURE.md, Records).
enum class TopicQos {
  kLive,   // best effort, keep last 1: live view
  kState,  // reliable, transient-local, keep last 1, no autodispose: heartbeats, acks
  kEvent,  // reliable, keep all within resource limits, volatile: outbox-backed records
};

struct QosDeleter {
  void operator()(dds_qos_t* q) const { dds_delete_qos(q); }
};
using QosPtr = std::unique_ptr<dds_qos_t, QosDeleter>;
QosPtr make_qos(TopicQos kind);

// DDS Security properties for one participant (see link.hpp's SecurityFiles); the plugin
// libraries are found next to the loaded libddsc (Debian: <libdir>/libddsc0debian/).
struct SecurityProperties {
  std::string identity_ca, identity_certificate, private_key, permissions_ca, governance, permissions, crl;  // paths
};
// Where Cyclone's security plugins are on this machine (empty: not found).
std::filesystem::path security_plugin_dir();

// A participant on a domain configured from a Cyclone XML file (or CYCLONEDDS_URI when the
// path is empty). Several participants in one process may share a domain id. With
// `security`, the participant authenticates with that identity and enforces the site's
// governance and its permissions.
class Participant {
 public:
  static Result<std::unique_ptr<Participant>> create(int domain_id, const std::filesystem::path& config_xml,
                                                     const SecurityProperties* security = nullptr);
  ~Participant();
  dds_entity_t get() const { return participant_.get(); }
  int domain_id() const { return domain_id_; }

 private:
  Participant() = default;
  int domain_id_ = 0;
  Entity participant_;
};

// A thread that waits on readers' data and calls their handlers. Handlers run on this
// thread only. Attach readers before start().
class ReaderLoop {
 public:
  explicit ReaderLoop(dds_entity_t participant) : participant_(participant) {}
  ~ReaderLoop() { stop(); }
  Status attach(dds_entity_t reader, std::function<void()> on_data);
  Status start();
  void stop();

 private:
  void run();
  dds_entity_t participant_;
  Entity waitset_;
  Entity guard_;
  std::vector<Entity> conditions_;
  std::vector<std::function<void()>> handlers_;
  std::thread thread_;
  bool running_ = false;
};

}  // namespace livemap::dds
