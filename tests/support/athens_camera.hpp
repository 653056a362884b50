// A camera config over the real Athens DSM (EPSG:2100), 40 m above the ground at the raster's
// centre, looking north 30° down; shared by tests that need a DSM camera on disk.
#pragma once

#include <string>

namespace livemap::test {

// A 640x360 camera looking north 30° down (f = 500 px): `site` is the YAML of its site,
// `translation_m` its cam_from_site translation; `extra` is appended as more top-level keys
// (dsm, georef, ...).
inline std::string north_looking_camera_yaml(const std::string& id, const std::string& site, const std::string& translation_m,
                                             const std::string& extra = "") {
  return "\nid: " + id + "\nsite: " + site + R"(
source: {uri: /dev/null}
image: {width: 640, height: 360}
intrinsics: {fx: 500, fy: 500, cx: 319.5, cy: 179.5}
cam_from_site:
  rotation: [1, 0, 0,  0, -0.5, -0.8660254037844386,  0, 0.8660254037844386, -0.5]
  translation_m: )" + translation_m + "\n" + extra;
}

inline std::string athens_camera_yaml(const std::string& extra = "") {
  return north_looking_camera_yaml("athens-1", "{name: athens, crs_epsg: 2100, origin: [477000, 4206050, 0]}", "[0, 148.86, 73.6]", extra);
}

}  // namespace livemap::test
