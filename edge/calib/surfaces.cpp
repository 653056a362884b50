#include "edge/calib/surfaces.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>
#include <unordered_set>

#include <fmt/format.h>
#include <open3d/geometry/BoundingVolume.h>
#include <open3d/geometry/KDTreeFlann.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/pipelines/registration/Feature.h>
#include <open3d/pipelines/registration/Registration.h>
#include <open3d/utility/Logging.h>
#include <open3d/utility/Random.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace livemap::calib {
namespace {

namespace reg = open3d::pipelines::registration;
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

void remove_quietly(const std::filesystem::path& p) {
  std::error_code ec;
  if (!p.empty()) std::filesystem::remove(p, ec);
}

}  // namespace

Result<DsmFromPointsResult> dsm_from_points(const DsmFromPointsOptions& o) {
  const auto t0 = Clock::now();
  if (o.dsm_out.empty()) return make_error(ErrorCode::kInvalidArgument, "dsm-from-points needs an output file (-o)");
  auto reader = pointcloud::LasReader::open(o.points);
  if (!reader) return reader.error();
  auto transform = pointcloud::PointTransform::create(*reader, o.srs, o.t_srs);
  if (!transform) return transform.error();
  pointcloud::RasterOptions ro = o.raster;
  ro.want_dem = !o.dem_out.empty();
  auto grid = pointcloud::rasterize(*reader, *transform, ro);
  if (!grid) return grid.error();
  const std::string source = o.points.filename().string();
  if (auto st = pointcloud::write_geotiff(*grid, grid->dsm, o.dsm_out, fmt::format("DSM: highest first return per {} m cell of {}", ro.cell_m, source)); !st) {
    return st.error();
  }
  if (ro.want_dem) {
    if (auto st = pointcloud::write_geotiff(*grid, grid->dem, o.dem_out, fmt::format("DEM: ground (class 2) of {}, inverse-distance filled", source)); !st) {
      remove_quietly(o.dsm_out);
      return st.error();
    }
  }
  DsmFromPointsResult r;
  r.grid = std::move(*grid);
  r.crs_note = transform->units_note();
  r.seconds = seconds_since(t0);
  return r;
}

double Registration::rotation_deg() const {
  const Eigen::Matrix3d r = test_to_reference.block<3, 3>(0, 0);
  return Eigen::AngleAxisd(r).angle() * 180.0 / M_PI;
}

namespace {

std::shared_ptr<open3d::geometry::PointCloud> make_cloud(const std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& centre) {
  auto c = std::make_shared<open3d::geometry::PointCloud>();
  c->points_.resize(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) c->points_[i] = pts[i] - centre;
  return c;
}

// Normals from the 20 nearest neighbours, within `radius` when one is given (a radius search
// on a dense cloud visits every point inside it before keeping 20: dense clouds use k only).
void add_normals(open3d::geometry::PointCloud& c, double radius) {
  if (radius > 0) {
    c.EstimateNormals(open3d::geometry::KDTreeSearchParamHybrid(radius, 20));
  } else {
    c.EstimateNormals(open3d::geometry::KDTreeSearchParamKNN(20));
  }
  c.OrientNormalsToAlignWithDirection(Eigen::Vector3d::UnitZ());
}

}  // namespace

