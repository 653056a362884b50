// livemap-bench surfaces: LAS rasterising throughput, registration of known motions, and ICP
// on a million points.
#include <chrono>
#include <cstdio>
#include <random>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "common/geometry/dsm.hpp"
#include "common/pointcloud/las.hpp"
#include "common/pointcloud/surface.hpp"
#include "edge/calib/surfaces.hpp"
#include "tests/bench/bench.hpp"
#include "tests/support/support.hpp"

namespace livemap::bench {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
using nlohmann::json;

// A rigid motion about `centre`: rotation up to max_deg about a random axis, translation up to
// max_m in a random direction.
Eigen::Matrix4d random_motion(std::mt19937_64& rng, const Eigen::Vector3d& centre, double max_deg, double max_m) {
  std::normal_distribution<double> n01(0, 1);
  std::uniform_real_distribution<double> u01(0, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
  const Eigen::Vector3d dir = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).normalized();
  const Eigen::Matrix3d R = Eigen::AngleAxisd(u01(rng) * max_deg * M_PI / 180, axis).toRotationMatrix();
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 3>(0, 0) = R;
  T.block<3, 1>(0, 3) = centre - R * centre + u01(rng) * max_m * dir;
  return T;
}

std::vector<Eigen::Vector3d> moved(const std::vector<Eigen::Vector3d>& pts, const Eigen::Matrix4d& T, double noise_m, std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0, noise_m);
  std::vector<Eigen::Vector3d> out(pts.size());
  const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
  const Eigen::Vector3d t = T.block<3, 1>(0, 3);
  for (std::size_t i = 0; i < pts.size(); ++i) out[i] = R * pts[i] + t + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  return out;
}

struct TrialError {
  double rotation_deg = 0, translation_m = 0, corner_m = 0;
};
// How far the recovered motion is from undoing the applied one: the residual motion's angle,
// the motion of the cloud's centroid, and the largest motion of its bounding box's corners.
TrialError residual(const Eigen::Matrix4d& recovered, const Eigen::Matrix4d& applied, const std::vector<Eigen::Vector3d>& pts) {
  const Eigen::Matrix4d E = recovered * applied;
  TrialError e;
  e.rotation_deg = Eigen::AngleAxisd(Eigen::Matrix3d(E.block<3, 3>(0, 0))).angle() * 180 / M_PI;
  Eigen::Vector3d lo = pts.front(), hi = pts.front(), c = Eigen::Vector3d::Zero();
  for (const auto& p : pts) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p), c += p;
  c /= static_cast<double>(pts.size());
  auto moved_by = [&](const Eigen::Vector3d& p) { return (E.block<3, 3>(0, 0) * p + E.block<3, 1>(0, 3) - p).norm(); };
  e.translation_m = moved_by(c);
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner((k & 1) ? hi.x() : lo.x(), (k & 2) ? hi.y() : lo.y(), (k & 4) ? hi.z() : lo.z());
    e.corner_m = std::max(e.corner_m, moved_by(corner));
  }
  return e;
}

}  // namespace

