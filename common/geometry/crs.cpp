#include "common/geometry/crs.hpp"

#include <cmath>

#include <fmt/format.h>
#include <proj.h>

namespace livemap::geometry {

struct CrsTransform::Impl {
  int from = 0, to = 0;
  PJ_CONTEXT* ctx = nullptr;
  PJ* pj = nullptr;
  std::mutex mu;
  ~Impl() {
    if (pj) proj_destroy(pj);
    if (ctx) proj_context_destroy(ctx);
  }
  Result<Eigen::Vector2d> run(const Eigen::Vector2d& p, PJ_DIRECTION dir) {
    std::lock_guard lock(mu);
    const PJ_COORD c = proj_trans(pj, dir, proj_coord(p.x(), p.y(), 0, 0));
    if (!std::isfinite(c.xy.x) || !std::isfinite(c.xy.y) || std::fabs(c.xy.x) > 1e30) {
      return make_error(ErrorCode::kInvalidArgument,
                        fmt::format("({}, {}) cannot be transformed from EPSG:{} to EPSG:{}", p.x(), p.y(),
                                    dir == PJ_FWD ? from : to, dir == PJ_FWD ? to : from));
    }
    return Eigen::Vector2d(c.xy.x, c.xy.y);
  }
};

Result<CrsTransform> CrsTransform::create(int from_epsg, int to_epsg) {
  auto impl = std::make_shared<Impl>();
  impl->from = from_epsg;
  impl->to = to_epsg;
  impl->ctx = proj_context_create();
  PJ* raw = proj_create_crs_to_crs(impl->ctx, ("EPSG:" + std::to_string(from_epsg)).c_str(),
                                   ("EPSG:" + std::to_string(to_epsg)).c_str(), nullptr);
  if (!raw) {
    return make_error(ErrorCode::kInvalidArgument,
                      fmt::format("PROJ knows no transformation from EPSG:{} to EPSG:{}", from_epsg, to_epsg));
  }
  impl->pj = proj_normalize_for_visualization(impl->ctx, raw);
  proj_destroy(raw);
  if (!impl->pj) return make_error(ErrorCode::kInvalidArgument, fmt::format("PROJ cannot normalise EPSG:{} axes", from_epsg));
  return CrsTransform(std::move(impl));
}

Result<Eigen::Vector2d> CrsTransform::forward(const Eigen::Vector2d& p) const { return impl_->run(p, PJ_FWD); }
Result<Eigen::Vector2d> CrsTransform::inverse(const Eigen::Vector2d& p) const { return impl_->run(p, PJ_INV); }
int CrsTransform::from_epsg() const { return impl_->from; }
int CrsTransform::to_epsg() const { return impl_->to; }

Result<SiteProjection> SiteProjection::create(const config::SiteConfig& site) {
  if (site.origin_in_crs.size() < 2) return make_error(ErrorCode::kInvalidArgument, "site.origin needs east and north");
  auto t = CrsTransform::create(site.crs_epsg, 4326);
  if (!t) return std::move(t).error().with_context("site.crs_epsg");
  return SiteProjection(std::move(*t), Eigen::Vector2d(site.origin_in_crs[0], site.origin_in_crs[1]));
}

Result<Eigen::Vector2d> SiteProjection::to_lonlat(const Eigen::Vector2d& site) const {
  return crs_to_wgs84_.forward(site + origin_);
}

Result<Eigen::Vector2d> SiteProjection::to_site(const Eigen::Vector2d& lonlat) const {
  auto crs = crs_to_wgs84_.inverse(lonlat);
  if (!crs) return std::move(crs).error();
  return Eigen::Vector2d(*crs - origin_);
}

}  // namespace livemap::geometry
