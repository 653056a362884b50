// The edge's georeferencing, prepared once at start: the camera model, the DSM (or the
// ground plane z = 0 when none is configured) and the per-pixel table, loaded from the cache
// when the camera and the DSM are unchanged.
#pragma once

#include <memory>
#include <optional>

#include "common/config/livemap_config.hpp"
#include "common/core/log.hpp"
#include "common/geometry/lut.hpp"

namespace livemap::edge {

struct Georeferencing {
  geo::CameraModel camera;        // meaningful only with a pose
  bool has_pose = true;
  std::unique_ptr<geo::Dsm> dsm;  // null: ground plane
  std::unique_ptr<geo::RayCaster> caster;
  geo::GeoLut lut;
  Eigen::Matrix3d ground_from_image = Eigen::Matrix3d::Identity();  // without a pose
  bool from_cache = false;
  double build_ms = 0;

  // The pixel that sees the ground point (x, y) of the site frame (through the pose, or the
  // inverse homography), when it lies in the image and the table there agrees within 5 % of
  // the range (not hidden behind a building of the DSM); nullopt otherwise.
  std::optional<Eigen::Vector2d> pixel_of(const Eigen::Vector2d& ground_in_site) const;
};

Result<std::unique_ptr<Georeferencing>> prepare_georeferencing(const config::CameraConfig& c, const log::Logger& log);

}  // namespace livemap::edge
