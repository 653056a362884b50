#include "hub/scene/scene.hpp"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <gdal_priv.h>
#include <gdal_utils.h>
#include <ogr_spatialref.h>
#include <Eigen/QR>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace livemap::hub {

namespace {

constexpr double kMercatorHalf = 20037508.342789244;  // half the Web Mercator world, m
constexpr int kReliefTilePx = 256;

struct DatasetCloser {
  void operator()(GDALDatasetH d) const {
    if (d) GDALClose(d);
  }
};
using Dataset = std::unique_ptr<std::remove_pointer_t<GDALDatasetH>, DatasetCloser>;

template <typename Options, void (*Free)(Options*)>
struct OptionsDeleter {
  void operator()(Options* o) const { Free(o); }
};

float nan_f() { return std::numeric_limits<float>::quiet_NaN(); }

}  // namespace

// ---------------------------------------------------------------- terrain pyramid

Result<TerrainPyramid> TerrainPyramid::build(const geo::Dsm& dsm, int samples) {
  if (samples < 3 || (samples - 1) % 2 != 0) {
    return make_error(ErrorCode::kInvalidArgument, fmt::format("terrain tiles need an odd number of samples ≥ 3, not {}", samples));
  }
  TerrainPyramid p;
  p.samples_ = samples;
  const double w = (dsm.width() - 1) * std::fabs(dsm.sx()), h = (dsm.height() - 1) * std::fabs(dsm.sy());
  if (!(w > 0 && h > 0)) return make_error(ErrorCode::kInvalidArgument, "the DSM has fewer than 2 × 2 nodes");
  const double x_west = std::min(dsm.x0(), dsm.x0() + (dsm.width() - 1) * dsm.sx());
  const double y_north = std::max(dsm.y0(), dsm.y0() + (dsm.height() - 1) * dsm.sy());
  p.side_ = std::max(w, h);
  p.x_min_ = x_west;
  p.y_max_ = y_north;
  // The finest level: spacing at most the DSM's.
  int finest = 0;
  while (p.side_ / (static_cast<double>(1 << finest) * (samples - 1)) > dsm.spacing() * 1.0001 && finest < 12) ++finest;
  const uint64_t n_finest = (static_cast<uint64_t>(1) << finest) * static_cast<uint64_t>(samples - 1) + 1;
  if (n_finest * n_finest > 4 * geo::Dsm::kMaxNodes) {
    return make_error(ErrorCode::kOutOfRange, fmt::format("a terrain pyramid of {}² nodes is too large", n_finest));
  }
  p.grids_.resize(static_cast<std::size_t>(finest) + 1);
  Grid& top = p.grids_.back();
  top.n = static_cast<int>(n_finest);
  top.z.assign(n_finest * n_finest, nan_f());
  const double d = p.side_ / static_cast<double>(n_finest - 1);
  for (int j = 0; j < top.n; ++j) {
    const double y = y_north - j * d;
    for (int i = 0; i < top.n; ++i) {
      top.z[static_cast<std::size_t>(j) * n_finest + static_cast<std::size_t>(i)] = static_cast<float>(dsm.elevation(x_west + i * d, y));
    }
  }
  // Coarser levels: [1 2 1]/4 in each direction over the finer grid's nodes (holes left out),
  // keeping every other node, so a coarse node sits exactly on a fine one.
  static constexpr float kW[3] = {1.f, 2.f, 1.f};
  for (int level = finest - 1; level >= 0; --level) {
    const Grid& fine = p.grids_[static_cast<std::size_t>(level) + 1];
    Grid& coarse = p.grids_[static_cast<std::size_t>(level)];
    coarse.n = (fine.n - 1) / 2 + 1;
    coarse.z.assign(static_cast<std::size_t>(coarse.n) * static_cast<std::size_t>(coarse.n), nan_f());
    for (int j = 0; j < coarse.n; ++j) {
      for (int i = 0; i < coarse.n; ++i) {
        float sum = 0, wsum = 0;
        for (int dj = -1; dj <= 1; ++dj) {
          const int fj = 2 * j + dj;
          if (fj < 0 || fj >= fine.n) continue;
          for (int di = -1; di <= 1; ++di) {
            const int fi = 2 * i + di;
            if (fi < 0 || fi >= fine.n) continue;
            const float v = fine.z[static_cast<std::size_t>(fj) * static_cast<std::size_t>(fine.n) + static_cast<std::size_t>(fi)];
            if (std::isnan(v)) continue;
            const float wt = kW[di + 1] * kW[dj + 1];
            sum += wt * v;
            wsum += wt;
          }
        }
        if (wsum > 0) coarse.z[static_cast<std::size_t>(j) * static_cast<std::size_t>(coarse.n) + static_cast<std::size_t>(i)] = sum / wsum;
      }
    }
  }
  return p;
}

