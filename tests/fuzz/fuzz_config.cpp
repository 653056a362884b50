// Config parsing: any bytes as a camera config, a hub config and a board profile. Each must
// load or be refused with an error; nothing may crash, hang or leak.
#include "common/config/livemap_config.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace livemap;
  const auto path = fuzz::as_file(data, size, ".yaml");
  (void)config::load_camera(path);
  (void)config::load_hub(path);
  (void)config::load_board(path);
  return 0;
}