Result<Registration> register_clouds(const std::vector<Eigen::Vector3d>& reference, const std::vector<Eigen::Vector3d>& test,
                                     const RegisterOptions& o) {
  if (reference.size() < 100 || test.size() < 100) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("registration needs at least 100 points in each cloud (reference {}, test {})",
                                                               reference.size(), test.size()));
  }
  open3d::utility::SetVerbosityLevel(open3d::utility::VerbosityLevel::Error);
  open3d::utility::random::Seed(o.seed);
  // Work about the reference's centroid: projected coordinates are 10⁵–10⁶ m, and a rotation
  // about the CRS origin would couple every angle to a huge translation.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& p : reference) centre += p;
  centre /= static_cast<double>(reference.size());
  Registration out;
  out.centre = centre;
  if (!o.align) {
    out.coarse = "none";
    return out;
  }
  auto ref = make_cloud(reference, centre);
  auto tst = make_cloud(test, centre);
  // Each cloud cropped to the other's horizontal extent plus a margin: points far outside
  // the overlap cannot correspond and would only dilute the coarse search's fitness.
  {
    const Eigen::Vector3d rmin = ref->GetMinBound(), rmax = ref->GetMaxBound(), tmin = tst->GetMinBound(), tmax = tst->GetMaxBound();
    const double margin = std::max(o.crop_margin_m, 0.0);
    auto crop = [&](open3d::geometry::PointCloud& c, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
      const open3d::geometry::AxisAlignedBoundingBox box(Eigen::Vector3d(lo.x() - margin, lo.y() - margin, -1e9),
                                                         Eigen::Vector3d(hi.x() + margin, hi.y() + margin, 1e9));
      return c.Crop(box);
    };
    auto rc = crop(*ref, tmin, tmax);
    auto tc = crop(*tst, rmin, rmax);
    if (rc->points_.size() < 100 || tc->points_.size() < 100) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("the two surfaces hardly overlap: {} reference and {} test points lie within {} m of the "
                                    "other's extent", rc->points_.size(), tc->points_.size(), margin));
    }
    ref = rc;
    tst = tc;
  }
  const Eigen::Vector3d extent = ref->GetMaxBound() - ref->GetMinBound();
  const double diag = extent.head<2>().norm();
  const double v = o.voxel_m > 0 ? o.voxel_m : std::clamp(diag / 60.0, 0.5, 15.0);

  // Every scale below works on clouds of at most max_fine_points, drawn at random: the last
  // ICP scale uses them as they are (a plane through 20 neighbours is as good a target at
  // 0.5 m spacing as at 0.3 m, and normals and k-d trees cost in proportion), and the voxel
  // grids of the coarser scales are built from them, each from the next finer one.
  auto t = Clock::now();
  auto thin = [&](const std::shared_ptr<open3d::geometry::PointCloud>& c) {
    if (c->points_.size() <= o.max_fine_points) return c;
    std::vector<std::size_t> idx(c->points_.size());
    std::iota(idx.begin(), idx.end(), std::size_t{0});
    std::mt19937_64 rng(static_cast<uint64_t>(o.seed));
    std::shuffle(idx.begin(), idx.end(), rng);
    idx.resize(o.max_fine_points);
    return c->SelectByIndex(idx);
  };
  ref = thin(ref);
  tst = thin(tst);
  const double scales[3] = {0.25, 0.5, 1.0};
  std::shared_ptr<open3d::geometry::PointCloud> ref_s[3], tst_s[3];
  for (int k = 0; k < 3; ++k) {
    ref_s[k] = (k == 0 ? ref : ref_s[k - 1])->VoxelDownSample(v * scales[k]);
    tst_s[k] = (k == 0 ? tst : tst_s[k - 1])->VoxelDownSample(v * scales[k]);
    add_normals(*ref_s[k], 2.5 * v * scales[k]);
  }
  add_normals(*tst_s[2], 2.5 * v);  // FPFH needs the test's normals too
  out.seconds_normals += seconds_since(t);

  // Coarse: FPFH on the coarsest grids, matched in RANSAC; kept only when it explains more of
  // the test cloud than no motion at all (clouds already close need no search).
  const auto& ref_v = ref_s[2];
  const auto& tst_v = tst_s[2];
  Eigen::Matrix4d init = Eigen::Matrix4d::Identity();
  out.coarse = "none";
  if (o.coarse) {
    t = Clock::now();
    auto f_ref = reg::ComputeFPFHFeature(*ref_v, open3d::geometry::KDTreeSearchParamHybrid(6 * v, 100));
    auto f_tst = reg::ComputeFPFHFeature(*tst_v, open3d::geometry::KDTreeSearchParamHybrid(6 * v, 100));
    reg::CorrespondenceCheckerBasedOnEdgeLength edge(0.9);
    reg::CorrespondenceCheckerBasedOnDistance dist(1.5 * v);
    const auto ransac = reg::RegistrationRANSACBasedOnFeatureMatching(
        *tst_v, *ref_v, *f_tst, *f_ref, true, 1.5 * v, reg::TransformationEstimationPointToPoint(false), 3,
        {std::cref<reg::CorrespondenceChecker>(edge), std::cref<reg::CorrespondenceChecker>(dist)},
        reg::RANSACConvergenceCriteria(o.ransac_iterations, 0.999));
    const auto still = reg::EvaluateRegistration(*tst_v, *ref_v, 1.5 * v, Eigen::Matrix4d::Identity());
    const double ransac_deg = Eigen::AngleAxisd(Eigen::Matrix3d(ransac.transformation_.block<3, 3>(0, 0))).angle() * 180.0 / M_PI;
    if (ransac.fitness_ > still.fitness_ && ransac_deg <= o.max_coarse_rotation_deg) {
      init = ransac.transformation_;
      out.coarse = "fpfh-ransac";
    } else {
      out.coarse = "identity";
    }
    out.seconds_coarse = seconds_since(t);
  }

  // Point-to-plane ICP from coarse to fine: voxel v, v/2, v/4 with correspondences up to twice
  // the voxel, then the thinned clouds themselves.
  t = Clock::now();
  Eigen::Matrix4d T = init;
  const reg::ICPConvergenceCriteria crit(1e-6, 1e-6, o.icp_iterations);
  for (int k = 2; k >= 0; --k) {
    T = reg::RegistrationICP(*tst_s[k], *ref_s[k], 2 * v * scales[k], T, reg::TransformationEstimationPointToPlane(), crit).transformation_;
  }
  out.seconds_icp = seconds_since(t);
  t = Clock::now();
  add_normals(*ref, 0);
  out.seconds_normals += seconds_since(t);
  const auto& tst_fine = tst;
  t = Clock::now();
  const double fine = o.fine_max_distance_m > 0 ? o.fine_max_distance_m : std::max(0.25, v / 8);
  auto last = reg::RegistrationICP(*tst_fine, *ref, 2 * fine, T, reg::TransformationEstimationPointToPlane(), crit);
  last = reg::RegistrationICP(*tst_fine, *ref, fine, last.transformation_, reg::TransformationEstimationPointToPlane(), crit);
  out.seconds_icp += seconds_since(t);
  out.rmse_m = last.inlier_rmse_;
  out.fitness = last.fitness_;
  // Back from the centred frame: x_ref = T·(x_test − c) + c.
  Eigen::Matrix4d to_centre = Eigen::Matrix4d::Identity(), from_centre = Eigen::Matrix4d::Identity();
  to_centre.block<3, 1>(0, 3) = -centre;
  from_centre.block<3, 1>(0, 3) = centre;
  out.test_to_reference = from_centre * last.transformation_ * to_centre;
  return out;
}

