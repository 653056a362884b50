#include "edge/sim/scene.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

namespace livemap::sim {
namespace {

std::size_t segment_at(const std::vector<double>& t, double at) {
  auto it = std::upper_bound(t.begin(), t.end(), at);
  std::size_t i = it == t.begin() ? 0 : static_cast<std::size_t>(it - t.begin()) - 1;
  return std::min(i, t.size() >= 2 ? t.size() - 2 : 0);
}

double area_of(const geo::BoxPx& b) { return std::max(0.0, b.width) * std::max(0.0, b.height); }
double intersection(const geo::BoxPx& a, const geo::BoxPx& b) {
  const double w = std::min(a.left + a.width, b.left + b.width) - std::max(a.left, b.left);
  const double h = std::min(a.top + a.height, b.top + b.height) - std::max(a.top, b.top);
  return w > 0 && h > 0 ? w * h : 0;
}

}  // namespace

Eigen::Vector2d Walker::position(double at) const {
  if (t.size() == 1) return xy[0];
  const std::size_t i = segment_at(t, at);
  const double f = std::clamp((at - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0);
  return xy[i] + (xy[i + 1] - xy[i]) * f;
}

Eigen::Vector2d Walker::velocity(double at) const {
  if (t.size() < 2) return Eigen::Vector2d::Zero();
  const std::size_t i = segment_at(t, at);
  return (xy[i + 1] - xy[i]) / (t[i + 1] - t[i]);
}

Result<std::vector<Walker>> load_obsmat(const std::filesystem::path& file, int64_t id_base, double annotation_period_s) {
  std::ifstream in(file);
  if (!in) return make_error(ErrorCode::kNotFound, "cannot read " + file.string());
  std::map<int64_t, std::vector<std::pair<double, Eigen::Vector2d>>> by_id;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream s(line);
    double frame = 0, id = 0, x = 0, z = 0, y = 0;
    if (!(s >> frame >> id >> x >> z >> y)) {
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      return make_error(ErrorCode::kInvalidArgument, file.string() + ":" + std::to_string(line_no) + ": expected frame id x z y ...");
    }
    if (!std::isfinite(frame) || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(id)) {
      return make_error(ErrorCode::kInvalidArgument, file.string() + ":" + std::to_string(line_no) + ": not finite");
    }
    by_id[static_cast<int64_t>(id)].emplace_back(frame, Eigen::Vector2d(x, y));
  }
  // The files number video frames (ETH at 15 fps, Hotel at 25 fps) and annotate every n-th:
  // the smallest step between a walker's samples is one annotation period.
  double step = 0;
  for (auto& [id, samples] : by_id) {
    std::sort(samples.begin(), samples.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (std::size_t i = 1; i < samples.size(); ++i) {
      const double d = samples[i].first - samples[i - 1].first;
      if (d > 0 && (step == 0 || d < step)) step = d;
    }
  }
  if (step == 0) return make_error(ErrorCode::kInvalidArgument, file.string() + ": no trajectory of two samples or more");
  std::vector<Walker> out;
  for (const auto& [id, samples] : by_id) {
    Walker w;
    w.id = id_base + id;
    for (const auto& [frame, p] : samples) {
      const double t = frame / step * annotation_period_s;
      if (!w.t.empty() && t <= w.t.back()) continue;  // a repeated frame: the first sample stands
      w.t.push_back(t);
      w.xy.push_back(p);
    }
    if (w.t.size() >= 2) out.push_back(std::move(w));
  }
  return out;
}

void place(std::vector<Walker>& walkers, const Eigen::Vector2d& centre) {
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(1e18), hi = Eigen::Vector2d::Constant(-1e18);
  double t0 = 1e18;
  for (const auto& w : walkers) {
    for (const auto& p : w.xy) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
    t0 = std::min(t0, w.t.front());
  }
  const Eigen::Vector2d shift = centre - 0.5 * (lo + hi);
  for (auto& w : walkers) {
    for (auto& p : w.xy) p += shift;
    for (auto& t : w.t) t -= t0;
    std::mt19937_64 rng(static_cast<uint64_t>(w.id) * 0x9e3779b97f4a7c15ULL + 1);
    w.height_m = std::clamp(std::normal_distribution<double>(1.72, 0.08)(rng), 1.5, 1.95);
  }
}

View::View(std::string id, geo::CameraModel camera, ViewOptions options)
    : id_(std::move(id)), camera_(std::move(camera)), options_(options) {}

void View::set_surface(const geo::Dsm* ground, const geo::RayCaster* occluder) {
  ground_ = ground;
  occluder_ = occluder;
}

double View::ground_z(const Eigen::Vector2d& p) const {
  if (!ground_) return 0;
  const double z = ground_->elevation(p.x(), p.y());
  return std::isfinite(z) ? z : 0;
}

double View::hidden_by_surface(const Walker& w, const Eigen::Vector2d& p) const {
  if (!occluder_) return 0;
  const Eigen::Vector3d c = camera_.centre_in_site();
  const double z0 = ground_z(p);
  constexpr double kShares[] = {0.2, 0.5, 0.85};
  int hidden = 0;
  for (double share : kShares) {
    const Eigen::Vector3d q(p.x(), p.y(), z0 + share * w.height_m);
    const Eigen::Vector3d d = q - c;
    const double range = d.norm();
    if (range < 1e-6) continue;
    const auto hit = occluder_->cast({c, d / range}, range);
    // The surface under or at the walker itself (a kerb, the DSM's own noise) does not hide it.
    if (hit.hit() && hit.range < range - 1.5) ++hidden;
  }
  return hidden / 3.0;
}

std::optional<geo::BoxPx> View::box_of(const Eigen::Vector2d& foot, double height_m) const {
  const double z = ground_z(foot);
  const auto f = camera_.project({foot.x(), foot.y(), z});
  const auto h = camera_.project({foot.x(), foot.y(), z + height_m});
  if (!f || !h) return std::nullopt;
  const double height_px = f->y() - h->y();
  if (height_px < 8) return std::nullopt;  // too small or seen from above the head
  const double width_px = height_px * options_.box_width_ratio;
  return geo::BoxPx{f->x() - width_px / 2, h->y(), width_px, height_px};
}

std::optional<geo::BoxPx> View::vehicle_box(const Walker& w, double t) const {
  const Eigen::Vector2d p = w.position(t);
  Eigen::Vector2d along = w.velocity(t);
  along = along.norm() > 1e-6 ? along.normalized() : Eigen::Vector2d(0, 1);
  const Eigen::Vector2d across(-along.y(), along.x());
  const double z = ground_z(p);
  double u0 = 1e18, u1 = -1e18, v0 = 1e18, v1 = -1e18;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector2d q = p + along * (k & 1 ? 0.5 : -0.5) * w.length_m + across * (k & 2 ? 0.5 : -0.5) * w.width_m;
    const auto px = camera_.project({q.x(), q.y(), z + (k & 4 ? w.height_m : 0.0)});
    if (!px) return std::nullopt;  // partly behind the camera
    u0 = std::min(u0, px->x());
    u1 = std::max(u1, px->x());
    v0 = std::min(v0, px->y());
    v1 = std::max(v1, px->y());
  }
  if (v1 - v0 < 8) return std::nullopt;
  return geo::BoxPx{u0, v0, u1 - u0, v1 - v0};
}

std::vector<Sighting> View::sightings(const std::vector<Walker>& walkers, double t) const {
  std::vector<Sighting> out;
  const Eigen::Vector3d c = camera_.centre_in_site();
  for (const auto& w : walkers) {
    if (!w.active(t)) continue;
    const Eigen::Vector2d p = w.position(t);
    auto box = w.length_m > 0 ? vehicle_box(w, t) : box_of(p, w.height_m);
    if (!box) continue;
    const double foot_u = box->left + box->width / 2, foot_v = box->top + box->height;
    if (foot_u < 0 || foot_v < 0 || foot_u >= camera_.width() || foot_v >= camera_.height()) continue;
    const double behind_surface = hidden_by_surface(w, p);
    if (behind_surface >= 1) continue;  // a building stands between
    out.push_back({w.id, w.object_class, *box, (Eigen::Vector2d(c.x(), c.y()) - p).norm(), behind_surface});
  }
  std::sort(out.begin(), out.end(), [](const Sighting& a, const Sighting& b) { return a.range_m < b.range_m; });
  for (std::size_t i = 0; i < out.size(); ++i) {
    double hidden = out[i].hidden;
    for (std::size_t j = 0; j < i; ++j) hidden = std::max(hidden, intersection(out[i].box, out[j].box) / area_of(out[i].box));
    out[i].hidden = hidden;
  }
  return out;
}

std::vector<edge::Detection> View::detect(const std::vector<Sighting>& seen, const Area& area, std::mt19937_64& rng) const {
  std::uniform_real_distribution<double> u01(0, 1);
  std::normal_distribution<double> n01(0, 1);
  std::vector<edge::Detection> out;
  auto noisy = [&](const geo::BoxPx& b) {
    const double sd = options_.pixel_noise_px + options_.pixel_noise_share * b.height;
    const double l = b.left + n01(rng) * sd, r = b.left + b.width + n01(rng) * sd;
    const double top = b.top + n01(rng) * sd, bottom = b.top + b.height + n01(rng) * sd;
    return geo::BoxPx{l, top, std::max(2.0, r - l), std::max(4.0, bottom - top)};
  };
  for (const auto& s : seen) {
    if (s.hidden > options_.occluded_miss) continue;
    const double p_miss = options_.miss_rate + (1 - options_.miss_rate) * s.hidden / options_.occluded_miss * 0.5;
    if (u01(rng) < p_miss) continue;
    edge::Detection d;
    d.box = noisy(s.box);
    d.object_class = s.object_class;
    d.confidence = std::clamp(0.95 - 0.6 * s.hidden - 0.1 * u01(rng), 0.2, 0.99);
    out.push_back(std::move(d));
  }
  std::poisson_distribution<int> alarms(options_.false_alarms_per_frame);
  for (int k = alarms(rng); k > 0; --k) {
    const Eigen::Vector2d p(area.min.x() + u01(rng) * (area.max.x() - area.min.x()), area.min.y() + u01(rng) * (area.max.y() - area.min.y()));
    auto box = box_of(p, 1.6 + 0.3 * u01(rng));
    if (!box) continue;
    edge::Detection d;
    d.box = noisy(*box);
    d.object_class = ObjectClass::kPerson;
    d.confidence = 0.3 + 0.4 * u01(rng);
    out.push_back(std::move(d));
  }
  return out;
}

std::vector<Walker> drive(const Road& road, double seconds, uint64_t seed, int64_t id_base) {
  constexpr double kDt = 0.1, kA = 1.4, kB = 2.0, kT = 1.2, kS0 = 2.0;
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> headway(road.flow_vph / 3600.0);
  std::uniform_real_distribution<double> u01(0, 1);
  const Eigen::Vector2d dir = (road.to - road.from).normalized();
  const double length = (road.to - road.from).norm();
  struct Car {
    std::size_t walker;
    double s = 0, v = 0, len = 4.5;
    bool committed = false;  // past the point of stopping for the signal
  };
  std::vector<Walker> out;
  std::vector<Car> cars;  // front first
  double next_arrival = headway(rng);
  int64_t next_id = id_base;
  auto red = [&](double t) { return std::fmod(t, road.red_s + road.green_s) < road.red_s; };
  for (double t = 0; t < seconds || !cars.empty(); t += kDt) {
    if (t < seconds && t >= next_arrival) {
      // Enters at its desired speed when there is room; otherwise it waits at the entrance.
      const bool room = cars.empty() || cars.back().s - cars.back().len > kS0 + road.speed_mps * kT;
      if (room) {
        Walker w;
        w.id = next_id++;
        w.object_class = ObjectClass::kCar;
        w.length_m = 4.2 + 0.7 * u01(rng);
        w.width_m = 1.8;
        w.height_m = 1.45 + 0.1 * u01(rng);
        out.push_back(w);
        cars.push_back({out.size() - 1, 0, road.speed_mps, w.length_m});
        next_arrival += headway(rng);
      }
    }
    for (std::size_t i = 0; i < cars.size(); ++i) {
      Car& c = cars[i];
      double gap = 1e9, dv = 0;
      if (i > 0) {
        gap = cars[i - 1].s - cars[i - 1].len - c.s;
        dv = c.v - cars[i - 1].v;
      }
      if (road.signal_at_m >= 0 && c.s < road.signal_at_m && red(t) && !c.committed) {
        // Stopping needs v²/2d <= distance: a vehicle that would need more than 2b goes on.
        const double to_line = road.signal_at_m - c.s;
        if (c.v * c.v / (2 * to_line + 1e-9) > 2 * kB) {
          c.committed = true;
        } else if (to_line < gap) {
          gap = to_line;
          dv = c.v;
        }
      }
      if (road.signal_at_m >= 0 && c.s >= road.signal_at_m) c.committed = true;
      if (road.signal_at_m >= 0 && !red(t) && c.s < road.signal_at_m) c.committed = false;
      const double s_star = kS0 + std::max(0.0, c.v * kT + c.v * dv / (2 * std::sqrt(kA * kB)));
      const double a = kA * (1 - std::pow(c.v / road.speed_mps, 4) - std::pow(s_star / std::max(gap, 0.1), 2));
      c.v = std::max(0.0, c.v + std::max(a, -9.0) * kDt);
    }
    for (Car& c : cars) {
      c.s += c.v * kDt;
      Walker& w = out[c.walker];
      w.t.push_back(t + kDt);
      w.xy.push_back(road.from + dir * c.s);
    }
    while (!cars.empty() && cars.front().s - cars.front().len > length) cars.erase(cars.begin());
  }
  for (auto& w : out) {
    if (w.t.size() < 2) {  // entered on the last step: give it a second sample
      w.t.push_back(w.t.back() + kDt);
      w.xy.push_back(w.xy.back());
    }
  }
  return out;
}

double crossing_time(const Walker& w, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d d = b - a;
  auto side = [&](const Eigen::Vector2d& p) { return d.x() * (p.y() - a.y()) - d.y() * (p.x() - a.x()); };
  for (std::size_t i = 1; i < w.xy.size(); ++i) {
    const double s0 = side(w.xy[i - 1]), s1 = side(w.xy[i]);
    if ((s0 < 0) == (s1 < 0)) continue;
    // Within the line's extent.
    const double f = s0 / (s0 - s1);
    const Eigen::Vector2d p = w.xy[i - 1] + f * (w.xy[i] - w.xy[i - 1]);
    const double along = (p - a).dot(d) / d.squaredNorm();
    if (along < 0 || along > 1) continue;
    return w.t[i - 1] + f * (w.t[i] - w.t[i - 1]);
  }
  return -1;
}

}  // namespace livemap::sim
