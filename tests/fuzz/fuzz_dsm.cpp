// The DSM loader on small TIFFs: any bytes as a GeoTIFF through GDAL into a Dsm, and a
// lookup on what loads. It must load or refuse with the file named, never crash or try to
// allocate what a header claims without bound.
#include <cpl_conv.h>
#include <cpl_error.h>

#include <string>

#include "common/geometry/dsm.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  CPLSetErrorHandler(CPLQuietErrorHandler);
  // No sidecar files (.aux.xml, .ovr) next to the input: only its bytes count.
  CPLSetConfigOption("GDAL_DISABLE_READDIR_ON_OPEN", "EMPTY_DIR");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace livemap;
  const auto file = fuzz::as_file(data, size, ".tif");
  auto dsm = geo::Dsm::load(file, config::SiteConfig{});
  if (dsm) (void)dsm->elevation(dsm->x0() + 0.5 * dsm->sx(), dsm->y0() + 0.5 * dsm->sy());
  return 0;
}
