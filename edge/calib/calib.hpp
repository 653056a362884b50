// Calibration for provisioning a camera (livemap-calib): intrinsics from chessboards (Zhang,
// seed 002 §5.2), extrinsics from surveyed ground control points (EPnP + Levenberg–Marquardt,
// §5.3), ground-plane homographies (normalised DLT inside RANSAC, seed 000 §4), importers
// for calibrations published with public datasets, and the DSM tile an edge unit carries.
// Every function checks its input and says what is wrong with it.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/core/result.hpp"
#include "common/geometry/camera.hpp"

namespace livemap::calib {

// A ground control point: a pixel and its surveyed position.
struct Gcp {
  std::string name;
  Eigen::Vector2d pixel;
  Eigen::Vector3d point;  // as surveyed (axis order given separately)
};

enum class AxisOrder { kEnu, kNeu };  // x east, y north / x north, y east (z up in both)

// Reads `name,u,v,x,y,z` rows (a header row and '#' comments allowed).
Result<std::vector<Gcp>> read_gcps(const std::filesystem::path& csv);
// Refuses fewer than `min_points`, duplicate names, non-finite numbers, and points that are
// all on one line (in 3D), with the names involved.
Status check_gcps(const std::vector<Gcp>& gcps, std::size_t min_points);

struct PointResidual {
  std::string name;
  double residual_px = 0;
};

struct ExtrinsicsResult {
  geo::Rigid3 cam_from_site;                // in the ENU site frame
  Eigen::Vector3d camera_centre_input_axes;  // in the input's axis order
  std::vector<PointResidual> residuals;
  double rms_px = 0;
};

// EPnP for an initial pose, then Levenberg–Marquardt on the reprojection error. With kNeu
// the survey's x/y are swapped into ENU before solving. A set of points that only fits with
// the axes swapped (a mirrored frame) is reported as such.
Result<ExtrinsicsResult> solve_extrinsics(const std::vector<Gcp>& gcps, const geo::PinholeIntrinsics& k,
                                          const geo::BrownDistortion& d, AxisOrder axes);

struct HomographyResult {
  Eigen::Matrix3d ground_from_image;  // pixel (u, v, 1) → ground (x, y, 1), up to scale
  std::vector<PointResidual> residuals;  // reprojection into the image, pixels
  std::vector<std::string> outliers;     // names RANSAC rejected
  int inliers = 0;                       // 4 means no redundancy: the fit is exact and unchecked
  double rms_px = 0;
};
Result<HomographyResult> solve_homography(const std::vector<Gcp>& gcps, double ransac_threshold_px = 3.0);

struct IntrinsicsResult {
  int width = 0, height = 0;
  geo::PinholeIntrinsics k;
  geo::BrownDistortion d;
  double rms_px = 0;
  std::vector<std::pair<std::string, double>> per_image_rms;  // images kept
  std::vector<std::string> dropped;                           // no board found, or outliers
};
Result<IntrinsicsResult> calibrate_intrinsics(const std::filesystem::path& images_dir, int cols, int rows, double square_mm);

// Importers. Each returns a camera model in the dataset's own world frame converted to metres.
Result<geo::CameraModel> import_tsai_xml(const std::filesystem::path& xml);
// OpenCV FileStorage XMLs (Wildtrack): camera_matrix + distortion_coefficients, rvec + tvec
// in `unit_m` metres per world unit.
Result<geo::CameraModel> import_opencv_xml(const std::filesystem::path& intrinsics_xml,
                                           const std::filesystem::path& extrinsics_xml, int width, int height,
                                           double unit_m);
// A plain 3x3 matrix in a text file (ETH H.txt: image → world on the ground, metres).
Result<Eigen::Matrix3d> import_homography_txt(const std::filesystem::path& txt);
// Lat/lon ground control points (Seattle points.json: "points" → id → "pts" [lat, lon] and
// "2dpts" [u, v]) converted to the CRS `epsg` with PROJ; z = 0.
Result<std::vector<Gcp>> import_latlon_gcps(const std::filesystem::path& json, const std::string& camera_key, int epsg);

// Transforms x/y between two EPSG CRSs through PROJ, always in east/north (lon/lat) order.
Result<std::vector<Eigen::Vector2d>> transform_xy(const std::vector<Eigen::Vector2d>& xy, int from_epsg, int to_epsg);
// Converts lat/lon (WGS84) to a projected CRS through PROJ.
Result<std::vector<Eigen::Vector2d>> latlon_to_crs(const std::vector<Eigen::Vector2d>& lat_lon, int epsg);

struct DsmTileOptions {
  double max_range_m = 300;  // how far from the camera the tile reaches
  double margin_m = 10;
};
struct DsmTileResult {
  Eigen::Vector4d bounds_in_crs;  // min x, min y, max x, max y
  int width = 0, height = 0;
};
// Crops (and reprojects, when the CRS differs) a GeoTIFF DSM to what the camera can see.
Result<DsmTileResult> make_dsm_tile(const std::filesystem::path& dsm_in, const geo::CameraModel& camera,
                                    int site_epsg, const Eigen::Vector3d& site_origin_in_crs,
                                    const std::filesystem::path& tile_out, const DsmTileOptions& options = {});

}  // namespace livemap::calib
