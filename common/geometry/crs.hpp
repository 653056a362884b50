// Coordinate transformations between EPSG CRSs through PROJ, with axis order normalised to
// east/north (longitude/latitude for geographic CRSs) whatever the CRS definitions say.
// SiteProjection maps the site frame (ARCHITECTURE.md: CRS minus the site origin) to WGS84.
#pragma once

#include <memory>
#include <mutex>

#include <Eigen/Core>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"

namespace livemap::geometry {

class CrsTransform {
 public:
  static Result<CrsTransform> create(int from_epsg, int to_epsg);
  // Thread-safe (one PROJ context, serialised).
  Result<Eigen::Vector2d> forward(const Eigen::Vector2d& p) const;
  Result<Eigen::Vector2d> inverse(const Eigen::Vector2d& p) const;
  int from_epsg() const;
  int to_epsg() const;

  struct Impl;

 private:
  explicit CrsTransform(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<Impl> impl_;
};

class SiteProjection {
 public:
  static Result<SiteProjection> create(const config::SiteConfig& site);
  // Site (x east, y north, metres) → WGS84 (longitude, latitude, degrees).
  Result<Eigen::Vector2d> to_lonlat(const Eigen::Vector2d& site) const;
  Result<Eigen::Vector2d> to_site(const Eigen::Vector2d& lonlat) const;

 private:
  SiteProjection(CrsTransform t, Eigen::Vector2d origin) : crs_to_wgs84_(std::move(t)), origin_(origin) {}
  CrsTransform crs_to_wgs84_;
  Eigen::Vector2d origin_;
};

}  // namespace livemap::geometry
