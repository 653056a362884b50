// From LAS point clouds to surfaces in metres: the CRS a file declares resolved through
// GDAL/OGR (with the units it implies), the DSM and DEM rasterised in one streaming pass,
// GeoTIFFs written by GDAL, and clouds or rasters loaded as points for comparison.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/core/result.hpp"
#include "common/pointcloud/las.hpp"

namespace livemap::pointcloud {

// The mapping of a file's coordinates to the output frame: a projected CRS in metres, with z
// in metres. When the output CRS is the file's own projection in metres (the default), x, y
// and z are only scaled (exact); with another target CRS the points go through PROJ.
class PointTransform {
 public:
  // srs_override replaces whatever the file declares (any OGR user input: "EPSG:2180", WKT, PROJ);
  // target_srs, when given, is the output CRS (projected, metres).
  static Result<PointTransform> create(const LasReader& reader, const std::string& srs_override = {},
                                       const std::string& target_srs = {});
  // Converts points from file coordinates to the output frame, in place.
  Status apply(std::span<LasPoint> points) const;
  Eigen::Vector4d output_bounds(const LasHeader& h) const;  // min x, min y, max x, max y

  const std::string& output_wkt() const;
  int output_epsg() const;             // 0 when the output CRS has no EPSG code
  const std::string& output_name() const;
  const std::string& source_name() const;
  double horizontal_factor() const;    // metres per file unit (1 when reprojected)
  double vertical_factor() const;      // metres per file z unit
  const std::string& units_note() const;  // how the units were found, for the user

  struct Impl;

 private:
  explicit PointTransform(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

struct RasterOptions {
  double cell_m = 1.0;
  std::vector<int> dsm_classes;  // classes that make the DSM; empty = all but noise (7, 18)
  bool first_returns_only = true;
  double fill_radius_m = -1;     // DSM holes filled up to this far; < 0: 3 cells
  bool want_dem = false;
  double dem_radius_m = 25;      // ground interpolated up to this far (under buildings)
  std::size_t chunk_points = 65536;
};

// A north-up grid in the output CRS: cell (i, j) covers [x0 + i·cell, x0 + (i+1)·cell) east and
// [y_top − (j+1)·cell, y_top − j·cell) north. NaN = nodata.
struct SurfaceGrid {
  int width = 0, height = 0;
  double x0 = 0, y_top = 0, cell = 1;
  std::vector<float> dsm, dem;
  std::string wkt;
  int epsg = 0;
  uint64_t points_read = 0, points_used_dsm = 0, points_ground = 0, points_withheld = 0;
  uint64_t dsm_cells_measured = 0, dsm_cells_filled = 0, dsm_cells_nodata = 0;
  uint64_t dem_cells_measured = 0, dem_cells_filled = 0, dem_cells_nodata = 0;
  double seconds_binning = 0;  // the streaming pass alone (read, decode, transform, bin)
};

Result<SurfaceGrid> rasterize(LasReader& reader, const PointTransform& transform, const RasterOptions& options = {});

// Writes one band (dsm or dem) of a grid as a Float32 GeoTIFF with the grid's CRS, nodata
// −9999 and the band's unit "metre". Written beside `file` and renamed into place: a failed
// write leaves no file behind.
Status write_geotiff(const SurfaceGrid& grid, const std::vector<float>& band, const std::filesystem::path& file,
                     const std::string& description);

// Points of a surface for registration, in metres: every point of a LAS (noise and withheld
// dropped), or the cell centres of a DSM raster (nodata dropped).
struct SurfacePoints {
  std::vector<Eigen::Vector3d> points;
  std::string wkt;      // the CRS they are in
  std::string crs_name;
  std::string kind;     // "LAS" or "DSM raster"
  double spacing_m = 0; // raster cell size (0 for a LAS)
};
Result<SurfacePoints> load_surface_points(const std::filesystem::path& file, const std::string& srs_override = {});
// Whether two CRSs (WKT) are the same, ignoring names and axis-order conventions.
bool same_crs(const std::string& wkt_a, const std::string& wkt_b);

// True when a file starts with the LAS signature.
bool is_las_file(const std::filesystem::path& file);

}  // namespace livemap::pointcloud