int run_surfaces(const SurfacesOptions& o) {
  json out{{"bench", "surfaces"}};
  test::TempDir dir;
  // 1. Rasterising: the LAS tiled (copies side by side) to raster_points, read once to warm
  // the page cache, then timed: decoding alone (the baseline) and the whole rasterising pass.
  {
    auto r = pointcloud::LasReader::open(o.las);
    if (!r) {
      std::fprintf(stderr, "livemap-bench: %s\n", r.error().message.c_str());
      return 1;
    }
    std::vector<pointcloud::LasPoint> base;
    if (auto st = r->for_each_chunk([&](std::span<const pointcloud::LasPoint> c) {
          base.insert(base.end(), c.begin(), c.end());
          return ok();
        });
        !st) {
      std::fprintf(stderr, "livemap-bench: %s\n", st.error().message.c_str());
      return 1;
    }
    const auto& h = r->header();
    const double w = h.max[0] - h.min[0] + 1, ht = h.max[1] - h.min[1] + 1;
    const std::size_t copies = std::max<std::size_t>(1, (o.raster_points + base.size() - 1) / base.size());
    const std::size_t side = static_cast<std::size_t>(std::ceil(std::sqrt(static_cast<double>(copies))));
    std::vector<pointcloud::LasPoint> big;
    big.reserve(copies * base.size());
    for (std::size_t k = 0; k < copies; ++k) {
      for (auto p : base) {
        p.x += static_cast<double>(k % side) * w;
        p.y += static_cast<double>(k / side) * ht;
        big.push_back(p);
      }
    }
    pointcloud::LasWriteOptions wo;
    wo.point_format = h.point_format <= 5 ? h.point_format : 3;
    for (int i = 0; i < 3; ++i) wo.scale[i] = h.scale[i], wo.offset[i] = h.offset[i];
    for (const auto& v : h.vlrs) {
      if (v.record_id == 2112) wo.wkt.assign(v.data.begin(), v.data.end());
    }
    while (!wo.wkt.empty() && wo.wkt.back() == '\0') wo.wkt.pop_back();
    const auto file = dir.path() / "tiled.las";
    if (auto st = pointcloud::write_las(file, big, wo); !st) {
      std::fprintf(stderr, "livemap-bench: %s\n", st.error().message.c_str());
      return 1;
    }
    big.clear();
    big.shrink_to_fit();
    auto tiled = pointcloud::LasReader::open(file);
    if (!tiled) {
      std::fprintf(stderr, "livemap-bench: %s\n", tiled.error().message.c_str());
      return 1;
    }
    auto transform = pointcloud::PointTransform::create(*tiled);
    if (!transform) {
      std::fprintf(stderr, "livemap-bench: %s\n", transform.error().message.c_str());
      return 1;
    }
    std::vector<pointcloud::LasPoint> chunk(65536);
    auto read_all = [&] {
      (void)tiled->rewind();
      uint64_t n = 0;
      double zsum = 0;
      for (;;) {
        auto k = tiled->read(chunk);
        if (!k || *k == 0) break;
        n += *k;
        zsum += chunk[0].z;
      }
      return std::make_pair(n, zsum);
    };
    (void)read_all();  // page cache
    double best_read = 1e30, best_raster = 1e30, best_binning = 1e30;
    uint64_t points = 0;
    for (int rep = 0; rep < o.repeats; ++rep) {
      auto t = Clock::now();
      points = read_all().first;
      best_read = std::min(best_read, since(t));
      t = Clock::now();
      pointcloud::RasterOptions ro;
      ro.cell_m = 1.0;
      auto g = pointcloud::rasterize(*tiled, *transform, ro);
      best_raster = std::min(best_raster, since(t));
      if (!g) {
        std::fprintf(stderr, "livemap-bench: %s\n", g.error().message.c_str());
        return 1;
      }
      best_binning = std::min(best_binning, g->seconds_binning);
    }
    const double pts = static_cast<double>(points);
    out["rasterize"] = {{"points", points}, {"file_mb", static_cast<double>(std::filesystem::file_size(file)) / 1e6},
                        {"decode_points_per_s", pts / best_read}, {"binning_points_per_s", pts / best_binning},
                        {"rasterize_points_per_s", pts / best_raster}, {"rasterize_vs_decode", best_read / best_raster},
                        {"threads", 1}};
    std::error_code ec;
    std::filesystem::remove(file, ec);
  }

  // 2. Known motions: the cloud moved by a random rigid motion (≤ max_deg, ≤ max_m) with
  // Gaussian noise on every coordinate, registered back.
  auto cloud = pointcloud::load_surface_points(o.las);
  if (!cloud) {
    std::fprintf(stderr, "livemap-bench: %s\n", cloud.error().message.c_str());
    return 1;
  }
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& p : cloud->points) centre += p;
  centre /= static_cast<double>(cloud->points.size());
  std::mt19937_64 rng(o.seed);
  TrialError worst;
  double worst_seconds = 0, total_seconds = 0;
  json trials = json::array();
  for (int k = 0; k < o.trials; ++k) {
    const Eigen::Matrix4d T = random_motion(rng, centre, o.max_deg, o.max_m);
    const auto test = moved(cloud->points, T, o.noise_m, rng);
    const auto t = Clock::now();
    auto reg = calib::register_clouds(cloud->points, test, {});
    const double s = since(t);
    if (!reg) {
      std::fprintf(stderr, "livemap-bench: %s\n", reg.error().message.c_str());
      return 1;
    }
    const TrialError e = residual(reg->test_to_reference, T, cloud->points);
    worst.rotation_deg = std::max(worst.rotation_deg, e.rotation_deg);
    worst.translation_m = std::max(worst.translation_m, e.translation_m);
    worst.corner_m = std::max(worst.corner_m, e.corner_m);
    worst_seconds = std::max(worst_seconds, s);
    total_seconds += s;
    const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
    trials.push_back({{"applied_deg", Eigen::AngleAxisd(R).angle() * 180 / M_PI},
                      {"applied_m", (R * centre + T.block<3, 1>(0, 3) - centre).norm()}, {"coarse", reg->coarse},
                      {"error_deg", e.rotation_deg}, {"error_m", e.translation_m}, {"error_corner_m", e.corner_m},
                      {"rmse_m", reg->rmse_m}, {"seconds", s}});
  }
  out["known_motion"] = {{"points", cloud->points.size()}, {"trials", o.trials}, {"max_deg", o.max_deg}, {"max_m", o.max_m},
                         {"noise_m", o.noise_m}, {"worst_error_deg", worst.rotation_deg}, {"worst_error_m", worst.translation_m},
                         {"worst_error_corner_m", worst.corner_m}, {"worst_seconds", worst_seconds},
                         {"mean_seconds", o.trials ? total_seconds / o.trials : 0.0}, {"per_trial", trials}};

  // 3. ICP on a million points: a real city surface (the DSM, sampled bilinearly on a grid
  // fine enough to give icp_points) moved by a known motion.
  if (!o.dsm.empty() && o.icp_points > 0) {
    auto dsm = geo::Dsm::load(o.dsm, config::SiteConfig{});
    if (!dsm) {
      std::fprintf(stderr, "livemap-bench: %s\n", dsm.error().message.c_str());
      return 1;
    }
    const double area = (dsm->width() - 1) * std::fabs(dsm->sx()) * (dsm->height() - 1) * std::fabs(dsm->sy());
    const double step = std::sqrt(area / static_cast<double>(o.icp_points));
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(o.icp_points + o.icp_points / 10);
    const Eigen::Vector2d a = dsm->site_from_grid(0, 0), b = dsm->site_from_grid(dsm->width() - 1, dsm->height() - 1);
    for (double y = std::min(a.y(), b.y()); y <= std::max(a.y(), b.y()); y += step) {
      for (double x = std::min(a.x(), b.x()); x <= std::max(a.x(), b.x()); x += step) {
        const double z = dsm->elevation(x, y);
        if (std::isfinite(z)) pts.emplace_back(x, y, z);
      }
    }
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : pts) c += p;
    c /= static_cast<double>(pts.size());
    const Eigen::Matrix4d T = random_motion(rng, c, o.max_deg, o.max_m);
    const auto test = moved(pts, T, o.noise_m, rng);
    const auto t = Clock::now();
    auto reg = calib::register_clouds(pts, test, {});
    const double s = since(t);
    if (!reg) {
      std::fprintf(stderr, "livemap-bench: %s\n", reg.error().message.c_str());
      return 1;
    }
    const TrialError e = residual(reg->test_to_reference, T, pts);
    out["icp_million"] = {{"points", pts.size()}, {"spacing_m", step}, {"seconds", s}, {"seconds_normals", reg->seconds_normals},
                          {"seconds_coarse", reg->seconds_coarse}, {"seconds_icp", reg->seconds_icp}, {"error_deg", e.rotation_deg},
                          {"error_m", e.translation_m}, {"coarse", reg->coarse}};
  }
  std::printf("%s\n", o.json ? out.dump().c_str() : out.dump(2).c_str());
  return 0;
}

}  // namespace livemap::bench
