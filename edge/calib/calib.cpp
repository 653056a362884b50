#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include <Eigen/SVD>
#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "edge/calib/calib.hpp"

namespace livemap::calib {
namespace {

Error invalid(std::string message) { return make_error(ErrorCode::kInvalidArgument, std::move(message)); }

std::string trim(std::string s) {
  const auto b = s.find_first_not_of(" \t\r");
  const auto e = s.find_last_not_of(" \t\r");
  return b == std::string::npos ? "" : s.substr(b, e - b + 1);
}

cv::Matx33d camera_matrix(const geo::PinholeIntrinsics& k) {
  return {k.fx, k.skew, k.cx, 0, k.fy, k.cy, 0, 0, 1};
}

std::vector<double> dist_coeffs(const geo::BrownDistortion& d) { return {d.k1, d.k2, d.p1, d.p2, d.k3}; }

Eigen::Vector3d to_enu(const Eigen::Vector3d& p, AxisOrder axes) {
  return axes == AxisOrder::kNeu ? Eigen::Vector3d(p.y(), p.x(), p.z()) : p;
}

struct PoseFit {
  geo::Rigid3 pose;
  std::vector<PointResidual> residuals;
  double rms = 0;
};

PoseFit fit_pose(const std::vector<Gcp>& gcps, const std::vector<Eigen::Vector3d>& points, const geo::PinholeIntrinsics& k,
                 const geo::BrownDistortion& d) {
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (std::size_t i = 0; i < gcps.size(); ++i) {
    object.emplace_back(points[i].x(), points[i].y(), points[i].z());
    image.emplace_back(gcps[i].pixel.x(), gcps[i].pixel.y());
  }
  const cv::Matx33d K = camera_matrix(k);
  const std::vector<double> D = dist_coeffs(d);
  cv::Mat rvec, tvec;
  cv::solvePnP(object, image, K, D, rvec, tvec, false, cv::SOLVEPNP_EPNP);
  cv::solvePnPRefineLM(object, image, K, D, rvec, tvec);
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  PoseFit fit;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) fit.pose.rotation(r, c) = R(r, c);
    fit.pose.translation(r) = tvec.at<double>(r);
  }
  const geo::CameraModel cam(1, 1, k, d, fit.pose);
  double sum = 0;
  for (std::size_t i = 0; i < gcps.size(); ++i) {
    const auto uv = cam.project(points[i]);
    const double e = uv ? (*uv - gcps[i].pixel).norm() : std::numeric_limits<double>::infinity();
    fit.residuals.push_back({gcps[i].name, e});
    sum += e * e;
  }
  fit.rms = std::sqrt(sum / static_cast<double>(gcps.size()));
  return fit;
}

}  // namespace

Result<std::vector<Gcp>> read_gcps(const std::filesystem::path& csv) {
  std::ifstream in(csv);
  if (!in) return make_error(ErrorCode::kNotFound, "cannot read ground control points " + csv.string());
  std::vector<Gcp> out;
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(trim(c));
    if (line_no == 1 && !cells.empty() && cells[0] == "name") continue;  // header
    if (cells.size() != 6) {
      return invalid(fmt::format("{}:{}: expected 6 columns name,u,v,x,y,z, found {}", csv.string(), line_no, cells.size()));
    }
    Gcp g;
    g.name = cells[0];
    double v[5];
    for (int i = 0; i < 5; ++i) {
      std::size_t used = 0;
      try {
        v[i] = std::stod(cells[static_cast<std::size_t>(i + 1)], &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != cells[static_cast<std::size_t>(i + 1)].size()) {
        return invalid(fmt::format("{}:{}: point \"{}\": \"{}\" is not a number", csv.string(), line_no, g.name,
                                   cells[static_cast<std::size_t>(i + 1)]));
      }
    }
    g.pixel = {v[0], v[1]};
    g.point = {v[2], v[3], v[4]};
    out.push_back(std::move(g));
  }
  return out;
}

Status check_gcps(const std::vector<Gcp>& gcps, std::size_t min_points) {
  if (gcps.size() < min_points) {
    return invalid(fmt::format("{} ground control points given; at least {} are needed", gcps.size(), min_points));
  }
  std::map<std::string, int> seen;
  for (const Gcp& g : gcps) {
    if (g.name.empty()) return invalid("a ground control point has no name");
    if (++seen[g.name] == 2) return invalid("ground control point name \"" + g.name + "\" appears twice");
    if (!g.pixel.allFinite() || !g.point.allFinite()) return invalid("ground control point \"" + g.name + "\" has a non-finite number");
  }
  // All on one line (3D): the second singular value of the centred points vanishes.
  Eigen::MatrixXd centred(static_cast<Eigen::Index>(gcps.size()), 3);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Gcp& g : gcps) mean += g.point;
  mean /= static_cast<double>(gcps.size());
  for (std::size_t i = 0; i < gcps.size(); ++i) centred.row(static_cast<Eigen::Index>(i)) = (gcps[i].point - mean).transpose();
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(centred);
  const auto s = svd.singularValues();
  if (s(0) < 1e-9 || s(1) < 1e-6 * s(0)) return invalid("the ground control points are collinear: a pose cannot be fitted");
  return ok();
}

