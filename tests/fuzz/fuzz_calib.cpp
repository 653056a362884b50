// The calibration importers: any bytes as each format livemap-calib imports (Tsai XML,
// OpenCV FileStorage intrinsics and extrinsics, a homography text file, lat/lon control
// points as JSON, control points as CSV). Each must return a model or a clear error.
#include <cpl_error.h>

#include <string>

#include "edge/calib/calib.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  CPLSetErrorHandler(CPLQuietErrorHandler);  // the Tsai importer parses with GDAL's XML reader
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace livemap;
  (void)calib::import_tsai_xml(fuzz::as_file(data, size, ".tsai.xml"));
  const auto xml = fuzz::as_file(data, size, ".cv.xml");
  (void)calib::import_opencv_xml(xml, xml, 1920, 1080, 0.01);
  (void)calib::import_homography_txt(fuzz::as_file(data, size, ".H.txt"));
  const auto json = fuzz::as_file(data, size, ".json");
  (void)calib::import_latlon_gcps(json, "1", 32610);
  (void)calib::read_gcps(fuzz::as_file(data, size, ".csv"));
  return 0;
}
