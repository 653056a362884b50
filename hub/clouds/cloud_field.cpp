#include "hub/clouds/cloud_field.hpp"

#include "common/geometry/polygon.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>
#include <fmt/format.h>

namespace livemap::hub::clouds {
namespace {

double phi(double r) { return r > 1e-12 ? r * r * std::log(r) : 0.0; }

double median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  if (v.size() % 2 == 1) return *mid;
  return 0.5 * (*mid + *std::max_element(v.begin(), mid));
}

}  // namespace

Result<ThinPlateSpline> ThinPlateSpline::fit(const std::vector<DensitySample>& samples, const ThinPlateOptions& options) {
  if (samples.empty()) return make_error(ErrorCode::kInvalidArgument, "no cloud samples to interpolate");
  if (!(options.length_scale_m > 0) || !(options.smoothing >= 0)) {
    return make_error(ErrorCode::kInvalidArgument, "spline length scale must be positive and smoothing non-negative");
  }
  for (const auto& s : samples) {
    if (!s.position_m.allFinite() || !std::isfinite(s.density)) return make_error(ErrorCode::kInvalidArgument, "cloud sample is not finite");
  }
  ThinPlateSpline t;
  const int n = static_cast<int>(samples.size());
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& s : samples) mean += s.position_m;
  t.offset_ = mean / n;
  t.scale_ = 1.0 / options.length_scale_m;
  for (const auto& s : samples) t.centres_.push_back((s.position_m - t.offset_) * t.scale_);

  // Is there a plane to fit? Three points not on one line (the spread's smaller axis).
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (const auto& c : t.centres_) cov += c * c.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov / n);
  const int m = (n >= 3 && eig.eigenvalues()(0) > 1e-8) ? 3 : 1;

  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n + m, n + m);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n + m);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) a(i, j) = phi((t.centres_[static_cast<std::size_t>(i)] - t.centres_[static_cast<std::size_t>(j)]).norm());
    a(i, i) += n * options.smoothing;
    a(i, n) = a(n, i) = 1;
    if (m == 3) {
      a(i, n + 1) = a(n + 1, i) = t.centres_[static_cast<std::size_t>(i)].x();
      a(i, n + 2) = a(n + 2, i) = t.centres_[static_cast<std::size_t>(i)].y();
    }
    b(i) = samples[static_cast<std::size_t>(i)].density;
  }
  const Eigen::VectorXd x = a.fullPivLu().solve(b);
  if (!x.allFinite() || (a * x - b).norm() > 1e-6 * (1 + b.norm())) {
    return make_error(ErrorCode::kInvalidArgument, "cloud samples give a singular spline system (duplicate positions without smoothing?)");
  }
  t.w_ = x.head(n);
  t.c_(0) = x(n);
  if (m == 3) {
    t.c_(1) = x(n + 1);
    t.c_(2) = x(n + 2);
  }
  return t;
}

double ThinPlateSpline::operator()(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d q = (p - offset_) * scale_;
  double f = c_(0) + c_(1) * q.x() + c_(2) * q.y();
  for (std::size_t i = 0; i < centres_.size(); ++i) f += w_(static_cast<Eigen::Index>(i)) * phi((q - centres_[i]).norm());
  return f;
}

double Field::at(const Eigen::Vector2d& p) const {
  if (grid.width == 0 || grid.height == 0) return 0;
  const double fx = std::clamp((p.x() - grid.x0_m) / grid.cell_m - 0.5, 0.0, grid.width - 1.0);
  const double fy = std::clamp(grid.height - (p.y() - grid.y0_m) / grid.cell_m - 0.5, 0.0, grid.height - 1.0);
  const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
  const int x1 = std::min(x0 + 1, grid.width - 1), y1 = std::min(y0 + 1, grid.height - 1);
  const double ax = fx - x0, ay = fy - y0;
  auto v = [&](int x, int y) { return static_cast<double>(density[static_cast<std::size_t>(y) * grid.width + x]); };
  return (1 - ay) * ((1 - ax) * v(x0, y0) + ax * v(x1, y0)) + ay * ((1 - ax) * v(x0, y1) + ax * v(x1, y1));
}

std::optional<Eigen::Vector2d> common_velocity(const std::vector<SkyObservation>& observations) {
  std::vector<double> vx, vy;
  for (const auto& o : observations) {
    if (o.cloud_velocity_mps.x == 0 && o.cloud_velocity_mps.y == 0) continue;  // not measured
    vx.push_back(o.cloud_velocity_mps.x);
    vy.push_back(o.cloud_velocity_mps.y);
  }
  if (vx.empty()) return std::nullopt;
  return Eigen::Vector2d(median(vx), median(vy));
}

