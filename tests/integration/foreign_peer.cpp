// A DDS peer whose wire types differ from the hub's in one bound: camera ids of up to 63
// characters instead of 31 (tests/CMakeLists.txt generates its IDL from the real one). It
// stands for an edge of another software version or a foreign program on the bus. Its
// writer uses the hub's QoS, so only the type differs.
//
//   livemap-test-foreign-peer DOMAIN CAMERA_ID COUNT
//     writes COUNT SegmentObservations as CAMERA_ID on DDS domain DOMAIN, prints "written N",
//     then stays on the bus until SIGTERM or SIGINT
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <dds/dds.h>

extern "C" {
#include "foreign_records.h"
#include "peer_writer.hpp"
}

namespace {
volatile std::sig_atomic_t stop = 0;
void on_signal(int) { stop = 1; }
}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s DOMAIN CAMERA_ID COUNT\n", argv[0]);
    return 2;
  }
  std::signal(SIGTERM, on_signal);
  std::signal(SIGINT, on_signal);
  const auto domain = static_cast<dds_domainid_t>(std::atol(argv[1]));
  const std::string camera = argv[2];
  const long count = std::atol(argv[3]);
  if (camera.size() >= sizeof(livemap_wire_Id)) {
    std::fprintf(stderr, "camera id longer than this peer's bound\n");
    return 2;
  }
  const dds_entity_t participant = dds_create_participant(domain, nullptr, nullptr);
  if (participant < 0) {
    std::fprintf(stderr, "participant: %s\n", dds_strretcode(participant));
    return 1;
  }
  // In the camera's partition, as an edge writes: only the type differs from the hub's.
  const dds_entity_t writer = livemap::test::camera_event_writer(participant, &livemap_wire_SegmentObservation_desc, "livemap_SegmentObservation",
                                                                 camera, "writer");
  if (writer < 0) return 1;
  long written = 0;
  for (long i = 0; i < count; ++i) {
    livemap_wire_SegmentObservation s;
    std::memset(&s, 0, sizeof s);
    std::memcpy(s.camera_id, camera.data(), camera.size());
    std::strcpy(s.segment_id, "s1");
    s.schema_version = livemap_wire_SCHEMA_VERSION;
    s.seq = static_cast<uint64_t>(i + 1);
    s.window_start_ms = static_cast<int64_t>(dds_time() / DDS_NSECS_IN_MSEC) - 60'000;
    s.window_ms = 60'000;
    if (dds_write(writer, &s) == DDS_RETCODE_OK) ++written;
  }
  std::printf("written %ld\n", written);
  std::fflush(stdout);
  while (!stop) dds_sleepfor(DDS_MSECS(50));
  dds_delete(participant);
  return 0;
}
