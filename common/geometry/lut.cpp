#include "common/geometry/lut.hpp"

#include "common/core/hash.hpp"

#include <atomic>
#include <cmath>
#include <cstring>
#include <fstream>
#include <thread>

#include <fmt/format.h>

namespace livemap::geo {
namespace {

constexpr char kMagic[8] = {'L', 'M', 'G', 'E', 'O', 'L', 'U', 'T'};
constexpr uint32_t kFormatVersion = 1;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

struct Header {
  char magic[8];
  uint32_t version;
  int32_t width;
  int32_t height;
  uint32_t reserved;
  uint64_t key;
};

}  // namespace

SurfaceCast each_ray(RayCast cast) {
  return [cast = std::move(cast)](std::span<const Ray> rays, std::span<CastResult> out) {
    for (std::size_t k = 0; k < rays.size() && k < out.size(); ++k) out[k] = cast(rays[k]);
  };
}

GeoLut GeoLut::build(const CameraModel& camera, const SurfaceCast& cast, int threads) {
  GeoLut lut;
  lut.width_ = camera.width();
  lut.height_ = camera.height();
  lut.data_.assign(static_cast<std::size_t>(lut.width_) * static_cast<std::size_t>(lut.height_), LutEntry{kNaN, kNaN, kNaN, kNaN});
  const int n = threads > 0 ? threads : std::max(1u, std::thread::hardware_concurrency());
  // Work items are bands of kTile rows, cast a kTile x kTile tile at a time: neighbouring
  // pixels' rays stay close over most of their length, which a bundle cast shares (16 x 16
  // measured fastest on the Athens DSM: 4 x 4 and 8 x 8 share less, and wider tiles meet
  // an obstacle sooner).
  const int bands = (lut.height_ + kTile - 1) / kTile;
  std::atomic<int> next_band{0};
  auto work = [&] {
    std::vector<Ray> rays;
    std::vector<CastResult> results;
    for (int band; (band = next_band.fetch_add(1)) < bands;) {
      const int v0 = band * kTile, v1 = std::min(lut.height_, v0 + kTile);
      for (int u0 = 0; u0 < lut.width_; u0 += kTile) {
        const int u1 = std::min(lut.width_, u0 + kTile);
        rays.clear();
        for (int v = v0; v < v1; ++v) {
          for (int u = u0; u < u1; ++u) rays.push_back(camera.ray_through({static_cast<double>(u), static_cast<double>(v)}));
        }
        results.resize(rays.size());
        cast(rays, results);
        // The results in the order the rays were made: row by row through the tile.
        const CastResult* r = results.data();
        for (int v = v0; v < v1; ++v) {
          for (int u = u0; u < u1; ++u, ++r) {
            if (!r->hit()) continue;
            lut.data_[static_cast<std::size_t>(v) * static_cast<std::size_t>(lut.width_) + static_cast<std::size_t>(u)] = {
                static_cast<float>(r->point.x()), static_cast<float>(r->point.y()), static_cast<float>(r->point.z()),
                static_cast<float>(r->range)};
          }
        }
      }
    }
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < n; ++i) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return lut;
}

GeoLut GeoLut::from_homography(int width, int height, const Eigen::Matrix3d& h) {
  GeoLut lut;
  lut.width_ = width;
  lut.height_ = height;
  lut.data_.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), LutEntry{kNaN, kNaN, kNaN, kNaN});
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3d g = h * Eigen::Vector3d(u, v, 1);
      // Pixels above the horizon map behind it (w ≤ 0): no ground there.
      if (!(g.z() > 1e-12)) continue;
      lut.data_[static_cast<std::size_t>(v) * static_cast<std::size_t>(width) + static_cast<std::size_t>(u)] = {
          static_cast<float>(g.x() / g.z()), static_cast<float>(g.y() / g.z()), 0.f, 1.f};
    }
  }
  return lut;
}