DistanceStats cloud_distances(const std::vector<Eigen::Vector3d>& reference, const std::vector<Eigen::Vector3d>& test,
                              double footprint_cell_m, double bin_m, int bins) {
  DistanceStats s;
  s.bin_m = bin_m;
  s.histogram.assign(static_cast<std::size_t>(std::max(bins, 1)), 0);
  if (reference.empty() || test.empty()) return s;
  // The reference's footprint: the cells (of footprint_cell_m) holding at least one point.
  auto key = [&](const Eigen::Vector3d& p) {
    return (static_cast<int64_t>(std::floor(p.x() / footprint_cell_m)) << 32) ^
           (static_cast<int64_t>(std::floor(p.y() / footprint_cell_m)) & 0xffffffff);
  };
  std::unordered_set<int64_t> occupied;
  occupied.reserve(reference.size());
  for (const auto& p : reference) occupied.insert(key(p));
  Eigen::Vector3d centre = reference.front();
  auto ref = make_cloud(reference, centre);
  open3d::geometry::KDTreeFlann tree(*ref);
  ref->EstimateNormals(open3d::geometry::KDTreeSearchParamKNN(20));
  std::vector<double> d, dp;
  d.reserve(test.size());
  std::vector<int> idx(1);
  std::vector<double> d2(1);
  for (const auto& p : test) {
    if (!occupied.count(key(p))) continue;
    if (tree.SearchKNN(Eigen::Vector3d(p - centre), 1, idx, d2) < 1) continue;
    d.push_back(std::sqrt(d2[0]));
    const auto q = static_cast<std::size_t>(idx[0]);
    dp.push_back(std::fabs(ref->normals_[q].dot(p - centre - ref->points_[q])));
  }
  s.compared = d.size();
  if (d.empty()) return s;
  std::size_t w5 = 0, w10 = 0, w20 = 0;
  double sum = 0;
  for (double x : d) {
    w5 += x <= 0.05;
    w10 += x <= 0.10;
    w20 += x <= 0.20;
    sum += x;
    const auto b = std::min(static_cast<std::size_t>(x / bin_m), s.histogram.size() - 1);
    ++s.histogram[b];
  }
  const double n = static_cast<double>(d.size());
  s.within_5cm = static_cast<double>(w5) / n;
  s.within_10cm = static_cast<double>(w10) / n;
  s.within_20cm = static_cast<double>(w20) / n;
  s.mean_m = sum / n;
  std::size_t p5 = 0, p10 = 0, p20 = 0;
  for (double x : dp) p5 += x <= 0.05, p10 += x <= 0.10, p20 += x <= 0.20;
  s.plane_within_5cm = static_cast<double>(p5) / n;
  s.plane_within_10cm = static_cast<double>(p10) / n;
  s.plane_within_20cm = static_cast<double>(p20) / n;
  std::nth_element(dp.begin(), dp.begin() + static_cast<std::ptrdiff_t>(dp.size() / 2), dp.end());
  s.plane_median_m = dp[dp.size() / 2];
  std::sort(d.begin(), d.end());
  s.median_m = d[d.size() / 2];
  s.p95_m = d[std::min(d.size() - 1, static_cast<std::size_t>(0.95 * n))];
  return s;
}

