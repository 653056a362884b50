// The MOT challenge reader (reference tracks and results for CLEAR MOT and IDF1).
#include "edge/tracking/mot_metrics.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  (void)livemap::edge::read_mot(livemap::fuzz::as_file(data, size, ".txt"));
  return 0;
}
