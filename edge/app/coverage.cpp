#include "edge/app/coverage.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "common/core/hash.hpp"
#include "common/geometry/polygon.hpp"

namespace livemap::edge {
namespace {

constexpr double kDeg = 180.0 / M_PI;

// Whether the table's entry at (u, v) is a usable surface point.
const geo::LutEntry* usable(const geo::GeoLut& lut, int u, int v) {
  const geo::LutEntry& e = lut.entry(u, v);
  return std::isfinite(e.x) && std::isfinite(e.y) ? &e : nullptr;
}

// How tall a standing person at the ground point is in the image, in pixels: through the
// pose where there is one, else from the ground sampling distance along the image row (a
// person's image scale is the across-track scale at their feet).
double person_px(const Georeferencing& g, const geo::LutEntry& e, const geo::LutEntry& across, int stride, double height_m) {
  if (g.has_pose) {
    const Eigen::Vector3d foot(e.x, e.y, e.z);
    const auto a = g.camera.project(foot);
    const auto b = g.camera.project(foot + Eigen::Vector3d(0, 0, height_m));
    if (!a || !b) return 0;
    return (*a - *b).norm();
  }
  const double mpp = std::hypot(across.x - e.x, across.y - e.y) / stride;
  return mpp > 0 ? height_m / mpp : 0;
}

}  // namespace

GroundCoverage ground_coverage(const Georeferencing& g, const CoverageOptions& o) {
  GroundCoverage out;
  const geo::GeoLut& lut = g.lut;
  const int s = std::max(1, o.stride_px);
  if (lut.width() <= s || lut.height() <= s) return out;
  // The quads of neighbouring samples that lie on one surface patch and are close enough.
  std::vector<std::array<Eigen::Vector2d, 4>> quads;
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (int v = 0; v + s < lut.height(); v += s) {
    for (int u = 0; u + s < lut.width(); u += s) {
      const geo::LutEntry* c[4] = {usable(lut, u, v), usable(lut, u + s, v), usable(lut, u + s, v + s), usable(lut, u, v + s)};
      if (!c[0] || !c[1] || !c[2] || !c[3]) continue;
      ++out.quads;
      float rmin = c[0]->range, rmax = c[0]->range;
      for (const auto* e : c) {
        rmin = std::min(rmin, e->range);
        rmax = std::max(rmax, e->range);
      }
      if (!(rmin > 0) || rmax > 1.1f * rmin) {  // a depth edge: two surfaces, not one patch
        ++out.quads_depth_edge;
        continue;
      }
      // The quad's far corner decides: a person there is the smallest in the quad.
      // Corners 0-1 and 3-2 share an image row, so corner k's neighbour along the row is k ^ 1.
      int far = 0;
      for (int k = 1; k < 4; ++k) far = c[k]->range > c[far]->range ? k : far;
      if (person_px(g, *c[far], *c[far ^ 1], s, o.person_height_m) < o.min_person_px) {
        ++out.quads_too_small;
        continue;
      }
      std::array<Eigen::Vector2d, 4> q;
      for (int k = 0; k < 4; ++k) {
        q[static_cast<std::size_t>(k)] = {c[k]->x, c[k]->y};
        lo = lo.cwiseMin(q[static_cast<std::size_t>(k)]);
        hi = hi.cwiseMax(q[static_cast<std::size_t>(k)]);
      }
      quads.push_back(q);
    }
  }
  if (quads.empty()) return out;
  const double extent = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const double cell = std::max(0.1, extent / (o.max_grid_cells - 4));
  const Eigen::Vector2d origin = lo - Eigen::Vector2d::Constant(2 * cell);
  const int cols = static_cast<int>(std::ceil((hi.x() - origin.x()) / cell)) + 3;
  const int rows = static_cast<int>(std::ceil((hi.y() - origin.y()) / cell)) + 3;
  cv::Mat mask = cv::Mat::zeros(rows, cols, CV_8U);
  constexpr int kShift = 4;  // sub-cell vertex precision
  for (const auto& q : quads) {
    cv::Point pts[4];
    for (std::size_t k = 0; k < 4; ++k) {
      pts[k] = cv::Point(static_cast<int>(std::lround((q[k].x() - origin.x()) / cell * (1 << kShift))),
                         static_cast<int>(std::lround((q[k].y() - origin.y()) / cell * (1 << kShift))));
    }
    cv::fillConvexPoly(mask, pts, 4, cv::Scalar(255), cv::LINE_8, kShift);
  }
  // Close the hairline gaps between quads that rounding leaves.
  cv::morphologyEx(mask, mask, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  out.filled_area_m2 = cv::countNonZero(mask) * cell * cell;
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
  if (contours.empty()) return out;
  const auto largest = std::max_element(contours.begin(), contours.end(),
                                        [](const auto& a, const auto& b) { return cv::contourArea(a) < cv::contourArea(b); });
  std::vector<cv::Point> ring = *largest;
  for (double eps = 0.5; ring.size() > o.max_points || eps == 0.5; eps *= 1.5) {
    cv::approxPolyDP(*largest, ring, eps, true);
    if (eps > 1e6) break;
  }
  if (ring.size() < 3) return out;
  std::vector<Eigen::Vector2d> site;
  site.reserve(ring.size());
  for (const cv::Point& p : ring) site.emplace_back(origin.x() + (p.x + 0.5) * cell, origin.y() + (p.y + 0.5) * cell);
  if (geo::signed_area(site) < 0) std::reverse(site.begin(), site.end());
  out.area_m2 = geo::signed_area(site);
  for (const auto& p : site) out.ring.push_back({p.x(), p.y()});
  return out;
}

CameraPose pose_angles(const geo::CameraModel& camera) {
  const Eigen::Matrix3d site_from_cam = camera.cam_from_site().rotation.transpose();
  const Eigen::Vector3d d = site_from_cam.col(2);      // optical axis
  const Eigen::Vector3d right = site_from_cam.col(0);  // image x
  CameraPose p;
  const Eigen::Vector3d c = camera.centre_in_site();
  p.position_in_site_m = {c.x(), c.y(), c.z()};
  p.yaw_deg = std::fmod(std::atan2(d.x(), d.y()) * kDeg + 360.0, 360.0);
  p.pitch_deg = std::atan2(d.z(), std::hypot(d.x(), d.y())) * kDeg;
  // Roll: the image x axis against the level right-hand direction (axis x up). Looking
  // straight up or down there is no level direction; the roll is then 0.
  const Eigen::Vector3d level = d.cross(Eigen::Vector3d::UnitZ());
  if (level.norm() > 1e-9) {
    const Eigen::Vector3d r0 = level.normalized();
    const Eigen::Vector3d u0 = r0.cross(d).normalized();
    p.roll_deg = std::atan2(-right.dot(u0), right.dot(r0)) * kDeg;
  }
  return p;
}

CameraInfo make_camera_info(const std::string& camera_id, const Georeferencing* g, const GroundCoverage& coverage, int width_px,
                            int height_px, double fps, UtcTime now) {
  CameraInfo info;
  info.camera_id = camera_id;
  info.t_sent = now;
  info.width_px = width_px;
  info.height_px = height_px;
  info.fps = fps;
  info.coverage_in_site_m = coverage.ring;
  info.coverage_area_m2 = coverage.area_m2;
  Fnv1a h;
  h.add(width_px).add(height_px);
  if (g && g->has_pose) {
    info.pose = pose_angles(g->camera);
    const geo::CameraModel& cam = g->camera;
    const double w = cam.width(), ht = cam.height();
    auto angle = [&](Eigen::Vector2d a, Eigen::Vector2d b) {
      const double c = std::clamp(cam.ray_through(a).direction.dot(cam.ray_through(b).direction), -1.0, 1.0);
      return std::acos(c) * kDeg;
    };
    // Across the middle row and column, edge to edge (pixel centres at integers).
    info.hfov_deg = angle({-0.5, (ht - 1) / 2}, {w - 0.5, (ht - 1) / 2});
    info.vfov_deg = angle({(w - 1) / 2, -0.5}, {(w - 1) / 2, ht - 0.5});
    const CameraPose& p = *info.pose;
    for (double v : {p.position_in_site_m.x, p.position_in_site_m.y, p.position_in_site_m.z, p.yaw_deg, p.pitch_deg, p.roll_deg,
                     info.hfov_deg, info.vfov_deg}) {
      h.add(std::lround(v * 1000));
    }
  } else if (g) {
    for (int i = 0; i < 9; ++i) h.add(g->ground_from_image(i / 3, i % 3));
  }
  for (const Vec2& q : coverage.ring) h.add(std::lround(q.x * 1000)).add(std::lround(q.y * 1000));
  info.geometry_hash = h.value();
  return info;
}

}  // namespace livemap::edge
