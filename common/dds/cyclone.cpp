#include "common/dds/cyclone.hpp"

#include <dlfcn.h>

#include <fstream>
#include <map>
#include <sstream>

namespace livemap::dds {

Status check(dds_return_t rc, const std::string& what) {
  if (rc >= 0) return ok();
  ErrorCode code = ErrorCode::kIo;
  switch (rc) {
    case DDS_RETCODE_BAD_PARAMETER:
    case DDS_RETCODE_INCONSISTENT_POLICY:
    case DDS_RETCODE_IMMUTABLE_POLICY:
      code = ErrorCode::kInvalidArgument;
      break;
    case DDS_RETCODE_TIMEOUT:
    case DDS_RETCODE_OUT_OF_RESOURCES:
    case DDS_RETCODE_NOT_ENABLED:
    case DDS_RETCODE_TRY_AGAIN:
      code = ErrorCode::kUnavailable;
      break;
    case DDS_RETCODE_PRECONDITION_NOT_MET:
    case DDS_RETCODE_ILLEGAL_OPERATION:
    case DDS_RETCODE_ALREADY_DELETED:
      code = ErrorCode::kInternal;
      break;
    default:
      break;
  }
  return make_error(code, what + ": " + dds_strretcode(rc));
}

Result<dds_entity_t> check_entity(dds_entity_t e, const std::string& what) {
  if (e < 0) return check(e, what).error();
  return e;
}

void Entity::reset() {
  if (e_ > 0) dds_delete(e_);
  e_ = 0;
}

QosPtr make_qos(TopicQos kind) {
  QosPtr q(dds_create_qos());
  switch (kind) {
    case TopicQos::kLive:
      dds_qset_reliability(q.get(), DDS_RELIABILITY_BEST_EFFORT, 0);
      dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 1);
      dds_qset_durability(q.get(), DDS_DURABILITY_VOLATILE);
      break;
    case TopicQos::kState:
      dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
      dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 1);
      dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
      dds_qset_writer_data_lifecycle(q.get(), false);
      dds_qset_liveliness(q.get(), DDS_LIVELINESS_AUTOMATIC, DDS_SECS(5));
      break;
    case TopicQos::kEvent:
      // A full writer blocks at most 100 ms; the record then stays in the edge outbox and is
      // sent again, so nothing is lost by the bound.
      dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
      dds_qset_history(q.get(), DDS_HISTORY_KEEP_ALL, 0);
      dds_qset_resource_limits(q.get(), 50'000, DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
      dds_qset_durability(q.get(), DDS_DURABILITY_VOLATILE);
      break;
  }
  return q;
}

namespace {

// Domains are process-wide in Cyclone: the first participant on a domain id creates it with
// the given config, the last one deletes it.
struct DomainRegistry {
  std::mutex mu;
  struct Slot {
    dds_entity_t handle = 0;
    int users = 0;
  };
  std::map<int, Slot> domains;
};

DomainRegistry& domains() {
  static DomainRegistry r;
  return r;
}

}  // namespace

std::filesystem::path security_plugin_dir() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<void*>(&dds_create_participant), &info) == 0 || !info.dli_fname) return {};
  const std::filesystem::path libdir = std::filesystem::path(info.dli_fname).parent_path();
  for (const auto& candidate : {libdir / "libddsc0debian", libdir}) {
    if (std::filesystem::exists(candidate / "libdds_security_auth.so")) return candidate;
  }
  return {};
}

namespace {

Result<QosPtr> security_qos(const SecurityProperties& s) {
  const std::filesystem::path dir = security_plugin_dir();
  if (dir.empty()) {
    return make_error(ErrorCode::kNotFound, "DDS Security is configured but Cyclone's plugins (libdds_security_auth.so) are not installed");
  }
  const std::pair<const char*, const std::string*> files[] = {
      {"dds.sec.auth.identity_ca", &s.identity_ca},     {"dds.sec.auth.identity_certificate", &s.identity_certificate},
      {"dds.sec.auth.private_key", &s.private_key},     {"dds.sec.access.permissions_ca", &s.permissions_ca},
      {"dds.sec.access.governance", &s.governance},     {"dds.sec.access.permissions", &s.permissions}};
  QosPtr q(dds_create_qos());
  for (const auto& [name, path] : files) {
    if (path->empty()) return make_error(ErrorCode::kInvalidArgument, std::string("DDS Security: no file for ") + name);
    if (!std::filesystem::exists(*path)) return make_error(ErrorCode::kNotFound, std::string("DDS Security: ") + name + " " + *path + " does not exist");
    dds_qset_prop(q.get(), name, ("file:" + *path).c_str());
  }
  if (!s.crl.empty()) {
    if (!std::filesystem::exists(s.crl)) return make_error(ErrorCode::kNotFound, "DDS Security: revocation list " + s.crl + " does not exist");
    dds_qset_prop(q.get(), "org.eclipse.cyclonedds.sec.auth.crl", ("file:" + s.crl).c_str());
  }
  const std::pair<const char*, const char*> plugins[] = {
      {"auth", "authentication"}, {"access", "access_control"}, {"crypto", "crypto"}};
  const char* libs[] = {"libdds_security_auth.so", "libdds_security_ac.so", "libdds_security_crypto.so"};
  for (std::size_t i = 0; i < 3; ++i) {
    const std::string base = std::string("dds.sec.") + plugins[i].first + ".library.";
    dds_qset_prop(q.get(), (base + "path").c_str(), (dir / libs[i]).c_str());
    dds_qset_prop(q.get(), (base + "init").c_str(), (std::string("init_") + plugins[i].second).c_str());
    dds_qset_prop(q.get(), (base + "finalize").c_str(), (std::string("finalize_") + plugins[i].second).c_str());
  }
  return q;
}

}  // namespace

