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
  bool from_cache = false;
  double build_ms = 0;
};

Result<std::unique_ptr<Georeferencing>> prepare_georeferencing(const config::CameraConfig& c, const log::Logger& log);

}  // namespace livemap::edge