double TerrainPyramid::spacing(int level) const {
  return side_ / (static_cast<double>(1 << level) * (samples_ - 1));
}

float TerrainPyramid::at(int level, int col, int row) const {
  const Grid& g = grids_.at(static_cast<std::size_t>(level));
  return g.z.at(static_cast<std::size_t>(row) * static_cast<std::size_t>(g.n) + static_cast<std::size_t>(col));
}

std::optional<std::string> TerrainPyramid::tile(int level, int col, int row) const {
  if (level < 0 || level >= levels()) return std::nullopt;
  const int per_side = tiles_per_side(level);
  if (col < 0 || row < 0 || col >= per_side || row >= per_side) return std::nullopt;
  const Grid& g = grids_[static_cast<std::size_t>(level)];
  const std::size_t n = static_cast<std::size_t>(samples_);
  std::string out(n * n * sizeof(float), '\0');
  char* dst = out.data();
  static_assert(std::endian::native == std::endian::little, "terrain tiles are written as the machine's floats");
  for (std::size_t r = 0; r < n; ++r) {
    const std::size_t gj = static_cast<std::size_t>(row) * (n - 1) + r;
    const std::size_t gi = static_cast<std::size_t>(col) * (n - 1);
    std::memcpy(dst + r * n * sizeof(float), &g.z[gj * static_cast<std::size_t>(g.n) + gi], n * sizeof(float));
  }
  return out;
}

// ---------------------------------------------------------------- lon/lat affine

Result<LonLatAffine> fit_lonlat_to_site(const geometry::SiteProjection& projection, const Eigen::Vector4d& extent) {
  constexpr int kN = 9;
  Eigen::MatrixXd a(kN * kN, 3);
  Eigen::MatrixXd b(kN * kN, 2);
  std::vector<Eigen::Vector2d> lonlat(kN * kN);
  for (int j = 0; j < kN; ++j) {
    for (int i = 0; i < kN; ++i) {
      const Eigen::Vector2d site(extent[0] + (extent[2] - extent[0]) * i / (kN - 1), extent[1] + (extent[3] - extent[1]) * j / (kN - 1));
      auto ll = projection.to_lonlat(site);
      if (!ll) return std::move(ll).error().with_context("the site's extent in WGS84");
      lonlat[static_cast<std::size_t>(j * kN + i)] = *ll;
      b.row(j * kN + i) = site.transpose();
    }
  }
  // Centred on the first point, for conditioning; folded back into the constant.
  const Eigen::Vector2d c0 = lonlat[0];
  for (int k = 0; k < kN * kN; ++k) a.row(k) << lonlat[static_cast<std::size_t>(k)].x() - c0.x(), lonlat[static_cast<std::size_t>(k)].y() - c0.y(), 1.0;
  const Eigen::MatrixXd coef = a.colPivHouseholderQr().solve(b);  // 3 × 2
  LonLatAffine out;
  for (int r = 0; r < 2; ++r) {
    out.m(r, 0) = coef(0, r);
    out.m(r, 1) = coef(1, r);
    out.m(r, 2) = coef(2, r) - coef(0, r) * c0.x() - coef(1, r) * c0.y();
  }
  const Eigen::MatrixXd residual = a * coef - b;
  for (int k = 0; k < kN * kN; ++k) out.max_error_m = std::max(out.max_error_m, residual.row(k).norm());
  return out;
}

// ---------------------------------------------------------------- relief

