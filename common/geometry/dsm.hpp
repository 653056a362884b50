// A digital surface model in the site frame: a regular grid of elevations whose nodes are
// the raster's pixel centres, with a bilinear surface between them. Loaded from a GeoTIFF
// through GDAL; nodata (and NaN) cells are holes.
#pragma once

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"

namespace livemap::geo {

class Dsm {
 public:
  // The largest grid load() accepts: 64 Mi nodes (256 MiB of float), 8 km square at 1 m.
  static constexpr uint64_t kMaxNodes = 64ULL << 20;
  // Reads band 1 of a north-up GeoTIFF whose CRS is the site's; elevations become site z.
  static Result<Dsm> load(const std::filesystem::path& file, const config::SiteConfig& site);
  // A grid given directly in the site frame: node (i, j) at (x0 + i·sx, y0 + j·sy); NaN = hole.
  static Result<Dsm> from_grid(int width, int height, double x0, double y0, double sx, double sy,
                               std::vector<float> z);

  int width() const { return width_; }
  int height() const { return height_; }
  double x0() const { return x0_; }
  double y0() const { return y0_; }
  double sx() const { return sx_; }
  double sy() const { return sy_; }
  double spacing() const { return std::min(std::fabs(sx_), std::fabs(sy_)); }
  float node(int i, int j) const { return z_[static_cast<std::size_t>(j) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(i)]; }
  bool is_hole(int i, int j) const { return std::isnan(node(i, j)); }
  double min_z() const { return min_z_; }
  double max_z() const { return max_z_; }
  std::size_t holes() const { return holes_; }
  int crs_epsg() const { return epsg_; }

  Eigen::Vector2d grid_from_site(double x, double y) const { return {(x - x0_) / sx_, (y - y0_) / sy_}; }
  Eigen::Vector2d site_from_grid(double gx, double gy) const { return {x0_ + gx * sx_, y0_ + gy * sy_}; }
  // Bilinear elevation at a site position; NaN outside the grid or next to a hole.
  double elevation(double x, double y) const;
  double elevation_grid(double gx, double gy) const;

  // A hash of the grid's size, placement and values: keys lookup-table caches.
  uint64_t content_hash() const;

 private:
  Dsm() = default;
  Status finish();
  int width_ = 0, height_ = 0;
  double x0_ = 0, y0_ = 0, sx_ = 1, sy_ = 1;
  std::vector<float> z_;
  double min_z_ = 0, max_z_ = 0;
  std::size_t holes_ = 0;
  int epsg_ = 0;
};

}  // namespace livemap::geo
