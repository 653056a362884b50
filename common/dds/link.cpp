#include "common/dds/link.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <mutex>
#include <map>
#include <set>
#include <type_traits>
#include <unordered_map>
#include <vector>
#include <cstring>

#include <fmt/format.h>

#include "common/dds/adapters.hpp"
#include "common/dds/cyclone.hpp"
#include "common/dds/detail.hpp"
#include "common/dds/edge_topics.hpp"

namespace livemap::dds {
using namespace detail;

struct EdgeLink::Impl {
  // Live tracks by id with the time of their last sample: a track silent for kRetireAfter is
  // unregistered, so that the hub's reader can let its instance go.
  std::mutex live_mu;
  std::unordered_map<uint64_t, std::chrono::steady_clock::time_point> live_tracks;
  std::chrono::steady_clock::time_point last_sweep{};
  std::string camera_id;
  std::function<void(const HubAck&)> on_ack;
  bool batch = false;
  std::string info_error;  // why there is no CameraInfo writer; empty: there is one
  std::unique_ptr<Participant> participant;
  Entity publisher, subscriber;
  Entity objects, segments, sky, movable, health, info, acks;
  std::unique_ptr<ReaderLoop> loop;
};

EdgeLink::EdgeLink(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
EdgeLink::~EdgeLink() { stop(); }

Result<std::unique_ptr<EdgeLink>> EdgeLink::open(const LinkOptions& options, std::string camera_id,
                                                 std::function<void(const HubAck&)> on_ack) {
  auto impl = std::make_unique<Impl>();
  impl->camera_id = std::move(camera_id);
  impl->on_ack = std::move(on_ack);
  impl->batch = options.write_batch;
  if (options.write_batch) dds_write_set_batch(true);
  auto p = open_participant(options);
  if (!p) return std::move(p).error();
  impl->participant = std::move(*p);
  const dds_entity_t pp = impl->participant->get();
  if (auto st = first_failure({assign(impl->publisher, make_group(pp, true, camera_partition(impl->camera_id))),
                               assign(impl->subscriber, make_group(pp, false, kAckPartition))});
      !st) {
    return std::move(st).error();
  }
  const dds_entity_t pub = impl->publisher.get();
  if (auto st = first_failure({assign(impl->objects, make_writer<livemap_wire_ObjectState>(pp, pub)),
                               assign(impl->segments, make_writer<livemap_wire_SegmentObservation>(pp, pub)),
                               assign(impl->sky, make_writer<livemap_wire_SkyObservation>(pp, pub)),
                               assign(impl->movable, make_writer<livemap_wire_MovableObjectEvent>(pp, pub)),
                               assign(impl->health, make_writer<livemap_wire_EdgeHealth>(pp, pub)),
                               assign(impl->acks, make_reader<livemap_wire_HubAck>(pp, impl->subscriber.get()))});
      !st) {
    return std::move(st).error();
  }
  // CameraInfo came after the first units were provisioned: a unit whose signed permissions
  // predate it cannot create this writer, and runs on without it (publish says why).
  if (auto st = assign(impl->info, make_writer<livemap_wire_CameraInfo>(pp, pub)); !st) impl->info_error = st.error().message;
  impl->loop = std::make_unique<ReaderLoop>(pp);
  Impl* raw = impl.get();
  auto st = impl->loop->attach(impl->acks.get(), [raw] {
    take_all<livemap_wire_HubAck>(raw->acks.get(), [raw](const livemap_wire_HubAck& w) {
      auto ack = from_wire(w);
      if (ack && ack->camera_id == raw->camera_id && raw->on_ack) raw->on_ack(*ack);
    });
  });
  if (!st) return std::move(st).error();
  return std::unique_ptr<EdgeLink>(new EdgeLink(std::move(impl)));
}

Status EdgeLink::start() { return impl_->loop->start(); }
void EdgeLink::stop() {
  if (impl_ && impl_->loop) impl_->loop->stop();
}

Status EdgeLink::publish(const EdgeHealth& r) {
  livemap_wire_EdgeHealth w;
  if (auto st = to_wire(r, w); !st) return st;
  Status st = write(impl_->health.get(), w, kTopicEdgeHealth);
  if (impl_->batch) dds_write_flush(impl_->health.get());
  return st;
}
Status EdgeLink::publish(const ObjectState& r) {
  livemap_wire_ObjectState w;
  if (auto st = to_wire(r, w); !st) return st;
  Status st = write(impl_->objects.get(), w, kTopicObjectState);
  if (impl_->batch) dds_write_flush(impl_->objects.get());
  retire_silent_tracks(r.track_id);
  return st;
}

void EdgeLink::retire_silent_tracks(uint64_t published) {
  constexpr auto kRetireAfter = std::chrono::seconds(10);
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard lock(impl_->live_mu);
  impl_->live_tracks[published] = now;
  if (now - impl_->last_sweep < std::chrono::seconds(1)) return;
  impl_->last_sweep = now;
  for (auto it = impl_->live_tracks.begin(); it != impl_->live_tracks.end();) {
    if (now - it->second < kRetireAfter) {
      ++it;
      continue;
    }
    livemap_wire_ObjectState key{};
    std::memcpy(key.camera_id, impl_->camera_id.data(), std::min(impl_->camera_id.size(), sizeof key.camera_id - 1));
    key.track_id = it->first;
    key.schema_version = kRecordSchemaVersion;
    (void)dds_unregister_instance(impl_->objects.get(), &key);
    it = impl_->live_tracks.erase(it);
  }
}
Status EdgeLink::publish(const SegmentObservation& r) {
  livemap_wire_SegmentObservation w;
  if (auto st = to_wire(r, w); !st) return st;
  return write(impl_->segments.get(), w, kTopicSegmentObservation);
}
Status EdgeLink::publish(const SkyObservation& r) {
  livemap_wire_SkyObservation w;
  WireStorage storage;
  if (auto st = to_wire(r, w, storage); !st) return st;
  return write(impl_->sky.get(), w, kTopicSkyObservation);
}
Status EdgeLink::publish(const MovableObjectEvent& r) {
  livemap_wire_MovableObjectEvent w;
  WireStorage storage;
  if (auto st = to_wire(r, w, storage); !st) return st;
  return write(impl_->movable.get(), w, kTopicMovableObjectEvent);
}

Status EdgeLink::publish(const CameraInfo& r) {
  livemap_wire_CameraInfo w;
  WireStorage storage;
  if (auto st = to_wire(r, w, storage); !st) return st;
  if (!impl_->info_error.empty()) {
    return make_error(ErrorCode::kUnavailable, "no CameraInfo writer (" + impl_->info_error +
                                                   "); permissions issued before CameraInfo existed need a new identity bundle");
  }
  Status st = write(impl_->info.get(), w, kTopicCameraInfo);
  if (impl_->batch) dds_write_flush(impl_->info.get());
  return st;
}

void EdgeLink::flush() {
  if (!impl_->batch) return;
  for (const Entity* e : {&impl_->segments, &impl_->sky, &impl_->movable}) dds_write_flush(e->get());
}

bool EdgeLink::hub_connected() const {
  dds_publication_matched_status_t st{};
  if (dds_get_publication_matched_status(impl_->segments.get(), &st) < 0) return false;
  return st.current_count > 0;
}

struct HubLink::Impl {
  RecordSink* sink = nullptr;
  std::unique_ptr<Participant> participant;
  Entity publisher, subscriber;
  Entity objects, segments, sky, movable, health, info, acks;
  Entity publications;  // DDS's discovered writers (DCPSPublication)
  std::unique_ptr<ReaderLoop> loop;
  WriterPartitions writer_partitions;  // the reader loop's thread only
};

const std::string& detail::WriterPartitions::of(dds_entity_t reader, dds_instance_handle_t writer) {
  auto it = by_writer_.find(writer);
  if (it != by_writer_.end()) return it->second;
  if (by_writer_.size() >= 65'536) by_writer_.clear();  // writers come and go; re-learnt on use
  std::string partition;
  if (dds_builtintopic_endpoint_t* ep = dds_get_matched_publication_data(reader, writer)) {
    uint32_t n = 0;
    char** names = nullptr;
    // A livemap writer is in exactly one partition; one in several is none of livemap's.
    if (ep->qos && dds_qget_partition(ep->qos, &n, &names) && n == 1 && names) partition = names[0];
    for (uint32_t i = 0; names && i < n; ++i) dds_free(names[i]);
    dds_free(names);
    dds_builtintopic_free_endpoint(ep);
  }
  return by_writer_.emplace(writer, std::move(partition)).first->second;
}

HubLink::HubLink(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

std::string camera_partition(const std::string& camera_id) { return "cam/" + camera_id; }

SecurityFiles SecurityFiles::in_dir(const std::filesystem::path& dir) {
  if (dir.empty()) return {};
  SecurityFiles f{.identity_ca = dir / "identity_ca.pem", .identity_certificate = dir / "cert.pem", .private_key = dir / "key.pem",
                  .permissions_ca = dir / "permissions_ca.pem", .governance = dir / "governance.p7s",
                  .permissions = dir / "permissions.p7s"};
  if (std::filesystem::exists(dir / "crl.pem")) f.crl = dir / "crl.pem";
  return f;
}
HubLink::~HubLink() { stop(); }

namespace {

// The camera and seq of a sample that failed conversion, where they can still be read.
template <class W>
SampleOrigin origin_of(const W& w) {
  SampleOrigin o;
  const std::size_t len = strnlen(w.camera_id, sizeof w.camera_id);
  if (len < sizeof w.camera_id) o.camera_id.assign(w.camera_id, len);
  if constexpr (requires { w.seq; }) o.seq = w.seq;
  return o;
}

template <class W>
Status attach_reader(ReaderLoop& loop, HubLink::Impl& impl, dds_entity_t reader, RecordSink& sink) {
  return loop.attach(reader, [reader, &sink, &impl] {
    take_all<W>(reader, [&sink, &impl, reader](const W& w, const dds_sample_info_t& info) {
      // A camera speaks only in its own partition: the id in the sample must be the one the
      // partition names (with security, the partition its identity may publish in).
      const std::string& partition = impl.writer_partitions.of(reader, info.publication_handle);
      const std::size_t len = strnlen(w.camera_id, sizeof w.camera_id);
      if (partition.size() != len + 4 || partition.compare(0, 4, "cam/") != 0 || partition.compare(4, len, w.camera_id, len) != 0) {
        sink.on_impersonation(TopicTraits<W>::name, origin_of(w), partition);
        return;
      }
      auto r = from_wire(w);
      if (r) {
        sink.on_record(*r);
      } else {
        sink.on_malformed(TopicTraits<W>::name, origin_of(w), r.error());
      }
    });
  });
}

}  // namespace

Result<std::unique_ptr<HubLink>> HubLink::open(const LinkOptions& options, RecordSink& sink) {
  auto impl = std::make_unique<Impl>();
  impl->sink = &sink;
  auto p = open_participant(options);
  if (!p) return std::move(p).error();
  impl->participant = std::move(*p);
  const dds_entity_t pp = impl->participant->get();
  if (auto st = first_failure({assign(impl->publisher, make_group(pp, true, kAckPartition)),
                               assign(impl->subscriber, make_group(pp, false, camera_partition("*")))});
      !st) {
    return std::move(st).error();
  }
  const dds_entity_t sub = impl->subscriber.get();
  if (auto st = first_failure({assign(impl->objects, make_reader<livemap_wire_ObjectState>(pp, sub)),
                               assign(impl->segments, make_reader<livemap_wire_SegmentObservation>(pp, sub)),
                               assign(impl->sky, make_reader<livemap_wire_SkyObservation>(pp, sub)),
                               assign(impl->movable, make_reader<livemap_wire_MovableObjectEvent>(pp, sub)),
                               assign(impl->health, make_reader<livemap_wire_EdgeHealth>(pp, sub)),
                               assign(impl->info, make_reader<livemap_wire_CameraInfo>(pp, sub)),
                               assign(impl->acks, make_writer<livemap_wire_HubAck>(pp, impl->publisher.get()))});
      !st) {
    return std::move(st).error();
  }
  auto publications = check_entity(dds_create_reader(pp, DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr), "discovery reader");
  if (!publications) return std::move(publications).error();
  impl->publications = Entity(*publications);
  impl->loop = std::make_unique<ReaderLoop>(pp);
  ReaderLoop& loop = *impl->loop;
  if (auto st = first_failure({attach_reader<livemap_wire_ObjectState>(loop, *impl, impl->objects.get(), sink),
                               attach_reader<livemap_wire_SegmentObservation>(loop, *impl, impl->segments.get(), sink),
                               attach_reader<livemap_wire_SkyObservation>(loop, *impl, impl->sky.get(), sink),
                               attach_reader<livemap_wire_MovableObjectEvent>(loop, *impl, impl->movable.get(), sink),
                               attach_reader<livemap_wire_EdgeHealth>(loop, *impl, impl->health.get(), sink),
                               attach_reader<livemap_wire_CameraInfo>(loop, *impl, impl->info.get(), sink)});
      !st) {
    return std::move(st).error();
  }
  return std::unique_ptr<HubLink>(new HubLink(std::move(impl)));
}

Status HubLink::start() { return impl_->loop->start(); }
void HubLink::stop() {
  if (impl_ && impl_->loop) impl_->loop->stop();
}

namespace {

std::string guid_hex(const dds_guid_t& g) {
  std::string out;
  for (std::size_t i = 0; i < sizeof g.v; ++i) {
    out += fmt::format("{:02x}", g.v[i]);
    if (i % 4 == 3 && i + 1 < sizeof g.v) out += ':';
  }
  return out;
}

}  // namespace

std::vector<UnmatchedWriter> HubLink::unmatched_writers() const {
  const std::pair<const char*, dds_entity_t> readers[] = {
      {kTopicObjectState, impl_->objects.get()},         {kTopicSegmentObservation, impl_->segments.get()},
      {kTopicSkyObservation, impl_->sky.get()},          {kTopicMovableObjectEvent, impl_->movable.get()},
      {kTopicEdgeHealth, impl_->health.get()},           {kTopicCameraInfo, impl_->info.get()}};
  std::map<std::string, std::set<dds_instance_handle_t>> matched;
  for (const auto& [topic, reader] : readers) {
    std::vector<dds_instance_handle_t> handles(64);
    for (;;) {
      const dds_return_t n = dds_get_matched_publications(reader, handles.data(), handles.size());
      if (n < 0) break;
      if (static_cast<std::size_t>(n) <= handles.size()) {
        matched[topic].insert(handles.begin(), handles.begin() + n);
        break;
      }
      handles.resize(static_cast<std::size_t>(n));
    }
  }
  std::vector<UnmatchedWriter> out;
  // Read (not take): discovery keeps one sample per writer until it goes away. A hub sees
  // six edge writers per camera; 8192 is far beyond any one hub's site.
  constexpr std::size_t kMaxWriters = 8192;
  std::vector<void*> samples(kMaxWriters, nullptr);
  std::vector<dds_sample_info_t> infos(kMaxWriters);
  const dds_return_t n = dds_read(impl_->publications.get(), samples.data(), infos.data(), kMaxWriters, kMaxWriters);
  for (dds_return_t i = 0; i < n; ++i) {
    if (!infos[i].valid_data || infos[i].instance_state != DDS_IST_ALIVE) continue;
    const auto* ep = static_cast<const dds_builtintopic_endpoint_t*>(samples[i]);
    const std::string topic = ep->topic_name ? ep->topic_name : "";
    const auto m = matched.find(topic);
    if (m == matched.end() || m->second.count(infos[i].instance_handle)) continue;
    out.push_back({topic, ep->type_name ? ep->type_name : "", guid_hex(ep->key), guid_hex(ep->participant_key)});
  }
  if (n > 0) dds_return_loan(impl_->publications.get(), samples.data(), n);
  return out;
}

Status HubLink::publish_ack(const HubAck& ack) {
  livemap_wire_HubAck w;
  if (auto st = to_wire(ack, w); !st) return st;
  return write(impl_->acks.get(), w, kTopicHubAck);
}

}  // namespace livemap::dds