uint64_t GeoLut::cache_key(const CameraModel& camera, uint64_t surface_hash, double max_range_m) {
  Fnv1a h;
  const auto& k = camera.intrinsics();
  const auto& d = camera.distortion();
  const auto& pose = camera.cam_from_site();
  h.add(camera.width()).add(camera.height());
  for (double v : {k.fx, k.fy, k.cx, k.cy, k.skew, d.k1, d.k2, d.k3, d.p1, d.p2, max_range_m}) h.add(v);
  h.add(pose.rotation.data(), 9 * sizeof(double)).add(pose.translation.data(), 3 * sizeof(double));
  h.add(surface_hash).add(kFormatVersion);
  return h.value();
}

Status GeoLut::save(const std::filesystem::path& file, uint64_t key) const {
  std::error_code ec;
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path(), ec);
  const auto tmp = file.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return make_error(ErrorCode::kIo, "cannot write " + tmp);
    Header h{};
    std::memcpy(h.magic, kMagic, sizeof kMagic);
    h.version = kFormatVersion;
    h.width = width_;
    h.height = height_;
    h.key = key;
    out.write(reinterpret_cast<const char*>(&h), sizeof h);
    out.write(reinterpret_cast<const char*>(data_.data()), static_cast<std::streamsize>(data_.size() * sizeof(LutEntry)));
    if (!out) return make_error(ErrorCode::kIo, "writing " + tmp + " failed");
  }
  std::filesystem::rename(tmp, file, ec);  // atomic: a reader never sees half a table
  if (ec) return make_error(ErrorCode::kIo, "renaming " + tmp + ": " + ec.message());
  return ok();
}

Result<GeoLut> GeoLut::load(const std::filesystem::path& file, uint64_t expected_key) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return make_error(ErrorCode::kNotFound, "no lookup table at " + file.string());
  Header h{};
  in.read(reinterpret_cast<char*>(&h), sizeof h);
  if (!in || std::memcmp(h.magic, kMagic, sizeof kMagic) != 0 || h.version != kFormatVersion) {
    return make_error(ErrorCode::kCorrupt, file.string() + " is not a livemap lookup table of this version");
  }
  if (h.key != expected_key) return make_error(ErrorCode::kNotFound, file.string() + " was built for another camera or DSM");
  if (h.width <= 0 || h.height <= 0 || h.width > 16384 || h.height > 16384) {
    return make_error(ErrorCode::kCorrupt, file.string() + " has an impossible size");
  }
  GeoLut lut;
  lut.width_ = h.width;
  lut.height_ = h.height;
  lut.data_.resize(static_cast<std::size_t>(h.width) * static_cast<std::size_t>(h.height));
  in.read(reinterpret_cast<char*>(lut.data_.data()), static_cast<std::streamsize>(lut.data_.size() * sizeof(LutEntry)));
  if (!in || in.gcount() != static_cast<std::streamsize>(lut.data_.size() * sizeof(LutEntry))) {
    return make_error(ErrorCode::kCorrupt, file.string() + " is truncated");
  }
  return lut;
}

Result<GeoLut> GeoLut::load_or_build(const std::filesystem::path& cache_file, uint64_t key, const CameraModel& camera,
                                     const SurfaceCast& cast, int threads, bool* loaded_from_cache) {
  auto cached = load(cache_file, key);
  if (cached && cached->width() == camera.width() && cached->height() == camera.height()) {
    if (loaded_from_cache) *loaded_from_cache = true;
    return cached;
  }
  if (loaded_from_cache) *loaded_from_cache = false;
  GeoLut lut = build(camera, cast, threads);
  (void)lut.save(cache_file, key);  // a read-only cache only costs a rebuild next time
  return lut;
}

std::size_t GeoLut::valid_count() const {
  std::size_t n = 0;
  for (const auto& e : data_) n += std::isnan(e.x) ? 0 : 1;
  return n;
}