struct Scene::Relief {
  Dataset rgba;            // the shaded, tinted surface in the site's CRS (4 bands, alpha last)
  double bounds[4] = {};   // its extent in Web Mercator: x_min, y_min, x_max, y_max
  std::mutex render_mu;    // GDAL datasets are not shared between threads
  mutable std::mutex cache_mu;
  std::size_t capacity = 4096;
  std::list<uint64_t> lru;  // most recent first
  std::unordered_map<uint64_t, std::pair<std::shared_ptr<const std::string>, std::list<uint64_t>::iterator>> cache;
};

namespace {

// The DSM as a GDAL dataset in its CRS (north-up; rows from north).
Result<Dataset> dsm_dataset(const geo::Dsm& dsm, const config::SiteConfig& site) {
  GDALAllRegister();
  GDALDriverH mem = GDALGetDriverByName("MEM");
  if (!mem) return make_error(ErrorCode::kInternal, "GDAL has no MEM driver");
  Dataset ds(GDALCreate(mem, "", dsm.width(), dsm.height(), 1, GDT_Float32, nullptr));
  if (!ds) return make_error(ErrorCode::kInternal, "GDAL could not make an in-memory DSM");
  const bool flip = dsm.sy() > 0;  // rows from south: write them north first
  const double sx = std::fabs(dsm.sx()), sy = std::fabs(dsm.sy());
  const double west = std::min(dsm.x0(), dsm.x0() + (dsm.width() - 1) * dsm.sx());
  const double north = std::max(dsm.y0(), dsm.y0() + (dsm.height() - 1) * dsm.sy());
  double gt[6] = {site.origin_in_crs[0] + west - sx / 2, sx, 0, site.origin_in_crs[1] + north + sy / 2, 0, -sy};
  GDALSetGeoTransform(ds.get(), gt);
  OGRSpatialReference srs;
  srs.importFromEPSG(site.crs_epsg);
  char* wkt = nullptr;
  srs.exportToWkt(&wkt);
  GDALSetProjection(ds.get(), wkt);
  CPLFree(wkt);
  std::vector<float> rows(static_cast<std::size_t>(dsm.width()) * static_cast<std::size_t>(dsm.height()));
  for (int j = 0; j < dsm.height(); ++j) {
    const int src_j = flip ? dsm.height() - 1 - j : j;
    for (int i = 0; i < dsm.width(); ++i) rows[static_cast<std::size_t>(j) * static_cast<std::size_t>(dsm.width()) + static_cast<std::size_t>(i)] = dsm.node(i, src_j);
  }
  GDALRasterBandH band = GDALGetRasterBand(ds.get(), 1);
  GDALSetRasterNoDataValue(band, std::numeric_limits<double>::quiet_NaN());
  if (GDALRasterIO(band, GF_Write, 0, 0, dsm.width(), dsm.height(), rows.data(), dsm.width(), dsm.height(), GDT_Float32, 0, 0) != CE_None) {
    return make_error(ErrorCode::kInternal, "GDAL could not fill the in-memory DSM");
  }
  return ds;
}

// Hypsometric tint × multidirectional hillshade (GDALDEMProcessing), as RGBA: the ground light,
// roofs darker with height, holes transparent.
Result<Dataset> shaded_relief(GDALDatasetH dsm_ds, const geo::Dsm& dsm) {
  const char* args[] = {"-of", "MEM", "-compute_edges", "-multidirectional", nullptr};
  std::unique_ptr<GDALDEMProcessingOptions, OptionsDeleter<GDALDEMProcessingOptions, GDALDEMProcessingOptionsFree>> opts(
      GDALDEMProcessingOptionsNew(const_cast<char**>(args), nullptr));
  int usage_error = 0;
  Dataset shade(GDALDEMProcessing("", dsm_ds, "hillshade", nullptr, opts.get(), &usage_error));
  if (!shade || usage_error) return make_error(ErrorCode::kInternal, "GDAL's hillshade failed on the DSM");
  const int w = GDALGetRasterXSize(dsm_ds), h = GDALGetRasterYSize(dsm_ds);
  std::vector<uint8_t> hs(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  std::vector<float> z(hs.size());
  if (GDALRasterIO(GDALGetRasterBand(shade.get(), 1), GF_Read, 0, 0, w, h, hs.data(), w, h, GDT_Byte, 0, 0) != CE_None ||
      GDALRasterIO(GDALGetRasterBand(dsm_ds, 1), GF_Read, 0, 0, w, h, z.data(), w, h, GDT_Float32, 0, 0) != CE_None) {
    return make_error(ErrorCode::kInternal, "GDAL could not read the hillshade");
  }
  Dataset out(GDALCreate(GDALGetDriverByName("MEM"), "", w, h, 4, GDT_Byte, nullptr));
  double gt[6];
  GDALGetGeoTransform(dsm_ds, gt);
  GDALSetGeoTransform(out.get(), gt);
  GDALSetProjection(out.get(), GDALGetProjectionRef(dsm_ds));
  GDALSetRasterColorInterpretation(GDALGetRasterBand(out.get(), 4), GCI_AlphaBand);
  const double lo = dsm.min_z(), span = std::max(1.0, dsm.max_z() - dsm.min_z());
  // Ground (#efeadf) to high roofs (#7d7f95), multiplied by the shade.
  static constexpr double kLow[3] = {239, 234, 223}, kHigh[3] = {125, 127, 149};
  std::vector<uint8_t> bands[4];
  for (auto& b : bands) b.resize(hs.size());
  for (std::size_t k = 0; k < hs.size(); ++k) {
    if (std::isnan(z[k])) continue;  // alpha 0
    const double t = std::clamp((z[k] - lo) / span, 0.0, 1.0);
    const double shade_f = 0.35 + 0.65 * (hs[k] == 0 ? 180 : hs[k]) / 255.0;
    for (int c = 0; c < 3; ++c) bands[c][k] = static_cast<uint8_t>(std::clamp((kLow[c] + (kHigh[c] - kLow[c]) * std::sqrt(t)) * shade_f, 0.0, 255.0));
    bands[3][k] = 255;
  }
  for (int c = 0; c < 4; ++c) {
    if (GDALRasterIO(GDALGetRasterBand(out.get(), c + 1), GF_Write, 0, 0, w, h, bands[c].data(), w, h, GDT_Byte, 0, 0) != CE_None) {
      return make_error(ErrorCode::kInternal, "GDAL could not write the relief");
    }
  }
  return out;
}

}  // namespace

Scene::~Scene() = default;

Result<std::unique_ptr<Scene>> Scene::create(const config::SceneConfig& config, const config::SiteConfig& site,
                                             const geometry::SiteProjection& projection, const Eigen::Vector4d& ground_extent) {
  std::unique_ptr<Scene> s(new Scene());
  s->truth_file_ = config.truth_file;
  const auto t0 = std::chrono::steady_clock::now();
  nlohmann::json meta{{"crs_epsg", site.crs_epsg}, {"origin", site.origin_in_crs}};
  Eigen::Vector4d extent = ground_extent;
  if (!config.dsm.empty()) {
    auto dsm = geo::Dsm::load(config.dsm, site);
    if (!dsm) return std::move(dsm).error().with_context("scene.dsm");
    auto pyramid = TerrainPyramid::build(*dsm, config.tile_samples);
    if (!pyramid) return std::move(pyramid).error().with_context("scene.dsm " + config.dsm.string());
    s->pyramid_ = std::move(*pyramid);
    const TerrainPyramid& p = *s->pyramid_;
    extent = {p.x_min(), p.y_max() - p.side(), p.x_min() + p.side(), p.y_max()};
    nlohmann::json spacing = nlohmann::json::array();
    for (int l = 0; l < p.levels(); ++l) spacing.push_back(std::round(p.spacing(l) * 1000.0) / 1000.0);
    const double west = std::min(dsm->x0(), dsm->x0() + (dsm->width() - 1) * dsm->sx());
    const double south = std::min(dsm->y0(), dsm->y0() + (dsm->height() - 1) * dsm->sy());
    const double east = west + (dsm->width() - 1) * std::fabs(dsm->sx()), north = south + (dsm->height() - 1) * std::fabs(dsm->sy());
    meta["available"] = true;
    meta["dsm"] = {{"extent_site", {west, south, east, north}}, {"spacing_m", dsm->spacing()}, {"z_min", dsm->min_z()},
                   {"z_max", dsm->max_z()}, {"holes", dsm->holes()}};
    meta["terrain"] = {{"url", "/api/v1/scene/terrain/{level}/{col}/{row}"},
                       {"format", "float32le"},
                       {"samples", p.samples()},
                       {"levels", p.levels()},
                       {"spacing_m", spacing},
                       {"extent_site", {extent[0], extent[1], extent[2], extent[3]}},
                       {"rows", "north to south"},
                       {"no_data", "NaN"}};
    // Relief: shaded once, warped per Web Mercator tile on request.
    auto dsm_ds = dsm_dataset(*dsm, site);
    if (!dsm_ds) return std::move(dsm_ds).error().with_context("scene.dsm relief");
    auto rgba = shaded_relief(dsm_ds->get(), *dsm);
    if (!rgba) return std::move(rgba).error().with_context("scene.dsm relief");
    s->relief_ = std::make_unique<Relief>();
    s->relief_->rgba = std::move(*rgba);
    s->relief_->capacity = static_cast<std::size_t>(config.relief_cache_tiles);
    auto to_mercator = geometry::CrsTransform::create(site.crs_epsg, 3857);
    if (!to_mercator) return std::move(to_mercator).error().with_context("scene relief: EPSG:3857");
    double b[4] = {1e300, 1e300, -1e300, -1e300};
    nlohmann::json lonlat_bounds;
    double lb[4] = {1e300, 1e300, -1e300, -1e300};
    for (int c = 0; c < 4; ++c) {
      const Eigen::Vector2d corner((c & 1) ? east : west, (c & 2) ? north : south);
      auto m = to_mercator->forward(Eigen::Vector2d(site.origin_in_crs[0] + corner.x(), site.origin_in_crs[1] + corner.y()));
      auto ll = projection.to_lonlat(corner);
      if (!m || !ll) return make_error(ErrorCode::kInvalidArgument, "scene.dsm: its corners do not project to WGS84");
      b[0] = std::min(b[0], m->x()); b[1] = std::min(b[1], m->y()); b[2] = std::max(b[2], m->x()); b[3] = std::max(b[3], m->y());
      lb[0] = std::min(lb[0], ll->x()); lb[1] = std::min(lb[1], ll->y()); lb[2] = std::max(lb[2], ll->x()); lb[3] = std::max(lb[3], ll->y());
    }
    std::copy(b, b + 4, s->relief_->bounds);
    // The deepest useful zoom: a tile pixel about half the DSM's spacing.
    const double lat = (lb[1] + lb[3]) / 2 * M_PI / 180;
    int max_zoom = 0;
    while (max_zoom < 22 && 2 * kMercatorHalf / (kReliefTilePx * std::ldexp(1.0, max_zoom)) * std::cos(lat) > dsm->spacing() / 2) ++max_zoom;
    meta["relief"] = {{"url", "/api/v1/scene/relief/{z}/{x}/{y}.png"}, {"bounds_lonlat", {lb[0], lb[1], lb[2], lb[3]}},
                      {"max_native_zoom", max_zoom}, {"tile_px", kReliefTilePx}};
  } else {
    meta["available"] = false;
    meta["ground_z"] = 0.0;
  }
  meta["extent_site"] = {extent[0], extent[1], extent[2], extent[3]};
  auto affine = fit_lonlat_to_site(projection, extent);
  if (!affine) return std::move(affine).error().with_context("scene");
  meta["lonlat_to_site"] = {{"matrix", {{affine->m(0, 0), affine->m(0, 1), affine->m(0, 2)}, {affine->m(1, 0), affine->m(1, 1), affine->m(1, 2)}}},
                            {"max_error_m", affine->max_error_m}};
  s->build_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  meta["build_ms"] = std::round(s->build_ms_ * 10.0) / 10.0;
  s->meta_ = std::move(meta);
  return s;
}

std::size_t Scene::relief_cached() const {
  if (!relief_) return 0;
  std::lock_guard lock(relief_->cache_mu);
  return relief_->cache.size();
}

Result<std::optional<std::shared_ptr<const std::string>>> Scene::relief_tile(int z, int x, int y) {
  if (!relief_) return std::optional<std::shared_ptr<const std::string>>{};
  if (z < 0 || z > 22) return make_error(ErrorCode::kInvalidArgument, fmt::format("zoom {} is outside 0..22", z));
  const int n = 1 << z;
  if (x < 0 || y < 0 || x >= n || y >= n) return make_error(ErrorCode::kInvalidArgument, fmt::format("tile {}/{}/{} does not exist", z, x, y));
  const double size = 2 * kMercatorHalf / n;
  const double x0 = -kMercatorHalf + x * size, x1 = x0 + size;
  const double y1 = kMercatorHalf - y * size, y0 = y1 - size;
  const double* b = relief_->bounds;
  if (x1 <= b[0] || x0 >= b[2] || y1 <= b[1] || y0 >= b[3]) return std::optional<std::shared_ptr<const std::string>>{};
  const uint64_t key = (static_cast<uint64_t>(z) << 58) | (static_cast<uint64_t>(x) << 29) | static_cast<uint64_t>(y);
  {
    std::lock_guard lock(relief_->cache_mu);
    if (auto it = relief_->cache.find(key); it != relief_->cache.end()) {
      relief_->lru.splice(relief_->lru.begin(), relief_->lru, it->second.second);
      return std::optional(it->second.first);
    }
  }
  std::vector<uint8_t> bgra(static_cast<std::size_t>(kReliefTilePx) * kReliefTilePx * 4);
  {
    std::lock_guard lock(relief_->render_mu);
    const std::string te[4] = {fmt::format("{:.6f}", x0), fmt::format("{:.6f}", y0), fmt::format("{:.6f}", x1), fmt::format("{:.6f}", y1)};
    const std::string px = std::to_string(kReliefTilePx);
    const char* args[] = {"-of", "MEM", "-t_srs", "EPSG:3857", "-te", te[0].c_str(), te[1].c_str(), te[2].c_str(), te[3].c_str(),
                          "-ts", px.c_str(), px.c_str(), "-r", "bilinear", "-wo", "INIT_DEST=0", nullptr};
    std::unique_ptr<GDALWarpAppOptions, OptionsDeleter<GDALWarpAppOptions, GDALWarpAppOptionsFree>> opts(
        GDALWarpAppOptionsNew(const_cast<char**>(args), nullptr));
    GDALDatasetH src = relief_->rgba.get();
    int usage_error = 0;
    Dataset tile(GDALWarp("", nullptr, 1, &src, opts.get(), &usage_error));
    if (!tile || usage_error) return make_error(ErrorCode::kInternal, fmt::format("GDAL could not warp relief tile {}/{}/{}", z, x, y));
    int band_map[4] = {3, 2, 1, 4};  // BGRA for OpenCV
    if (GDALDatasetRasterIO(tile.get(), GF_Read, 0, 0, kReliefTilePx, kReliefTilePx, bgra.data(), kReliefTilePx, kReliefTilePx,
                            GDT_Byte, 4, band_map, 4, 4 * kReliefTilePx, 1) != CE_None) {
      return make_error(ErrorCode::kInternal, "GDAL could not read a relief tile");
    }
  }
  std::vector<uint8_t> png;
  cv::imencode(".png", cv::Mat(kReliefTilePx, kReliefTilePx, CV_8UC4, bgra.data()), png);
  auto body = std::make_shared<const std::string>(png.begin(), png.end());
  std::lock_guard lock(relief_->cache_mu);
  if (auto it = relief_->cache.find(key); it != relief_->cache.end()) return std::optional(it->second.first);
  relief_->lru.push_front(key);
  relief_->cache.emplace(key, std::make_pair(body, relief_->lru.begin()));
  while (relief_->cache.size() > relief_->capacity) {
    relief_->cache.erase(relief_->lru.back());
    relief_->lru.pop_back();
  }
  return std::optional(std::shared_ptr<const std::string>(body));
}

}  // namespace livemap::hub