std::optional<Grid> grid_around(const std::vector<Eigen::Vector2d>& points, double margin_m, double cell_m, std::size_t max_cells) {
  if (points.empty() || !(cell_m > 0)) return std::nullopt;
  Eigen::Vector2d lo = points.front(), hi = points.front();
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  lo.array() -= margin_m;
  hi.array() += margin_m;
  Grid g;
  for (;;) {
    g.cell_m = cell_m;
    g.x0_m = std::floor(lo.x() / cell_m) * cell_m;
    g.y0_m = std::floor(lo.y() / cell_m) * cell_m;
    g.width = std::max(1, static_cast<int>(std::ceil((hi.x() - g.x0_m) / cell_m)));
    g.height = std::max(1, static_cast<int>(std::ceil((hi.y() - g.y0_m) / cell_m)));
    if (g.cells() <= max_cells) return g;
    cell_m *= 2;
  }
}

std::vector<DensitySample> advected_samples(const std::vector<SkyObservation>& observations, UtcTime t, const FieldOptions& options) {
  const auto v = common_velocity(observations).value_or(Eigen::Vector2d::Zero());
  std::vector<DensitySample> out;
  for (const auto& o : observations) {
    const UtcTime mid = o.window_start + o.window / 2;
    if (t - mid > options.max_age) continue;
    const double dt = std::chrono::duration<double>(t - mid).count();
    for (const auto& s : o.samples) {
      out.push_back({Eigen::Vector2d(s.position_in_site_m.x, s.position_in_site_m.y) + v * dt, std::clamp(s.density, 0.0, 1.0)});
    }
  }
  return out;
}

Result<Field> interpolate(const std::vector<SkyObservation>& observations, const Grid& grid, UtcTime t, const FieldOptions& options) {
  if (grid.width <= 0 || grid.height <= 0 || !(grid.cell_m > 0)) return make_error(ErrorCode::kInvalidArgument, "empty cloud grid");
  const std::vector<DensitySample> samples = advected_samples(observations, t, options);
  if (samples.empty()) return make_error(ErrorCode::kNotFound, "no sky observation recent enough to interpolate");
  auto spline = ThinPlateSpline::fit(samples, options.spline);
  if (!spline) return spline.error();
  Field f;
  f.t = t;
  f.grid = grid;
  f.samples = static_cast<int>(samples.size());
  for (const auto& o : observations) f.cameras += (t - (o.window_start + o.window / 2) <= options.max_age) ? 1 : 0;
  f.velocity_mps = common_velocity(observations).value_or(Eigen::Vector2d::Zero());
  f.density.resize(grid.cells());
  f.sd.resize(grid.cells());
  const auto& u = options.uncertainty;
  for (int row = 0; row < grid.height; ++row) {
    for (int col = 0; col < grid.width; ++col) {
      const Eigen::Vector2d p = grid.centre(col, row);
      double nearest = std::numeric_limits<double>::infinity();
      for (const auto& s : samples) nearest = std::min(nearest, (s.position_m - p).squaredNorm());
      // Exponential decorrelation with distance from the nearest sample: sample_sd on top of
      // a sample, prior_sd far away.
      const double rho = std::exp(-std::sqrt(nearest) / u.correlation_length_m);
      const double var = u.sample_sd * u.sample_sd * rho * rho + u.prior_sd * u.prior_sd * (1 - rho * rho);
      const std::size_t i = static_cast<std::size_t>(row) * grid.width + col;
      f.density[i] = static_cast<float>(std::clamp((*spline)(p), 0.0, 1.0));
      f.sd[i] = static_cast<float>(std::sqrt(var));
    }
  }
  return f;
}

DistrictCover district_cover(const Field& field, const District& district) {
  DistrictCover c;
  if (district.ring.size() < 3) return c;
  double sum = 0, sd = 0;
  for (int row = 0; row < field.grid.height; ++row) {
    for (int col = 0; col < field.grid.width; ++col) {
      if (!geo::point_in_polygon(field.grid.centre(col, row), district.ring)) continue;
      const std::size_t i = static_cast<std::size_t>(row) * field.grid.width + col;
      sum += field.density[i];
      sd += field.sd[i];
      ++c.cells;
    }
  }
  if (c.cells > 0) {
    c.cover = sum / c.cells;
    c.sd = sd / c.cells;
    return c;
  }
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  for (const auto& p : district.ring) centroid += p;
  centroid /= static_cast<double>(district.ring.size());
  c.cover = field.at(centroid);
  const double fx = std::clamp((centroid.x() - field.grid.x0_m) / field.grid.cell_m, 0.0, field.grid.width - 1.0);
  const double fy = std::clamp(field.grid.height - (centroid.y() - field.grid.y0_m) / field.grid.cell_m, 0.0, field.grid.height - 1.0);
  c.sd = field.sd[static_cast<std::size_t>(fy) * field.grid.width + static_cast<std::size_t>(fx)];
  return c;
}

}  // namespace livemap::hub::clouds
