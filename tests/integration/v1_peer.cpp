// A DDS peer with the wire types as they were before ObjectState's position uncertainty and
// SegmentObservation's object-seconds were appended (tests/CMakeLists.txt cuts the appended
// fields out of the real IDL): an edge or a hub of the previous software version.
//
//   livemap-test-v1-peer segments DOMAIN CAMERA COUNT
//     writes COUNT SegmentObservations (seq 1..COUNT, 30 s windows) as CAMERA, reliably,
//     prints "written N", then stays on the bus until SIGTERM or SIGINT
//   livemap-test-v1-peer write DOMAIN CAMERA COUNT
//     writes COUNT ObjectStates of one track as CAMERA at 10 Hz in the camera's partition,
//     x_mm = 1000 + i, prints "written N", then stays on the bus until SIGTERM or SIGINT
//   livemap-test-v1-peer read DOMAIN CAMERA SECONDS
//     prints "object CAMERA TRACK X_MM Y_MM" for each ObjectState of CAMERA it reads within
//     SECONDS, then "read N"
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <dds/dds.h>

extern "C" {
#include "v1_records.h"
#include "peer_writer.hpp"
}

namespace {
volatile std::sig_atomic_t stop = 0;
void on_signal(int) { stop = 1; }

// The hub's QoS for live objects: best effort, keep last 1, volatile.
dds_qos_t* live_qos() {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, 1);
  dds_qset_durability(qos, DDS_DURABILITY_VOLATILE);
  return qos;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 5 || (std::strcmp(argv[1], "write") != 0 && std::strcmp(argv[1], "read") != 0 && std::strcmp(argv[1], "segments") != 0)) {
    std::fprintf(stderr, "usage: %s write|read|segments DOMAIN CAMERA COUNT|SECONDS\n", argv[0]);
    return 2;
  }
  std::signal(SIGTERM, on_signal);
  std::signal(SIGINT, on_signal);
  const bool writing = std::strcmp(argv[1], "write") == 0;
  const auto domain = static_cast<dds_domainid_t>(std::atol(argv[2]));
  const std::string camera = argv[3];
  const long n = std::atol(argv[4]);
  if (camera.size() >= sizeof(livemap_wire_Id)) {
    std::fprintf(stderr, "camera id longer than the wire's bound\n");
    return 2;
  }
  const dds_entity_t participant = dds_create_participant(domain, nullptr, nullptr);
  if (participant < 0) {
    std::fprintf(stderr, "participant: %s\n", dds_strretcode(participant));
    return 1;
  }
  if (std::strcmp(argv[1], "segments") == 0) {
    const dds_entity_t w = livemap::test::camera_event_writer(participant, &livemap_wire_SegmentObservation_desc, "livemap_SegmentObservation",
                                                              camera, "segment writer");
    if (w < 0) return 1;
    // Wait for the hub's reader, then write.
    for (int i = 0; i < 200 && !stop; ++i) {
      dds_publication_matched_status_t m{};
      if (dds_get_publication_matched_status(w, &m) == 0 && m.current_count > 0) break;
      dds_sleepfor(DDS_MSECS(50));
    }
    long written = 0;
    const int64_t t0 = static_cast<int64_t>(dds_time() / DDS_NSECS_IN_MSEC) / 30'000 * 30'000 - 30'000 * n;
    for (long i = 0; i < n && !stop; ++i) {
      livemap_wire_SegmentObservation s;
      std::memset(&s, 0, sizeof s);
      std::memcpy(s.camera_id, camera.data(), camera.size());
      std::memcpy(s.segment_id, "s1", 2);
      s.window_start_ms = t0 + 30'000 * i;
      s.schema_version = livemap_wire_SCHEMA_VERSION;
      s.seq = static_cast<uint64_t>(i + 1);
      s.window_ms = 30'000;
      s.count = 4;
      s.counts_by_class[livemap_wire_OBJECT_CAR] = 4;
      s.flow_vph_milli = 480'000;
      s.speed_mean_cmps = 1000;
      s.samples = 4;
      if (dds_write(w, &s) == DDS_RETCODE_OK) ++written;
    }
    std::printf("written %ld\n", written);
    std::fflush(stdout);
    while (!stop) dds_sleepfor(DDS_MSECS(50));
    dds_delete(participant);
    return 0;
  }
  dds_qos_t* qos = live_qos();
  const dds_entity_t topic = dds_create_topic(participant, &livemap_wire_ObjectState_desc, "livemap_ObjectState", qos, nullptr);
  dds_qos_t* pq = dds_create_qos();
  dds_qset_partition1(pq, ("cam/" + camera).c_str());
  const dds_entity_t group = writing ? dds_create_publisher(participant, pq, nullptr) : dds_create_subscriber(participant, pq, nullptr);
  dds_delete_qos(pq);
  const dds_entity_t endpoint = writing ? dds_create_writer(group, topic, qos, nullptr) : dds_create_reader(group, topic, qos, nullptr);
  dds_delete_qos(qos);
  if (topic < 0 || endpoint < 0) {
    std::fprintf(stderr, "endpoint: %s\n", dds_strretcode(endpoint < 0 ? endpoint : topic));
    return 1;
  }
  if (writing) {
    long written = 0;
    for (long i = 0; i < n && !stop; ++i) {
      livemap_wire_ObjectState s;
      std::memset(&s, 0, sizeof s);
      std::memcpy(s.camera_id, camera.data(), camera.size());
      s.track_id = 0x5eed'0000'0000'0001ULL;
      s.schema_version = livemap_wire_SCHEMA_VERSION;
      s.t_capture_ms = static_cast<int64_t>(dds_time() / DDS_NSECS_IN_MSEC);
      s.object_class = livemap_wire_OBJECT_PERSON;
      s.x_mm = static_cast<int32_t>(1000 + i);
      s.y_mm = 2000;
      s.height_cm = 170;
      s.confidence_pct = 80;
      if (dds_write(endpoint, &s) == DDS_RETCODE_OK) ++written;
      dds_sleepfor(DDS_MSECS(100));
    }
    std::printf("written %ld\n", written);
    std::fflush(stdout);
    while (!stop) dds_sleepfor(DDS_MSECS(50));
  } else {
    long read = 0;
    const dds_time_t end = dds_time() + DDS_SECS(n);
    while (!stop && dds_time() < end) {
      void* samples[16] = {nullptr};
      dds_sample_info_t infos[16];
      const dds_return_t got = dds_take(endpoint, samples, infos, 16, 16);
      for (dds_return_t i = 0; i < got; ++i) {
        if (!infos[i].valid_data) continue;
        const auto* s = static_cast<const livemap_wire_ObjectState*>(samples[i]);
        std::printf("object %s %llx %d %d\n", s->camera_id, static_cast<unsigned long long>(s->track_id), s->x_mm, s->y_mm);
        ++read;
      }
      if (got > 0) dds_return_loan(endpoint, samples, got);
      std::fflush(stdout);
      dds_sleepfor(DDS_MSECS(20));
    }
    std::printf("read %ld\n", read);
  }
  dds_delete(participant);
  return 0;
}