Result<ExtrinsicsResult> solve_extrinsics(const std::vector<Gcp>& gcps, const geo::PinholeIntrinsics& k,
                                          const geo::BrownDistortion& d, AxisOrder axes) {
  if (auto st = check_gcps(gcps, 4); !st) return std::move(st).error();
  if (!(k.fx > 0 && k.fy > 0)) return invalid("focal lengths must be positive");
  std::vector<Eigen::Vector3d> enu;
  for (const Gcp& g : gcps) enu.push_back(to_enu(g.point, axes));
  PoseFit fit = fit_pose(gcps, enu, k, d);

  // A rotation cannot mirror: points in the other axis order fit badly, and fit well swapped.
  std::vector<Eigen::Vector3d> swapped;
  for (const auto& p : enu) swapped.emplace_back(p.y(), p.x(), p.z());
  const double good_fit_px = 10.0;
  if (fit.rms > good_fit_px) {
    const PoseFit mirrored = fit_pose(gcps, swapped, k, d);
    if (mirrored.rms < good_fit_px && mirrored.rms < 0.25 * fit.rms) {
      return invalid(fmt::format(
          "the points fit only mirrored (RMS {:.1f} px as given, {:.1f} px with x and y swapped): the survey looks {} "
          "ordered; use --axes {}",
          fit.rms, mirrored.rms, axes == AxisOrder::kEnu ? "north-east" : "east-north", axes == AxisOrder::kEnu ? "neu" : "enu"));
    }
  }
  std::vector<std::string> behind;
  for (std::size_t i = 0; i < gcps.size(); ++i) {
    if ((fit.pose * enu[i]).z() <= 0) behind.push_back(gcps[i].name);
  }
  if (!behind.empty()) {
    std::string names;
    for (const auto& n : behind) names += (names.empty() ? "" : ", ") + n;
    return invalid("no pose sees every point: behind the camera: " + names);
  }
  ExtrinsicsResult out;
  out.cam_from_site = fit.pose;
  const Eigen::Vector3d c = fit.pose.inverse().translation;
  out.camera_centre_input_axes = axes == AxisOrder::kNeu ? Eigen::Vector3d(c.y(), c.x(), c.z()) : c;
  out.residuals = std::move(fit.residuals);
  out.rms_px = fit.rms;
  return out;
}

Result<HomographyResult> solve_homography(const std::vector<Gcp>& gcps, double ransac_threshold_px) {
  if (auto st = check_gcps(gcps, 4); !st) {
    // check_gcps tests 3D collinearity; a homography also needs the ground points off one line.
    if (gcps.size() < 4 || st.error().message.find("collinear") == std::string::npos) return std::move(st).error();
  }
  std::vector<cv::Point2d> image, ground;
  for (const Gcp& g : gcps) {
    image.emplace_back(g.pixel.x(), g.pixel.y());
    ground.emplace_back(g.point.x(), g.point.y());
  }
  // Collinear on the ground (2D): the centred xy points have rank < 2.
  {
    Eigen::MatrixXd c(static_cast<Eigen::Index>(gcps.size()), 2);
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const Gcp& g : gcps) mean += g.point.head<2>();
    mean /= static_cast<double>(gcps.size());
    for (std::size_t i = 0; i < gcps.size(); ++i) c.row(static_cast<Eigen::Index>(i)) = (gcps[i].point.head<2>() - mean).transpose();
    const auto s = Eigen::JacobiSVD<Eigen::MatrixXd>(c).singularValues();
    if (s(0) < 1e-9 || s(1) < 1e-6 * s(0)) return invalid("the ground points are collinear: no homography");
  }
  // Fitted image-from-ground so that the RANSAC threshold is in pixels. OpenCV's estimator
  // normalises both point sets (Hartley) before its DLT and refines the inliers with LM.
  std::vector<unsigned char> mask;
  const cv::Mat h = cv::findHomography(ground, image, cv::RANSAC, ransac_threshold_px, mask, 5000, 0.999);
  if (h.empty()) return invalid("no homography fits these points (degenerate configuration)");
  Eigen::Matrix3d image_from_ground;
  cv::cv2eigen(h, image_from_ground);
  HomographyResult out;
  out.ground_from_image = image_from_ground.inverse();
  out.ground_from_image /= out.ground_from_image(2, 2);
  double sum = 0;
  int inliers = 0;
  for (std::size_t i = 0; i < gcps.size(); ++i) {
    const Eigen::Vector3d p = image_from_ground * Eigen::Vector3d(gcps[i].point.x(), gcps[i].point.y(), 1);
    const double e = (p.head<2>() / p.z() - gcps[i].pixel).norm();
    out.residuals.push_back({gcps[i].name, e});
    if (mask[i]) {
      sum += e * e;
      ++inliers;
    } else {
      out.outliers.push_back(gcps[i].name);
    }
  }
  out.rms_px = inliers ? std::sqrt(sum / inliers) : 0;
  out.inliers = inliers;
  return out;
}