Result<std::unique_ptr<Participant>> Participant::create(int domain_id, const std::filesystem::path& config_xml,
                                                         const SecurityProperties* security) {
  QosPtr qos;
  if (security) {
    auto q = security_qos(*security);
    if (!q) return std::move(q).error();
    qos = std::move(*q);
  }
  std::string config;
  if (!config_xml.empty()) {
    std::ifstream in(config_xml);
    if (!in) return make_error(ErrorCode::kNotFound, "cannot read DDS config " + config_xml.string());
    std::stringstream ss;
    ss << in.rdbuf();
    config = ss.str();
  }
  auto& reg = domains();
  std::unique_ptr<Participant> p(new Participant());
  p->domain_id_ = domain_id;
  {
    std::lock_guard lock(reg.mu);
    auto& slot = reg.domains[domain_id];
    if (slot.users == 0 && !config.empty()) {
      const dds_entity_t d = dds_create_domain(static_cast<dds_domainid_t>(domain_id), config.c_str());
      if (d < 0) {
        reg.domains.erase(domain_id);
        return check(d, "creating DDS domain " + std::to_string(domain_id) + " from " + config_xml.string()).error();
      }
      slot.handle = d;
    }
    ++slot.users;
  }
  const dds_entity_t e = dds_create_participant(static_cast<dds_domainid_t>(domain_id), qos.get(), nullptr);
  if (e < 0) {
    p.reset();
    // The security plugins say why (a certificate not from the CA, expired, a document whose
    // signature fails) only in Cyclone's log; name the files to check.
    return check(e, std::string("creating DDS participant on domain ") + std::to_string(domain_id) +
                        (security ? " with identity " + security->identity_certificate + " (its CA " + security->identity_ca +
                                        ", permissions " + security->permissions + ", governance " + security->governance +
                                        "; Cyclone's log, Tracing/Category security, names the failing check)"
                                  : std::string()))
        .error();
  }
  p->participant_ = Entity(e);
  return p;
}

Participant::~Participant() {
  participant_.reset();
  auto& reg = domains();
  std::lock_guard lock(reg.mu);
  auto it = reg.domains.find(domain_id_);
  if (it == reg.domains.end()) return;
  if (--it->second.users == 0) {
    if (it->second.handle > 0) dds_delete(it->second.handle);
    reg.domains.erase(it);
  }
}

Status ReaderLoop::attach(dds_entity_t reader, std::function<void()> on_data) {
  if (running_) return make_error(ErrorCode::kInternal, "ReaderLoop::attach after start");
  if (waitset_.get() == 0) {
    auto ws = check_entity(dds_create_waitset(participant_), "creating waitset");
    if (!ws) return std::move(ws).error();
    waitset_ = Entity(*ws);
    auto gc = check_entity(dds_create_guardcondition(participant_), "creating guard condition");
    if (!gc) return std::move(gc).error();
    guard_ = Entity(*gc);
    if (auto st = check(dds_waitset_attach(waitset_.get(), guard_.get(), -1), "attaching guard"); !st) return st;
  }
  auto rc = check_entity(dds_create_readcondition(reader, DDS_ANY_STATE), "creating read condition");
  if (!rc) return std::move(rc).error();
  const auto index = static_cast<dds_attach_t>(handlers_.size());
  if (auto st = check(dds_waitset_attach(waitset_.get(), *rc, index), "attaching reader"); !st) return st;
  conditions_.emplace_back(*rc);
  handlers_.push_back(std::move(on_data));
  return ok();
}

Status ReaderLoop::start() {
  if (waitset_.get() == 0) return make_error(ErrorCode::kInternal, "ReaderLoop::start with no readers");
  dds_set_guardcondition(guard_.get(), false);
  running_ = true;
  thread_ = std::thread([this] { run(); });
  return ok();
}

void ReaderLoop::stop() {
  if (!running_) return;
  running_ = false;
  dds_set_guardcondition(guard_.get(), true);
  if (thread_.joinable()) thread_.join();
}

void ReaderLoop::run() {
  std::vector<dds_attach_t> triggered(handlers_.size() + 1);
  for (;;) {
    const dds_return_t n = dds_waitset_wait(waitset_.get(), triggered.data(), triggered.size(), DDS_SECS(1));
    bool guard_fired = false;
    for (dds_return_t i = 0; i < n; ++i) {
      const dds_attach_t a = triggered[static_cast<std::size_t>(i)];
      if (a < 0) {
        guard_fired = true;
      } else {
        handlers_[static_cast<std::size_t>(a)]();
      }
    }
    bool triggered_guard = false;
    dds_read_guardcondition(guard_.get(), &triggered_guard);
    if (guard_fired || triggered_guard) return;
  }
}

}  // namespace livemap::dds
