// The cloud field between sky cameras (seed 000 §5.4.2): density samples from every sky
// camera, placed on the cloud-base plane in the site frame, are interpolated by a thin-plate
// radial basis function with a degree-one polynomial (the seed's eq. 3 with the 2-D
// thin-plate basis φ(r) = r² log r; the seed's printed basis r² spans only quadratics and
// makes the system singular beyond six points), regularised so noisy samples are smoothed
// rather than fitted exactly, and advected between updates by the measured cloud motion.
// Pure: no I/O, no clocks.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/core/result.hpp"
#include "common/core/time.hpp"
#include "common/records/records.hpp"

namespace livemap::hub::clouds {

struct DensitySample {
  Eigen::Vector2d position_m;  // site frame
  double density = 0;          // 0..1
};

struct ThinPlateOptions {
  double smoothing = 0.05;     // λ: 0 interpolates exactly; larger trades fit for smoothness
  double length_scale_m = 1000;  // coordinates are divided by this before the basis (conditioning)
};

// f(x) = Σ wᵢ φ(|x − xᵢ|) + c₀ + c₁ x + c₂ y, with (K + n λ I) w + P c = d, Pᵀ w = 0.
// With fewer than three samples not on one line, the polynomial part is a constant only.
class ThinPlateSpline {
 public:
  static Result<ThinPlateSpline> fit(const std::vector<DensitySample>& samples, const ThinPlateOptions& options);
  double operator()(const Eigen::Vector2d& p) const;

 private:
  std::vector<Eigen::Vector2d> centres_;  // scaled
  Eigen::VectorXd w_;
  Eigen::Vector3d c_ = Eigen::Vector3d::Zero();
  Eigen::Vector2d offset_ = Eigen::Vector2d::Zero();
  double scale_ = 1;
};

// A north-up grid over the site frame: cell (col, row) has its centre at
// (x0 + (col + ½)·cell, y0 + (height − row − ½)·cell), so row 0 is the northernmost.
struct Grid {
  double x0_m = 0, y0_m = 0, cell_m = 250;
  int width = 0, height = 0;
  Eigen::Vector2d centre(int col, int row) const {
    return {x0_m + (col + 0.5) * cell_m, y0_m + (height - row - 0.5) * cell_m};
  }
  std::size_t cells() const { return static_cast<std::size_t>(width) * static_cast<std::size_t>(height); }
};

struct UncertaintyOptions {
  double sample_sd = 0.1;       // standard deviation of a sample's density (classification, sector mixing)
  double prior_sd = 0.4;        // far from every camera: about the spread of cloud cover itself
  double correlation_length_m = 4000;  // cloud cover decorrelates over this distance
};

struct Field {
  UtcTime t;
  Grid grid;
  std::vector<float> density;  // row-major, 0..1
  std::vector<float> sd;       // standard deviation, grows with distance from the nearest sample
  int cameras = 0;
  int samples = 0;
  Eigen::Vector2d velocity_mps = Eigen::Vector2d::Zero();
  double at(const Eigen::Vector2d& p) const;  // bilinear in the grid, clamped to its edge
};

struct FieldOptions {
  ThinPlateOptions spline;
  UncertaintyOptions uncertainty;
  Duration max_age = std::chrono::minutes(30);  // older observations are left out
};


// The common cloud motion: the median over cameras that measured one (a zenith "anchor"
// camera in the seed's set-up is the case of one camera); nullopt if none did.
std::optional<Eigen::Vector2d> common_velocity(const std::vector<SkyObservation>& observations);

// The grid that covers `samples` with `margin_m` around them, at `cell_m`, snapped to cell
// multiples; nullopt without samples. At most max_cells cells (the cell grows to fit).
std::optional<Grid> grid_around(const std::vector<Eigen::Vector2d>& points, double margin_m, double cell_m, std::size_t max_cells = 250'000);

// Interpolates the observations (each camera's latest) at time `t`: every sample is moved by
// the common velocity from its window's middle to `t`, then the spline is fitted and the grid
// filled. Observations older than options.max_age are ignored. Fails without samples.
Result<Field> interpolate(const std::vector<SkyObservation>& observations, const Grid& grid, UtcTime t, const FieldOptions& options);

// The samples interpolate() would use (advected to t), for tests and diagnostics.
std::vector<DensitySample> advected_samples(const std::vector<SkyObservation>& observations, UtcTime t, const FieldOptions& options);

// A district: a polygon in the site frame.
struct District {
  std::string id;
  std::string name;
  std::vector<Eigen::Vector2d> ring;
};

struct DistrictCover {
  double cover = 0;  // mean density of the grid cells inside
  double sd = 0;     // mean sd of those cells
  int cells = 0;     // 0: the district is smaller than a cell; its centroid's value is used
};
DistrictCover district_cover(const Field& field, const District& district);

}  // namespace livemap::hub::clouds