Result<IntrinsicsResult> calibrate_intrinsics(const std::filesystem::path& dir, int cols, int rows, double square_mm) {
  if (cols < 2 || rows < 2) return invalid("the board needs at least 2x2 inner corners");
  if (!(square_mm > 0)) return invalid("--square-mm must be positive");
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return make_error(ErrorCode::kNotFound, dir.string() + " is not a directory");
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".bmp" || ext == ".tif" || ext == ".tiff") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) return invalid("no images (.jpg, .png, .bmp, .tif) in " + dir.string());

  const cv::Size pattern(cols, rows);
  std::vector<cv::Point3f> board;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) board.emplace_back(static_cast<float>(c * square_mm / 1000.0), static_cast<float>(r * square_mm / 1000.0), 0.f);
  }
  IntrinsicsResult out;
  std::vector<std::vector<cv::Point2f>> corners_all;
  std::vector<std::string> names;
  cv::Size size;
  for (const auto& f : files) {
    const cv::Mat img = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
    if (img.empty()) {
      out.dropped.push_back(f.filename().string() + " (unreadable)");
      continue;
    }
    if (size.area() == 0) size = img.size();
    if (img.size() != size) {
      return invalid(fmt::format("{} is {}x{} but the first image is {}x{}: one camera, one size", f.filename().string(),
                                 img.cols, img.rows, size.width, size.height));
    }
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(img, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
      out.dropped.push_back(f.filename().string() + " (no " + std::to_string(cols) + "x" + std::to_string(rows) + " board found)");
      continue;
    }
    cv::cornerSubPix(img, corners, cv::Size(11, 11), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.001));
    corners_all.push_back(std::move(corners));
    names.push_back(f.filename().string());
  }
  auto run = [&](double& rms, cv::Mat& K, cv::Mat& D, std::vector<double>& per_view) {
    std::vector<std::vector<cv::Point3f>> objects(corners_all.size(), board);
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat std_in, std_ex, errs;
    rms = cv::calibrateCamera(objects, corners_all, size, K, D, rvecs, tvecs, std_in, std_ex, errs);
    per_view.assign(errs.begin<double>(), errs.end<double>());
  };
  if (corners_all.size() < 3) return invalid(fmt::format("a board was found in {} images; at least 3 are needed", corners_all.size()));
  double rms = 0;
  cv::Mat K, D;
  std::vector<double> per_view;
  run(rms, K, D, per_view);
  // Outlier views: RMS above max(2 x median, median + 3 robust sigmas); calibrate again without them.
  std::vector<double> sorted = per_view;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  std::vector<double> dev;
  for (double e : per_view) dev.push_back(std::fabs(e - median));
  std::sort(dev.begin(), dev.end());
  const double limit = std::max(2 * median, median + 3 * 1.4826 * dev[dev.size() / 2]);
  std::vector<std::vector<cv::Point2f>> kept;
  std::vector<std::string> kept_names;
  for (std::size_t i = 0; i < per_view.size(); ++i) {
    if (per_view[i] > limit) {
      out.dropped.push_back(fmt::format("{} (outlier: {:.2f} px against a median of {:.2f} px)", names[i], per_view[i], median));
    } else {
      kept.push_back(corners_all[i]);
      kept_names.push_back(names[i]);
    }
  }
  if (kept.size() != corners_all.size() && kept.size() >= 3) {
    corners_all = std::move(kept);
    names = std::move(kept_names);
    run(rms, K, D, per_view);
  }
  out.width = size.width;
  out.height = size.height;
  out.k = {K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2), K.at<double>(1, 2), K.at<double>(0, 1)};
  out.d = {D.at<double>(0), D.at<double>(1), D.at<double>(4), D.at<double>(2), D.at<double>(3)};
  out.rms_px = rms;
  for (std::size_t i = 0; i < names.size(); ++i) out.per_image_rms.emplace_back(names[i], per_view[i]);
  return out;
}

}  // namespace livemap::calib
