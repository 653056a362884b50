// Surfaces for the edge's DSM from point clouds, and how far two surfaces disagree.
//
// dsm_from_points rasterises a LAS into the DSM (and DEM) GeoTIFFs the edge and dsm-tile
// read. register_clouds aligns one cloud to another (FPFH features matched in RANSAC for the
// coarse pose, then point-to-plane ICP at shrinking scales, all Open3D); compare_surfaces
// wraps it for files, with seed 003's measures: the cloud-to-cloud distance histogram and the
// shares within 5, 10 and 20 cm, plus a raster of where the surfaces differ.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "common/core/result.hpp"
#include "common/pointcloud/surface.hpp"

namespace livemap::calib {

struct DsmFromPointsOptions {
  std::filesystem::path points;
  std::filesystem::path dsm_out, dem_out;  // dem_out empty: no DEM
  std::string srs, t_srs;                  // CRS override of the file; output CRS
  pointcloud::RasterOptions raster;
};
struct DsmFromPointsResult {
  pointcloud::SurfaceGrid grid;  // dsm (and dem) bands
  std::string crs_note;          // where the CRS and units came from
  double seconds = 0;            // the whole run, reading to writing
};
// Writes the DSM (and DEM) GeoTIFFs; on any error nothing is left at either path.
Result<DsmFromPointsResult> dsm_from_points(const DsmFromPointsOptions& o);

struct RegisterOptions {
  double voxel_m = 0;          // coarse scale; 0: from the clouds' extent and density
  bool coarse = true;          // FPFH + RANSAC before ICP (else start from identity)
  bool align = true;           // false: no registration at all, distances as the files stand
  int icp_iterations = 60;     // per scale
  int ransac_iterations = 30'000;
  double fine_max_distance_m = 0;  // correspondence distance of the last ICP scale; 0: auto
  std::size_t max_fine_points = 200'000;  // each cloud is thinned to about this for the last scale
  int seed = 1;
  // Surfaces in one CRS differ by datum shifts and small tilts, not by turning round: a
  // coarse pose rotated by more than this is refused (ICP then starts from no motion).
  double max_coarse_rotation_deg = 10;
  double crop_margin_m = 25;   // each cloud is cropped to the other's extent plus this
};
struct Registration {
  Eigen::Matrix4d test_to_reference = Eigen::Matrix4d::Identity();
  double rmse_m = 0;           // inlier RMSE of the last ICP scale
  double fitness = 0;          // share of test points with a correspondence there
  std::string coarse;          // "fpfh-ransac", "identity" (the better start) or "none"
  double seconds_normals = 0, seconds_coarse = 0, seconds_icp = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // the reference's centroid
  double rotation_deg() const;
  // The motion of the reference's centroid (the transform's translation about the CRS origin
  // mixes in the rotation times 10⁵–10⁶ m).
  Eigen::Vector3d translation() const {
    return test_to_reference.block<3, 3>(0, 0) * centre + test_to_reference.block<3, 1>(0, 3) - centre;
  }
};
// Points are in metres in one frame; the result maps test points onto the reference.
Result<Registration> register_clouds(const std::vector<Eigen::Vector3d>& reference, const std::vector<Eigen::Vector3d>& test,
                                     const RegisterOptions& o = {});

struct DistanceStats {
  std::size_t compared = 0;      // test points over the reference's footprint
  double within_5cm = 0, within_10cm = 0, within_20cm = 0;
  double mean_m = 0, median_m = 0, p95_m = 0;
  // The same points measured to the reference's local plane (its normal from 20 neighbours)
  // at the nearest point: free of the reference's sampling gaps, which the nearest-point
  // distance counts in full on a sparse cloud.
  double plane_within_5cm = 0, plane_within_10cm = 0, plane_within_20cm = 0, plane_median_m = 0;
  double bin_m = 0.01;
  std::vector<std::size_t> histogram;  // counts per bin of bin_m, the last bin holds the rest
};
// Cloud-to-cloud distances: each test point (already mapped onto the reference) to its
// nearest reference point, over the test points inside the reference's horizontal footprint.
DistanceStats cloud_distances(const std::vector<Eigen::Vector3d>& reference, const std::vector<Eigen::Vector3d>& test_aligned,
                              double footprint_cell_m, double bin_m = 0.01, int bins = 50);

struct CompareOptions {
  std::filesystem::path reference, test;
  std::string srs_reference, srs_test;
  RegisterOptions registration;
  std::filesystem::path changes_out, plot_out;
  double change_threshold_m = 1.0;
  double change_cell_m = 1.0;
};
struct CompareReport {
  Registration registration;
  DistanceStats distances;
  std::size_t reference_points = 0, test_points = 0;
  std::string reference_kind, test_kind, crs_name;
  std::size_t cells_compared = 0, cells_changed = 0;  // with changes_out
  double changed_area_m2 = 0;
};
Result<CompareReport> compare_surfaces(const CompareOptions& o);

}  // namespace livemap::calib
