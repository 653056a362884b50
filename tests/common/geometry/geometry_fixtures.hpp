// Synthetic cameras over the real DSMs in ../shared/data/dsm, shared by the geometry tests.
#pragma once

#include <gtest/gtest.h>

#include "common/geometry/camera.hpp"
#include "common/geometry/dsm.hpp"
#include "tests/support/support.hpp"

namespace livemap::geo::testing {

struct DsmCase {
  const char* name;
  const char* file;
  int epsg;
  double origin_e, origin_n;  // the site origin: the raster's centre
};

inline const DsmCase kAthens{"athens", "dsm/athens/DSM.tif", 2100, 477000.0, 4206050.0};
inline const DsmCase kGoteborg{"goteborg", "dsm/goteborg/DSM_KRbig.tif", 3007, 147837.0, 6398668.5};

inline config::SiteConfig site_for(const DsmCase& c) {
  return {c.name, c.epsg, {c.origin_e, c.origin_n, 0.0}, ""};
}

inline Dsm load_dsm(const DsmCase& c) {
  auto d = Dsm::load(test::shared_data(c.file), site_for(c));
  if (!d) throw std::runtime_error(d.error().message);
  return std::move(*d);
}

// A street camera 25 m above the surface at `at`, looking at the surface `ahead` metres north
// (rotated by `bearing_deg` clockwise), 1920x1080, with some barrel distortion.
inline CameraModel street_camera(const Dsm& dsm, Eigen::Vector2d at = {0, 0}, double bearing_deg = 20,
                                 double ahead = 70, int width = 1920, int height = 1080) {
  const double ground = dsm.elevation(at.x(), at.y());
  const Eigen::Vector3d centre(at.x(), at.y(), ground + 25.0);
  const double b = bearing_deg * M_PI / 180;
  const Eigen::Vector2d target_xy = at + ahead * Eigen::Vector2d(std::sin(b), std::cos(b));
  const Eigen::Vector3d target(target_xy.x(), target_xy.y(), dsm.elevation(target_xy.x(), target_xy.y()));
  auto pose = look_at(centre, target);
  if (!pose) throw std::runtime_error(pose.error().message);
  const double f = 0.75 * width;
  return CameraModel(width, height, {f, f, width / 2.0 - 0.5, height / 2.0 - 0.5, 0}, {-0.08, 0.01, 0, 0.0005, -0.0003}, *pose);
}

}  // namespace livemap::geo::testing
