// The scenario simulator: real trajectories walked through the views of real calibrated
// cameras, turned into the detections each camera's detector would give (pixel noise,
// missed detections, occlusion by nearer walkers in that view, false alarms), at each
// camera's own frame rate. Its truth is known everywhere, for scoring.
//
// Trajectories: BIWI ETH and Hotel `obsmat.txt` (frame, id, x, z, y, vx, vz, vy; metres,
// 2.5 fps), centred into the target area; vehicles driven along a road by a car-following
// model (`drive`). Cameras: any calibrated geo::CameraModel, for
// example Wildtrack's seven (edge/calib's OpenCV importer).
#pragma once

#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/core/result.hpp"
#include "common/geometry/camera.hpp"
#include "common/geometry/raycast.hpp"
#include "edge/perception/detection.hpp"

namespace livemap::sim {

struct Walker {
  int64_t id = 0;
  ObjectClass object_class = ObjectClass::kPerson;
  double height_m = 1.75;
  double length_m = 0, width_m = 0;   // vehicles: the body's footprint (a person's box follows its height)
  std::vector<double> t;              // seconds from the scene's start, increasing
  std::vector<Eigen::Vector2d> xy;    // site frame
  bool active(double at) const { return !t.empty() && at >= t.front() && at <= t.back(); }
  Eigen::Vector2d position(double at) const;  // linear between samples; only when active
  Eigen::Vector2d velocity(double at) const;
};

// Reads an obsmat.txt, annotated every `annotation_period_s` (BIWI: 0.4 s) on video frame
// numbers. Ids are offset by `id_base` so that several files can share a scene.
Result<std::vector<Walker>> load_obsmat(const std::filesystem::path& file, int64_t id_base, double annotation_period_s = 0.4);
// Moves the walkers so that the centre of their extent lands on `centre`, with time starting
// at 0; heights drawn from N(1.72, 0.08) m by id.
void place(std::vector<Walker>& walkers, const Eigen::Vector2d& centre);

// A straight one-way lane with an optional traffic signal, and the vehicles on it.
struct Road {
  Eigen::Vector2d from, to;           // direction of travel
  double flow_vph = 600;              // arrivals at `from`: Poisson
  double speed_mps = 11;              // desired speed
  double signal_at_m = -1;            // stop line along the lane; < 0: no signal
  double red_s = 25, green_s = 35;    // the signal's cycle, starting red at t = 0
};
// Vehicles (cars 4.2-4.9 m x 1.8 m x 1.5 m) entering at `from` for `seconds`, driven by the
// intelligent driver model (Treiber et al. 2000: a = 1.4, b = 2.0 m/s², T = 1.2 s, s0 = 2 m)
// behind each other and up to the stop line while red (a vehicle that cannot stop within
// 2b passes), sampled every 0.1 s until they leave at `to`. Ids start at `id_base`.
std::vector<Walker> drive(const Road& road, double seconds, uint64_t seed, int64_t id_base);
// When the vehicle (or walker) first crosses the line through a and b, in either direction;
// negative when it never does.
double crossing_time(const Walker& w, const Eigen::Vector2d& a, const Eigen::Vector2d& b);

struct Area {
  Eigen::Vector2d min, max;
  bool contains(const Eigen::Vector2d& p, double margin = 0) const {
    return p.x() >= min.x() - margin && p.y() >= min.y() - margin && p.x() <= max.x() + margin && p.y() <= max.y() + margin;
  }
};

struct ViewOptions {
  double box_width_ratio = 0.38;      // box width over box height
  double pixel_noise_px = 1.5;        // per box edge, plus a share of the box height
  double pixel_noise_share = 0.02;
  double miss_rate = 0.08;            // of a fully visible walker
  double occluded_miss = 0.5;         // a walker hidden more than this is not detected
  double false_alarms_per_frame = 0.05;
};

// What a camera sees of a walker in one frame.
struct Sighting {
  int64_t walker = 0;
  ObjectClass object_class = ObjectClass::kPerson;
  geo::BoxPx box;                     // exact
  double range_m = 0;
  double hidden = 0;                  // share of its box behind nearer walkers or the surface
};

class View {
 public:
  View(std::string id, geo::CameraModel camera, ViewOptions options = {});
  const std::string& id() const { return id_; }
  const geo::CameraModel& camera() const { return camera_; }
  // A city: walkers stand on `ground` (their foot at its height; null: z = 0) and the
  // `occluder` surface (a DSM; null: none) hides them where it stands between them and the
  // camera. Both must outlive the view.
  void set_surface(const geo::Dsm* ground, const geo::RayCaster* occluder);
  // Walkers whose foot point is in the image and in front, with their occlusion.
  std::vector<Sighting> sightings(const std::vector<Walker>& walkers, double t) const;
  // The detector's output for those sightings; false alarms stand at random ground points of `area`.
  std::vector<edge::Detection> detect(const std::vector<Sighting>& seen, const Area& area, std::mt19937_64& rng) const;

 private:
  std::optional<geo::BoxPx> box_of(const Eigen::Vector2d& foot, double height_m) const;
  double ground_z(const Eigen::Vector2d& p) const;
  // The share of the walker's body (points along its height) the surface hides.
  double hidden_by_surface(const Walker& w, const Eigen::Vector2d& p) const;
  // A vehicle's box: the image extent of its body (a cuboid along its heading).
  std::optional<geo::BoxPx> vehicle_box(const Walker& w, double t) const;
  std::string id_;
  geo::CameraModel camera_;
  ViewOptions options_;
  const geo::Dsm* ground_ = nullptr;
  const geo::RayCaster* occluder_ = nullptr;
};

}  // namespace livemap::sim
