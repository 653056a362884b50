// Set-up helpers shared by the DDS links (link.cpp, federation.cpp): topics, groups in a
// partition, participants with or without security, readers and writers with the QoS of their
// topic's kind, taking samples with loans. Inside common/dds only.
#pragma once

#include <array>
#include <initializer_list>
#include <string>
#include <type_traits>
#include <unordered_map>

#include <dds/dds.h>

#include "common/dds/cyclone.hpp"
#include "common/dds/link.hpp"

namespace livemap::dds::detail {

// Specialised per wire type (LIVEMAP_TOPIC): its descriptor, topic name and QoS kind.
template <class W>
struct TopicTraits;

#define LIVEMAP_TOPIC(WIRE, NAME, QOS)                                          \
  template <>                                                                   \
  struct TopicTraits<WIRE> {                                                    \
    static const dds_topic_descriptor_t* descriptor() { return &WIRE##_desc; }  \
    static constexpr const char* name = NAME;                                   \
    static constexpr TopicQos qos = QOS;                                        \
  };



template <class W>
Result<dds_entity_t> make_topic(dds_entity_t participant) {
  using T = TopicTraits<W>;
  auto qos = make_qos(T::qos);
  return check_entity(dds_create_topic(participant, T::descriptor(), T::name, qos.get(), nullptr),
                      std::string("creating topic ") + T::name);
}

// A publisher or subscriber in one DDS partition.
inline Result<Entity> make_group(dds_entity_t participant, bool publisher, const std::string& partition) {
  QosPtr qos(dds_create_qos());
  dds_qset_partition1(qos.get(), partition.c_str());
  auto e = check_entity(publisher ? dds_create_publisher(participant, qos.get(), nullptr) : dds_create_subscriber(participant, qos.get(), nullptr),
                        (publisher ? "creating publisher in partition " : "creating subscriber in partition ") + partition);
  if (!e) return std::move(e).error();
  return Entity(*e);
}

inline SecurityProperties security_properties(const SecurityFiles& f) {
  return {f.identity_ca.string(), f.identity_certificate.string(), f.private_key.string(), f.permissions_ca.string(),
          f.governance.string(),  f.permissions.string(),          f.crl.string()};
}

inline Result<std::unique_ptr<Participant>> open_participant(const LinkOptions& options) {
  if (!options.security.enabled()) return Participant::create(options.domain_id, options.config_xml);
  const SecurityProperties props = security_properties(options.security);
  return Participant::create(options.domain_id, options.config_xml, &props);
}

template <class W>
Result<Entity> make_writer(dds_entity_t participant, dds_entity_t publisher) {
  auto topic = make_topic<W>(participant);
  if (!topic) return std::move(topic).error();
  auto qos = make_qos(TopicTraits<W>::qos);
  auto w = check_entity(dds_create_writer(publisher, *topic, qos.get(), nullptr),
                        std::string("creating writer for ") + TopicTraits<W>::name);
  if (!w) return std::move(w).error();
  return Entity(*w);
}

// `ignore_local`: the reader skips samples its own participant's writers publish (a district
// reading the windows other districts forward on the topic it forwards its own on).
template <class W>
Result<Entity> make_reader(dds_entity_t participant, dds_entity_t subscriber, bool ignore_local = false) {
  auto topic = make_topic<W>(participant);
  if (!topic) return std::move(topic).error();
  auto qos = make_qos(TopicTraits<W>::qos);
  if (ignore_local) dds_qset_ignorelocal(qos.get(), DDS_IGNORELOCAL_PARTICIPANT);
  if (TopicTraits<W>::qos == TopicQos::kEvent) {
    // The hub's reader holds what its store has not drained yet.
    dds_qset_resource_limits(qos.get(), 200'000, DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  }
  if (TopicTraits<W>::qos == TopicQos::kLive) {
    // One instance per live track; edges unregister ended tracks (EdgeLink), so this bounds
    // only what a peer inventing track ids can make the hub hold (about 450 bytes each).
    dds_qset_resource_limits(qos.get(), kMaxLiveInstances, kMaxLiveInstances, 1);
  }
  auto r = check_entity(dds_create_reader(subscriber, *topic, qos.get(), nullptr),
                        std::string("creating reader for ") + TopicTraits<W>::name);
  if (!r) return std::move(r).error();
  return Entity(*r);
}

// The partition each matched writer publishes in, by its publication handle: looked up once
// per writer (dds_get_matched_publication_data), not per sample. With DDS Security the
// permissions say which partitions an identity may publish in, so the partition names the
// sender. Empty: a writer in no partition or in several (none of livemap's). Used by one
// reader thread.
class WriterPartitions {
 public:
  const std::string& of(dds_entity_t reader, dds_instance_handle_t writer);

 private:
  std::unordered_map<dds_instance_handle_t, std::string> by_writer_;
};

// Takes every available sample with loans and hands each valid one to f.
template <class W, class F>
void take_all(dds_entity_t reader, F&& f) {
  constexpr int kBatch = 256;
  std::array<void*, kBatch> samples{};
  std::array<dds_sample_info_t, kBatch> infos{};
  for (;;) {
    samples[0] = nullptr;
    const dds_return_t n = dds_take(reader, samples.data(), infos.data(), kBatch, kBatch);
    if (n <= 0) return;
    for (dds_return_t i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (infos[k].valid_data) {
        if constexpr (std::is_invocable_v<F, const W&, const dds_sample_info_t&>) {
          f(*static_cast<const W*>(samples[k]), infos[k]);
        } else {
          f(*static_cast<const W*>(samples[k]));
        }
      }
    }
    dds_return_loan(reader, samples.data(), n);
    if (n < kBatch) return;
  }
}

template <class W>
Status write(dds_entity_t writer, const W& sample, const char* topic) {
  return check(dds_write(writer, &sample), std::string("writing ") + topic);
}

inline Status assign(Entity& slot, Result<Entity> r) {
  if (!r) return std::move(r).error();
  slot = std::move(*r);
  return ok();
}

// The first failure of a list of set-up steps.
inline Status first_failure(std::initializer_list<Status> steps) {
  for (const Status& st : steps) {
    if (!st) return st;
  }
  return ok();
}


}  // namespace livemap::dds::detail