namespace {

Status plot_histogram(const DistanceStats& s, const std::string& title, const std::filesystem::path& file) {
  const int W = 900, H = 540, left = 80, right = 30, top = 84, bottom = 70;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  const std::size_t peak = std::max<std::size_t>(1, *std::max_element(s.histogram.begin(), s.histogram.end()));
  const double bw = static_cast<double>(W - left - right) / static_cast<double>(s.histogram.size());
  for (std::size_t b = 0; b < s.histogram.size(); ++b) {
    const double h = static_cast<double>(s.histogram[b]) / static_cast<double>(peak) * (H - top - bottom);
    const double x0 = left + static_cast<double>(b) * bw;
    const bool within5 = (static_cast<double>(b) + 1) * s.bin_m <= 0.05 + 1e-9;
    cv::rectangle(img, cv::Point(static_cast<int>(x0), H - bottom - static_cast<int>(h)), cv::Point(static_cast<int>(x0 + bw) - 1, H - bottom),
                  within5 ? cv::Scalar(160, 110, 30) : cv::Scalar(170, 170, 170), cv::FILLED);
  }
  cv::line(img, {left, H - bottom}, {W - right, H - bottom}, cv::Scalar(0, 0, 0), 1);
  cv::line(img, {left, top}, {left, H - bottom}, cv::Scalar(0, 0, 0), 1);
  for (std::size_t b = 0; b <= s.histogram.size(); b += 5) {
    const int x = left + static_cast<int>(static_cast<double>(b) * bw);
    cv::line(img, {x, H - bottom}, {x, H - bottom + 5}, cv::Scalar(0, 0, 0), 1);
    cv::putText(img, fmt::format("{:.0f}", static_cast<double>(b) * s.bin_m * 100), {x - 8, H - bottom + 22}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  cv::putText(img, fmt::format("cloud-to-cloud distance (cm; the last bin holds all from {:.0f} cm)", static_cast<double>(s.histogram.size() - 1) * s.bin_m * 100),
              {left, H - 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, fmt::format("points (peak {})", peak), {8, top - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, title, {left, 24}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, fmt::format("n = {}   within 5 cm {:.1f} %   10 cm {:.1f} %   20 cm {:.1f} %   median {:.3f} m", s.compared, 100 * s.within_5cm,
                               100 * s.within_10cm, 100 * s.within_20cm, s.median_m),
              {left, 46}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  const std::filesystem::path partial = file.string() + ".partial.png";
  if (!cv::imwrite(partial.string(), img)) return make_error(ErrorCode::kIo, fmt::format("plot {} cannot be written", file.string()));
  std::error_code ec;
  std::filesystem::rename(partial, file, ec);
  if (ec) return make_error(ErrorCode::kIo, fmt::format("plot {} cannot be moved into place: {}", file.string(), ec.message()));
  return ok();
}

// The highest point per cell on a grid aligned to multiples of the cell size.
std::vector<float> max_z_grid(const std::vector<Eigen::Vector3d>& pts, double x0, double y_top, double cell, int w, int h) {
  std::vector<float> g(static_cast<std::size_t>(w) * static_cast<std::size_t>(h), std::numeric_limits<float>::quiet_NaN());
  for (const auto& p : pts) {
    const double fi = (p.x() - x0) / cell, fj = (y_top - p.y()) / cell;
    if (fi < 0 || fj < 0 || fi >= w || fj >= h) continue;
    float& c = g[static_cast<std::size_t>(fj) * static_cast<std::size_t>(w) + static_cast<std::size_t>(fi)];
    if (std::isnan(c) || p.z() > c) c = static_cast<float>(p.z());
  }
  return g;
}

}  // namespace

Result<CompareReport> compare_surfaces(const CompareOptions& o) {
  auto a = pointcloud::load_surface_points(o.reference, o.srs_reference);
  if (!a) return a.error();
  auto b = pointcloud::load_surface_points(o.test, o.srs_test);
  if (!b) return b.error();
  if (!pointcloud::same_crs(a->wkt, b->wkt)) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("the reference {} is in {} and the test {} in {}: two surfaces must be in one CRS (rasterise the "
                                  "cloud with dsm-from-points --t-srs, or give the right one with --srs-reference/--srs-test)",
                                  o.reference.string(), a->crs_name, o.test.string(), b->crs_name));
  }
  CompareReport rep;
  rep.reference_points = a->points.size();
  rep.test_points = b->points.size();
  rep.reference_kind = a->kind;
  rep.test_kind = b->kind;
  rep.crs_name = a->crs_name;
  auto r = register_clouds(a->points, b->points, o.registration);
  if (!r) return r.error();
  rep.registration = *r;
  std::vector<Eigen::Vector3d> aligned(b->points.size());
  const Eigen::Matrix3d R = r->test_to_reference.block<3, 3>(0, 0);
  const Eigen::Vector3d tr = r->test_to_reference.block<3, 1>(0, 3);
  for (std::size_t i = 0; i < aligned.size(); ++i) aligned[i] = R * b->points[i] + tr;
  const double footprint = std::max({2.0, 2 * a->spacing_m, 2 * b->spacing_m});
  rep.distances = cloud_distances(a->points, aligned, footprint);
  if (!o.plot_out.empty()) {
    if (auto st = plot_histogram(rep.distances, fmt::format("{} ({}) to {} ({})", o.test.filename().string(), b->kind,
                                                            o.reference.filename().string(), a->kind),
                                 o.plot_out);
        !st) {
      return st.error();
    }
  }
  if (!o.changes_out.empty()) {
    // Both surfaces as highest-point grids over the reference's extent; a cell changed where
    // both are measured and the aligned test differs by more than the threshold.
    double x_min = INFINITY, x_max = -INFINITY, y_min = INFINITY, y_max = -INFINITY;
    for (const auto& p : a->points) x_min = std::min(x_min, p.x()), x_max = std::max(x_max, p.x()), y_min = std::min(y_min, p.y()), y_max = std::max(y_max, p.y());
    pointcloud::SurfaceGrid g;
    g.cell = std::max(o.change_cell_m, a->spacing_m);
    g.x0 = std::floor(x_min / g.cell) * g.cell;
    g.y_top = std::floor(y_max / g.cell) * g.cell + g.cell;
    g.width = static_cast<int>((x_max - g.x0) / g.cell) + 1;
    g.height = static_cast<int>((g.y_top - y_min) / g.cell) + 1;
    g.wkt = a->wkt;
    const auto ga = max_z_grid(a->points, g.x0, g.y_top, g.cell, g.width, g.height);
    const auto gb = max_z_grid(aligned, g.x0, g.y_top, g.cell, g.width, g.height);
    std::vector<float> diff(ga.size(), std::numeric_limits<float>::quiet_NaN());
    for (std::size_t c = 0; c < ga.size(); ++c) {
      if (std::isnan(ga[c]) || std::isnan(gb[c])) continue;
      ++rep.cells_compared;
      const float d = gb[c] - ga[c];
      if (std::fabs(d) > o.change_threshold_m) {
        diff[c] = d;
        ++rep.cells_changed;
      } else {
        diff[c] = 0;
      }
    }
    rep.changed_area_m2 = static_cast<double>(rep.cells_changed) * g.cell * g.cell;
    if (auto st = pointcloud::write_geotiff(g, diff, o.changes_out,
                                            fmt::format("test minus reference height where they differ by more than {} m (0: within it)",
                                                        o.change_threshold_m));
        !st) {
      remove_quietly(o.plot_out);
      return st.error();
    }
  }
  return rep;
}

}  // namespace livemap::calib
