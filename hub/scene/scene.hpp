// The site's surface for the map page (hub/scene/README.md): a pyramid of terrain tiles in the
// site frame for the 3D view, and shaded-relief map tiles (Web Mercator, PNG) for the 2D one,
// both from the site's DSM. No DSM: the ground plane z = 0 around what the hub knows.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "common/config/livemap_config.hpp"
#include "common/core/result.hpp"
#include "common/geometry/crs.hpp"
#include "common/geometry/dsm.hpp"

namespace livemap::hub {

// Terrain tiles. Level L covers the pyramid's square extent with 2^L × 2^L tiles of
// `samples` × `samples` heights; neighbouring tiles share their edge samples, so a mesh
// built from each meets the next without cracks. The finest level's spacing is at most the
// DSM's; each coarser one is the finer one smoothed ([1 2 1]/4) and decimated by 2.
class TerrainPyramid {
 public:
  static Result<TerrainPyramid> build(const geo::Dsm& dsm, int samples);

  int levels() const { return static_cast<int>(grids_.size()); }
  int samples() const { return samples_; }
  double side() const { return side_; }
  double x_min() const { return x_min_; }
  double y_max() const { return y_max_; }
  double spacing(int level) const;
  int tiles_per_side(int level) const { return 1 << level; }
  // A tile's heights: samples² little-endian float32, rows north to south, columns west to
  // east, site z (m), NaN where there is no data. Nullopt: no such tile.
  std::optional<std::string> tile(int level, int col, int row) const;
  // Height at a level's grid node (row 0: the north edge); for tests.
  float at(int level, int col, int row) const;

 private:
  struct Grid {
    int n = 0;  // nodes per side
    std::vector<float> z;
  };
  int samples_ = 65;
  double side_ = 0, x_min_ = 0, y_max_ = 0;
  std::vector<Grid> grids_;  // coarsest first
};

// The scene served under /api/v1/scene: its description, terrain tiles and relief tiles.
class Scene {
 public:
  // With a DSM (config.scene.dsm), or the ground plane over `ground_extent` (site frame
  // [x_min, y_min, x_max, y_max]; from the road graph and cameras) when there is none.
  static Result<std::unique_ptr<Scene>> create(const config::SceneConfig& config, const config::SiteConfig& site,
                                               const geometry::SiteProjection& projection,
                                               const Eigen::Vector4d& ground_extent);
  ~Scene();

  bool has_dsm() const { return pyramid_.has_value(); }
  const TerrainPyramid* pyramid() const { return pyramid_ ? &*pyramid_ : nullptr; }
  // GET /api/v1/scene.
  const nlohmann::json& meta() const { return meta_; }
  // A shaded-relief tile of the Web Mercator (XYZ) scheme as PNG; nullopt outside the DSM's
  // bounds or without a DSM. Rendered once, then cached (relief_cache_tiles, least recently used).
  Result<std::optional<std::shared_ptr<const std::string>>> relief_tile(int z, int x, int y);
  double build_ms() const { return build_ms_; }
  std::size_t relief_cached() const;
  // scene.truth_file: empty for a real site.
  const std::filesystem::path& truth_file() const { return truth_file_; }

  struct Relief;

 private:
  Scene() = default;
  std::optional<TerrainPyramid> pyramid_;
  nlohmann::json meta_;
  double build_ms_ = 0;
  std::filesystem::path truth_file_;
  std::unique_ptr<Relief> relief_;
};

// Least-squares affine map from WGS84 (longitude, latitude) to the site frame over an extent,
// for clients without PROJ: [[a, b, c], [d, e, f]] with x = a·lon + b·lat + c, y = d·lon +
// e·lat + f, and its largest error over a 9 × 9 grid of the extent.
struct LonLatAffine {
  Eigen::Matrix<double, 2, 3> m = Eigen::Matrix<double, 2, 3>::Zero();
  double max_error_m = 0;
};
Result<LonLatAffine> fit_lonlat_to_site(const geometry::SiteProjection& projection, const Eigen::Vector4d& extent);

}  // namespace livemap::hub
