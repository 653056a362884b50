// Records as they arrive: the input's bytes fill a wire sample of each reliable type, the
// heartbeat and the camera's geometry (as a foreign writer could set any field, enums and unterminated ids included),
// which goes through from_wire and the hub's validation. Cyclone's own CDR decoding is not
// covered here: it rejects what does not match the type before livemap sees a sample.
#include <algorithm>
#include <cstring>
#include <vector>

#include "common/dds/adapters.hpp"
#include "hub/ingest/ingest.hpp"

namespace {

template <class W>
W fill(const uint8_t*& data, std::size_t& size) {
  W w{};
  const std::size_t n = std::min(size, sizeof w);
  if (n > 0) std::memcpy(static_cast<void*>(&w), data, n);
  data += n;
  size -= n;
  return w;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace livemap;
  const config::IngestConfig cfg;
  const UtcTime now = UtcTime::from_ms(1'797'000'000'000);
  {
    auto w = fill<livemap_wire_SegmentObservation>(data, size);
    if (auto r = dds::from_wire(w)) (void)hub::validate(*r, now, cfg);
  }
  {
    auto w = fill<livemap_wire_EdgeHealth>(data, size);
    if (auto r = dds::from_wire(w)) (void)hub::validate(*r, now, cfg);
  }
  {
    auto w = fill<livemap_wire_ObjectState>(data, size);
    if (auto r = dds::from_wire(w)) (void)hub::validate(*r, now, cfg);
  }
  {
    // Sequences point into buffers of their declared length (as Cyclone delivers them).
    auto w = fill<livemap_wire_SkyObservation>(data, size);
    std::vector<livemap_wire_CloudSample> samples(std::min<uint32_t>(w.samples._length, 64));
    const std::size_t n = std::min(size, samples.size() * sizeof(livemap_wire_CloudSample));
    if (n > 0) std::memcpy(static_cast<void*>(samples.data()), data, n);
    w.samples._length = static_cast<uint32_t>(samples.size());
    w.samples._buffer = samples.data();
    if (auto r = dds::from_wire(w)) (void)hub::validate(*r, now, cfg);
  }
  {
    // The camera's geometry: a coverage ring of up to 64 points from the input, its area
    // checked by validation (collinear, repeated and far-away points included).
    auto w = fill<livemap_wire_CameraInfo>(data, size);
    std::vector<livemap_wire_FootprintPoint> ring(std::min<uint32_t>(w.coverage._length, 64));
    const std::size_t n = std::min(size, ring.size() * sizeof(livemap_wire_FootprintPoint));
    if (n > 0) std::memcpy(static_cast<void*>(ring.data()), data, n);
    w.coverage._length = static_cast<uint32_t>(ring.size());
    w.coverage._buffer = ring.data();
    if (auto r = dds::from_wire(w)) (void)hub::validate(*r, now, cfg);
  }
  return 0;
}
