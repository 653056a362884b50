// For the test peers that speak to a hub with their own generated types
// (livemap-test-v1-peer, livemap-test-foreign-peer): a writer of an event topic in a camera's
// partition, with the hub's QoS for events (reliable, keep all, volatile). Only the topic
// descriptor differs between peers, so this needs nothing but Cyclone's C API.
#pragma once

#include <cstdio>
#include <string>

#include <dds/dds.h>

namespace livemap::test {

// The writer, or a negative return code (printed on stderr, naming `what`).
inline dds_entity_t camera_event_writer(dds_entity_t participant, const dds_topic_descriptor_t* type, const char* topic_name,
                                        const std::string& camera, const char* what) {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
  dds_qset_durability(qos, DDS_DURABILITY_VOLATILE);
  const dds_entity_t topic = dds_create_topic(participant, type, topic_name, qos, nullptr);
  dds_qos_t* pq = dds_create_qos();
  dds_qset_partition1(pq, ("cam/" + camera).c_str());
  const dds_entity_t publisher = dds_create_publisher(participant, pq, nullptr);
  dds_delete_qos(pq);
  const dds_entity_t writer = topic < 0 || publisher < 0 ? -1 : dds_create_writer(publisher, topic, qos, nullptr);
  dds_delete_qos(qos);
  const dds_entity_t failed = topic < 0 ? topic : publisher < 0 ? publisher : writer;
  if (failed < 0) std::fprintf(stderr, "%s: %s\n", what, dds_strretcode(failed));
  return failed < 0 ? failed : writer;
}

}  // namespace livemap::test
