#include "common/geometry/dsm.hpp"

#include "common/core/hash.hpp"

#include <algorithm>
#include <mutex>

#include <fmt/format.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>

namespace livemap::geo {
namespace {

void register_gdal() {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALAllRegister();
    CPLSetErrorHandler(CPLQuietErrorHandler);  // errors are read back with CPLGetLastErrorMsg
  });
}

struct DatasetCloser {
  void operator()(GDALDataset* d) const { GDALClose(d); }
};

}  // namespace

Result<Dsm> Dsm::load(const std::filesystem::path& file, const config::SiteConfig& site) {
  register_gdal();
  if (!std::filesystem::exists(file)) return make_error(ErrorCode::kNotFound, "DSM " + file.string() + " does not exist");
  std::unique_ptr<GDALDataset, DatasetCloser> ds(static_cast<GDALDataset*>(GDALOpen(file.c_str(), GA_ReadOnly)));
  if (!ds) {
    return make_error(ErrorCode::kCorrupt, fmt::format("DSM {} cannot be read as a raster: {}", file.string(), CPLGetLastErrorMsg()));
  }
  if (ds->GetRasterCount() < 1) return make_error(ErrorCode::kCorrupt, "DSM " + file.string() + " has no raster band");
  double gt[6];
  if (ds->GetGeoTransform(gt) != CE_None) {
    return make_error(ErrorCode::kCorrupt, "DSM " + file.string() + " has no geotransform (is it georeferenced?)");
  }
  if (gt[2] != 0 || gt[4] != 0) {
    return make_error(ErrorCode::kInvalidArgument,
                      "DSM " + file.string() + " is rotated; warp it north-up first (livemap-calib dsm-tile does)");
  }
  Dsm d;
  if (const OGRSpatialReference* srs = ds->GetSpatialRef()) {
    OGRSpatialReference copy(*srs);
    copy.AutoIdentifyEPSG();
    const char* code = copy.GetAuthorityCode(nullptr);
    if (code) d.epsg_ = std::atoi(code);
  }
  if (d.epsg_ != 0 && site.crs_epsg != 0 && d.epsg_ != site.crs_epsg) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("DSM {} is in EPSG:{} but the site is in EPSG:{}; reproject it with livemap-calib dsm-tile",
                                  file.string(), d.epsg_, site.crs_epsg));
  }
  d.width_ = ds->GetRasterXSize();
  d.height_ = ds->GetRasterYSize();
  if (d.width_ < 2 || d.height_ < 2) return make_error(ErrorCode::kCorrupt, "DSM " + file.string() + " is smaller than 2x2");
  // The grid is held in memory as float: a header's claimed size is checked before anything
  // is allocated for it.
  if (static_cast<uint64_t>(d.width_) * static_cast<uint64_t>(d.height_) > Dsm::kMaxNodes) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("DSM {} is {} x {} nodes, more than the {} a unit holds in memory; crop it to the camera's view "
                                  "with livemap-calib dsm-tile",
                                  file.string(), d.width_, d.height_, Dsm::kMaxNodes));
  }
  GDALRasterBand* band = ds->GetRasterBand(1);
  d.z_.resize(static_cast<std::size_t>(d.width_) * static_cast<std::size_t>(d.height_));
  if (band->RasterIO(GF_Read, 0, 0, d.width_, d.height_, d.z_.data(), d.width_, d.height_, GDT_Float32, 0, 0) != CE_None) {
    return make_error(ErrorCode::kCorrupt, fmt::format("DSM {}: reading band 1 failed: {}", file.string(), CPLGetLastErrorMsg()));
  }
  int has_nodata = 0;
  const double nodata = band->GetNoDataValue(&has_nodata);
  const double origin_e = site.origin_in_crs.size() == 3 ? site.origin_in_crs[0] : 0;
  const double origin_n = site.origin_in_crs.size() == 3 ? site.origin_in_crs[1] : 0;
  const double origin_h = site.origin_in_crs.size() == 3 ? site.origin_in_crs[2] : 0;
  for (float& v : d.z_) {
    if ((has_nodata && static_cast<double>(v) == nodata) || !std::isfinite(v) || v < -1000.f || v > 10000.f) {
      v = std::numeric_limits<float>::quiet_NaN();
    } else {
      v = static_cast<float>(v - origin_h);
    }
  }
  // Nodes are pixel centres.
  d.sx_ = gt[1];
  d.sy_ = gt[5];
  d.x0_ = gt[0] + 0.5 * gt[1] - origin_e;
  d.y0_ = gt[3] + 0.5 * gt[5] - origin_n;
  if (auto st = d.finish(); !st) return std::move(st).error().with_context("DSM " + file.string());
  return d;
}

Result<Dsm> Dsm::from_grid(int width, int height, double x0, double y0, double sx, double sy, std::vector<float> z) {
  if (width < 2 || height < 2) return make_error(ErrorCode::kInvalidArgument, "grid smaller than 2x2");
  if (z.size() != static_cast<std::size_t>(width) * static_cast<std::size_t>(height)) {
    return make_error(ErrorCode::kInvalidArgument, "grid values do not match its size");
  }
  if (sx == 0 || sy == 0 || !std::isfinite(sx) || !std::isfinite(sy)) return make_error(ErrorCode::kInvalidArgument, "zero grid spacing");
  Dsm d;
  d.width_ = width;
  d.height_ = height;
  d.x0_ = x0;
  d.y0_ = y0;
  d.sx_ = sx;
  d.sy_ = sy;
  d.z_ = std::move(z);
  if (auto st = d.finish(); !st) return std::move(st).error();
  return d;
}

Status Dsm::finish() {
  min_z_ = std::numeric_limits<double>::infinity();
  max_z_ = -std::numeric_limits<double>::infinity();
  holes_ = 0;
  for (float v : z_) {
    if (std::isnan(v)) {
      ++holes_;
      continue;
    }
    min_z_ = std::min(min_z_, static_cast<double>(v));
    max_z_ = std::max(max_z_, static_cast<double>(v));
  }
  if (holes_ == z_.size()) return make_error(ErrorCode::kCorrupt, "has no valid elevation");
  return ok();
}

double Dsm::elevation_grid(double gx, double gy) const {
  if (!(gx >= 0 && gy >= 0 && gx <= width_ - 1 && gy <= height_ - 1)) return std::numeric_limits<double>::quiet_NaN();
  const int i = std::min(static_cast<int>(gx), width_ - 2);
  const int j = std::min(static_cast<int>(gy), height_ - 2);
  const double u = gx - i, v = gy - j;
  const double z00 = node(i, j), z10 = node(i + 1, j), z01 = node(i, j + 1), z11 = node(i + 1, j + 1);
  return z00 * (1 - u) * (1 - v) + z10 * u * (1 - v) + z01 * (1 - u) * v + z11 * u * v;
}

double Dsm::elevation(double x, double y) const {
  const Eigen::Vector2d g = grid_from_site(x, y);
  return elevation_grid(g.x(), g.y());
}

uint64_t Dsm::content_hash() const {
  Fnv1a h;
  h.add(width_).add(height_).add(x0_).add(y0_).add(sx_).add(sy_);
  h.add(z_.data(), z_.size() * sizeof(float));
  return h.value();
}

}  // namespace livemap::geo