std::optional<Eigen::Vector3d> GeoLut::lookup(double u, double v) const {
  if (!(u >= 0 && v >= 0 && u <= width_ - 1 && v <= height_ - 1)) return std::nullopt;
  const int i = std::min(static_cast<int>(u), width_ - 2 < 0 ? 0 : width_ - 2);
  const int j = std::min(static_cast<int>(v), height_ - 2 < 0 ? 0 : height_ - 2);
  const float fu = static_cast<float>(u - i), fv = static_cast<float>(v - j);
  const LutEntry& e00 = entry(i, j);
  const LutEntry& e10 = entry(i + 1, j);
  const LutEntry& e01 = entry(i, j + 1);
  const LutEntry& e11 = entry(i + 1, j + 1);
  // Blend only when all four rays met the surface at about the same range (no depth edge).
  const bool all_valid = !std::isnan(e00.range) && !std::isnan(e10.range) && !std::isnan(e01.range) && !std::isnan(e11.range);
  if (all_valid) {
    const float rmin = std::min(std::min(e00.range, e10.range), std::min(e01.range, e11.range));
    const float rmax = std::max(std::max(e00.range, e10.range), std::max(e01.range, e11.range));
    if (rmax - rmin <= 0.05f * rmin + 0.05f) {
      const float w00 = (1 - fu) * (1 - fv), w10 = fu * (1 - fv), w01 = (1 - fu) * fv, w11 = fu * fv;
      return Eigen::Vector3d(w00 * e00.x + w10 * e10.x + w01 * e01.x + w11 * e11.x,
                             w00 * e00.y + w10 * e10.y + w01 * e01.y + w11 * e11.y,
                             w00 * e00.z + w10 * e10.z + w01 * e01.z + w11 * e11.z);
    }
  }
  // Across a depth edge: the nearest valid neighbour.
  const LutEntry* best = nullptr;
  float best_d = std::numeric_limits<float>::infinity();
  const std::pair<const LutEntry*, float> corners[4] = {{&e00, fu * fu + fv * fv},
                                                        {&e10, (1 - fu) * (1 - fu) + fv * fv},
                                                        {&e01, fu * fu + (1 - fv) * (1 - fv)},
                                                        {&e11, (1 - fu) * (1 - fu) + (1 - fv) * (1 - fv)}};
  for (const auto& [e, d2] : corners) {
    if (!std::isnan(e->x) && d2 < best_d) {
      best = e;
      best_d = d2;
    }
  }
  if (!best) return std::nullopt;
  return Eigen::Vector3d(best->x, best->y, best->z);
}

std::optional<double> GeoLut::range_near(double u, double v) const {
  if (!(u >= 0 && v >= 0 && u <= width_ - 1 && v <= height_ - 1)) return std::nullopt;
  const int i = std::min(static_cast<int>(u), std::max(0, width_ - 2));
  const int j = std::min(static_cast<int>(v), std::max(0, height_ - 2));
  float rmin = std::numeric_limits<float>::infinity();
  for (const LutEntry* e : {&entry(i, j), &entry(i + 1, j), &entry(i, j + 1), &entry(i + 1, j + 1)}) {
    if (!std::isnan(e->x)) rmin = std::min(rmin, e->range);
  }
  if (!std::isfinite(rmin)) return std::nullopt;
  return rmin;
}

std::optional<Eigen::Vector3d> Georeferencer::locate(double u, double v) const {
  const Ray ray = camera_.ray_through({u, v});
  // The nearest neighbour's range, less a margin, brackets the first hit from below.
  if (const auto r = lut_.range_near(u, v)) {
    const double margin = 2.0 * caster_.dsm().spacing() + 0.05 * *r;
    const CastResult hit = caster_.cast_between(ray, std::max(0.0, *r - margin), max_range_m_);
    if (hit.hit()) return hit.point;
  }
  const CastResult full = caster_.cast(ray, max_range_m_);
  if (!full.hit()) return std::nullopt;
  return full.point;
}

}  // namespace livemap::geo
