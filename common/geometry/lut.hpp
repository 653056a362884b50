// The per-pixel georeferencing table for a fixed camera (ARCHITECTURE.md, Edge): for each
// pixel centre, where its viewing ray first meets the surface (site frame) and how far away.
// Built once at start in parallel, cached on disk keyed by the camera and the DSM's content,
// so georeferencing a detection is a table read with sub-pixel interpolation.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <vector>

#include "common/core/result.hpp"
#include "common/geometry/camera.hpp"
#include "common/geometry/raycast.hpp"

namespace livemap::geo {

// What the viewing rays of a tile of neighbouring pixels meet, out[k] for rays[k]: a DSM
// (RayCaster::cast_bundle, which shares the walk of rays from one point) or the ground plane.
using SurfaceCast = std::function<void(std::span<const Ray> rays, std::span<CastResult> out)>;
// What one ray meets.
using RayCast = std::function<CastResult(const Ray&)>;
// A SurfaceCast that casts each ray of the tile alone.
SurfaceCast each_ray(RayCast cast);

struct LutEntry {
  float x, y, z;  // site frame, metres; x is NaN where the ray meets nothing usable
  float range;    // metres along the ray
};

class GeoLut {
 public:
  GeoLut() = default;
  // Casts every pixel centre of the camera's image, in tiles of kTile x kTile pixels;
  // threads ≤ 0 uses all cores.
  static constexpr int kTile = 16;
  static GeoLut build(const CameraModel& camera, const SurfaceCast& cast, int threads = 0);
  // The table of a camera calibrated by a ground homography only: every pixel maps to the
  // plane z = 0 through `ground_from_image` (raw pixels); ranges are unknown and set to 1.
  static GeoLut from_homography(int width, int height, const Eigen::Matrix3d& ground_from_image);
  // A key for caching: changes with any camera parameter, the surface's hash and the format.
  static uint64_t cache_key(const CameraModel& camera, uint64_t surface_hash, double max_range_m);
  // Loads the cached table if its key matches, else builds and writes it (best effort).
  static Result<GeoLut> load_or_build(const std::filesystem::path& cache_file, uint64_t key, const CameraModel& camera,
                                      const SurfaceCast& cast, int threads, bool* loaded_from_cache = nullptr);

  Status save(const std::filesystem::path& file, uint64_t key) const;
  static Result<GeoLut> load(const std::filesystem::path& file, uint64_t expected_key);

  int width() const { return width_; }
  int height() const { return height_; }
  std::size_t valid_count() const;
  const LutEntry& entry(int u, int v) const { return data_[static_cast<std::size_t>(v) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(u)]; }

  // Site point seen at pixel (u, v) (pixel centres at integer coordinates), bilinear between
  // the four neighbours; across a depth edge or next to an invalid pixel, the nearest valid
  // neighbour. nullopt outside the image or where nothing valid is near.
  std::optional<Eigen::Vector3d> lookup(double u, double v) const;
  // Range of the surface at (u, v), from the same neighbours; nullopt as for lookup.
  std::optional<double> range_near(double u, double v) const;

 private:
  int width_ = 0, height_ = 0;
  std::vector<LutEntry> data_;
};

// Georeferencing of image points for one camera: the fast table read, and an exact position
// for any sub-pixel point, found by casting its own ray in a short bracket around the range
// the table gives (a few DSM cells instead of the whole ray).
class Georeferencer {
 public:
  Georeferencer(const CameraModel& camera, const RayCaster& caster, const GeoLut& lut, double max_range_m)
      : camera_(camera), caster_(caster), lut_(lut), max_range_m_(max_range_m) {}
  std::optional<Eigen::Vector3d> lookup(double u, double v) const { return lut_.lookup(u, v); }
  std::optional<Eigen::Vector3d> locate(double u, double v) const;

 private:
  const CameraModel& camera_;
  const RayCaster& caster_;
  const GeoLut& lut_;
  double max_range_m_;
};

}  // namespace livemap::geo
