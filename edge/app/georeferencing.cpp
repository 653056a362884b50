#include "edge/app/georeferencing.hpp"

#include <chrono>
#include <cmath>

#include <fmt/format.h>

namespace livemap::edge {

Result<std::unique_ptr<Georeferencing>> prepare_georeferencing(const config::CameraConfig& c, const log::Logger& log) {
  auto g = std::make_unique<Georeferencing>();
  if (c.cam_from_site.rotation.size() != 9) {
    // Calibrated by a ground homography only: no rays, the table maps pixels to the plane.
    Eigen::Matrix3d h;
    for (int i = 0; i < 9; ++i) h(i / 3, i % 3) = c.ground_from_image[static_cast<std::size_t>(i)];
    g->has_pose = false;
    g->ground_from_image = h;
    g->lut = geo::GeoLut::from_homography(c.image.width, c.image.height, h);
    log->info("georeferencing table {}x{} from the ground homography: {:.1f}% of pixels on the ground (no pose: no "
              "object heights)", g->lut.width(), g->lut.height(),
              100.0 * static_cast<double>(g->lut.valid_count()) / (static_cast<double>(g->lut.width()) * g->lut.height()));
    return g;
  }
  auto cam = geo::CameraModel::from_config(c);
  if (!cam) return std::move(cam).error();
  g->camera = *cam;
  uint64_t surface_hash = 0x67726f756e64ULL;  // "ground": the plane z = 0
  if (!c.dsm.empty()) {
    auto dsm = geo::Dsm::load(c.dsm, c.site);
    if (!dsm) return std::move(dsm).error().with_context("camera " + c.id);
    g->dsm = std::make_unique<geo::Dsm>(std::move(*dsm));
    g->caster = std::make_unique<geo::RayCaster>(*g->dsm);
    surface_hash = g->dsm->content_hash();
  }
  const double range = c.georef.max_range_m;
  const geo::RayCaster* caster = g->caster.get();
  const geo::SurfaceCast cast = [caster, range](std::span<const geo::Ray> rays, std::span<geo::CastResult> out) {
    if (caster) {
      caster->cast_bundle(rays, range, out);
    } else {
      for (std::size_t k = 0; k < rays.size(); ++k) out[k] = geo::cast_plane(rays[k], 0.0, range);
    }
  };
  const uint64_t key = geo::GeoLut::cache_key(g->camera, surface_hash, range);
  const auto t0 = std::chrono::steady_clock::now();
  if (c.georef.cache_dir.empty()) {
    g->lut = geo::GeoLut::build(g->camera, cast, c.georef.threads);
  } else {
    const auto file = c.georef.cache_dir / fmt::format("lut-{}-{:016x}.bin", c.id, key);
    auto lut = geo::GeoLut::load_or_build(file, key, g->camera, cast, c.georef.threads, &g->from_cache);
    if (!lut) return std::move(lut).error();
    g->lut = std::move(*lut);
  }
  g->build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  log->info("georeferencing table {}x{} {} in {:.0f} ms: {:.1f}% of pixels meet the {} within {:.0f} m", g->lut.width(),
            g->lut.height(), g->from_cache ? "loaded from cache" : "built", g->build_ms,
            100.0 * static_cast<double>(g->lut.valid_count()) / (static_cast<double>(g->lut.width()) * g->lut.height()),
            g->dsm ? "DSM" : "ground plane", range);
  return g;
}

std::optional<Eigen::Vector2d> Georeferencing::pixel_of(const Eigen::Vector2d& p) const {
  std::optional<Eigen::Vector2d> px;
  if (has_pose) {
    // On the ground plane, or on the DSM's surface under the point.
    double z = dsm ? dsm->elevation(p.x(), p.y()) : 0;
    if (!std::isfinite(z)) z = 0;
    px = camera.project({p.x(), p.y(), z});
  } else {
    const Eigen::Vector3d q = ground_from_image.inverse() * Eigen::Vector3d(p.x(), p.y(), 1);
    if (std::abs(q.z()) > 1e-12) px = Eigen::Vector2d(q.x() / q.z(), q.y() / q.z());
  }
  if (!px || px->x() < 0 || px->y() < 0 || px->x() > lut.width() - 1 || px->y() > lut.height() - 1) return std::nullopt;
  const auto seen = lut.lookup(px->x(), px->y());
  if (!seen) return std::nullopt;
  const double range = has_pose ? (camera.centre_in_site().head<2>() - p).norm() : 0;
  if ((seen->head<2>() - p).norm() > std::max(0.5, 0.05 * range)) return std::nullopt;
  return px;
}

}  // namespace livemap::edge
