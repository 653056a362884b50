#include "hub/clouds/cloud_service.hpp"

#include <cmath>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace livemap::hub::clouds {
namespace {
using json = nlohmann::json;

uint8_t quantise(float v) { return static_cast<uint8_t>(std::lround(std::clamp(v, 0.0f, 1.0f) * 255.0f)); }
}  // namespace

Result<std::vector<District>> load_districts(const std::filesystem::path& file, const geometry::SiteProjection& projection) {
  const std::string where = "districts " + file.string();
  std::ifstream in(file);
  if (!in) return make_error(ErrorCode::kNotFound, where + ": cannot be read");
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::exception& e) {
    return make_error(ErrorCode::kInvalidArgument, where + ": not JSON: " + e.what());
  }
  if (!doc.is_object() || doc.value("type", "") != "FeatureCollection" || !doc.contains("features") || !doc["features"].is_array()) {
    return make_error(ErrorCode::kInvalidArgument, where + ": not a GeoJSON FeatureCollection");
  }
  std::vector<District> out;
  const json& features = doc["features"];
  for (std::size_t i = 0; i < features.size(); ++i) {
    const json& f = features[i];
    const std::string at = fmt::format("{}: features[{}]", where, i);
    if (!f.is_object() || !f.contains("geometry") || !f["geometry"].is_object()) return make_error(ErrorCode::kInvalidArgument, at + ": no geometry");
    const json& g = f["geometry"];
    const std::string type = g.value("type", "");
    std::vector<json> rings;
    try {
      if (type == "Polygon") {
        rings.push_back(g.at("coordinates").at(0));
      } else if (type == "MultiPolygon") {
        for (const auto& poly : g.at("coordinates")) rings.push_back(poly.at(0));
      } else {
        return make_error(ErrorCode::kInvalidArgument, at + ": geometry " + type + " is not a Polygon or MultiPolygon");
      }
    } catch (const json::exception& e) {
      return make_error(ErrorCode::kInvalidArgument, at + ": malformed coordinates: " + e.what());
    }
    const json props = f.value("properties", json::object());
    std::string id = props.contains("id") ? (props["id"].is_string() ? props["id"].get<std::string>() : props["id"].dump())
                                          : std::to_string(i);
    if (f.contains("id")) id = f["id"].is_string() ? f["id"].get<std::string>() : f["id"].dump();
    const std::string name = props.contains("name") && props["name"].is_string() ? props["name"].get<std::string>() : id;
    for (std::size_t r = 0; r < rings.size(); ++r) {
      District d{rings.size() > 1 ? fmt::format("{}#{}", id, r) : id, name, {}};
      for (const auto& p : rings[r]) {
        if (!p.is_array() || p.size() < 2 || !p[0].is_number() || !p[1].is_number()) {
          return make_error(ErrorCode::kInvalidArgument, at + ": a position is not [lon, lat]");
        }
        auto site = projection.to_site({p[0].get<double>(), p[1].get<double>()});
        if (!site) return std::move(site).error().with_context(at);
        d.ring.emplace_back(*site);
      }
      if (d.ring.size() < 4) return make_error(ErrorCode::kInvalidArgument, at + ": a ring needs at least 4 positions (closed)");
      out.push_back(std::move(d));
    }
  }
  return out;
}

StoredCloudField to_stored(const Field& f) {
  StoredCloudField s;
  s.t = f.t;
  s.x0_m = f.grid.x0_m;
  s.y0_m = f.grid.y0_m;
  s.cell_m = f.grid.cell_m;
  s.width = f.grid.width;
  s.height = f.grid.height;
  s.density.reserve(f.density.size());
  s.sd.reserve(f.sd.size());
  for (float v : f.density) s.density.push_back(quantise(v));
  for (float v : f.sd) s.sd.push_back(quantise(v));
  s.cameras = f.cameras;
  s.samples = f.samples;
  s.velocity_mps = {f.velocity_mps.x(), f.velocity_mps.y()};
  return s;
}

Field from_stored(const StoredCloudField& s) {
  Field f;
  f.t = s.t;
  f.grid = {s.x0_m, s.y0_m, s.cell_m, s.width, s.height};
  for (uint8_t v : s.density) f.density.push_back(v / 255.0f);
  for (uint8_t v : s.sd) f.sd.push_back(v / 255.0f);
  f.cameras = s.cameras;
  f.samples = s.samples;
  f.velocity_mps = {s.velocity_mps.x, s.velocity_mps.y};
  return f;
}

CloudService::CloudService(config::CloudsConfig config, Store& store, std::vector<District> districts, const Clock& clock)
    : config_(std::move(config)), store_(store), districts_(std::move(districts)), clock_(clock), log_(log::component("hub.clouds")) {}

CloudService::~CloudService() { stop(); }

FieldOptions CloudService::field_options() const {
  FieldOptions o;
  o.spline.smoothing = config_.smoothing;
  o.uncertainty = {config_.sample_sd, config_.prior_sd, config_.correlation_length_m};
  o.max_age = from_seconds(config_.max_observation_age_s);
  return o;
}

Status CloudService::restore() {
  auto obs = store_.latest_sky_observations();
  if (!obs) return std::move(obs).error().with_context("reading sky_observation");
  for (const auto& o : *obs) on_sky(o);
  auto field = store_.cloud_field_at(clock_.utc_now());
  if (!field) return std::move(field).error().with_context("reading cloud_field");
  if (*field) {
    std::lock_guard lock(mu_);
    field_ = std::make_shared<const Field>(from_stored(**field));
    last_stored_ = (*field)->t;
  }
  return ok();
}

void CloudService::on_sky(const SkyObservation& o) {
  std::lock_guard lock(mu_);
  auto it = latest_obs_.find(o.camera_id);
  if (it == latest_obs_.end() || it->second.window_start <= o.window_start) latest_obs_[o.camera_id] = o;
}

Status CloudService::update(UtcTime now) {
  std::vector<SkyObservation> obs;
  {
    std::lock_guard lock(mu_);
    for (const auto& [id, o] : latest_obs_) obs.push_back(o);
  }
  const FieldOptions options = field_options();
  Grid grid;
  if (!config_.grid_origin_m.empty()) {
    grid.cell_m = config_.cell_m;
    grid.x0_m = config_.grid_origin_m[0];
    grid.y0_m = config_.grid_origin_m[1];
    grid.width = std::max(1, static_cast<int>(std::ceil(config_.grid_size_m[0] / config_.cell_m)));
    grid.height = std::max(1, static_cast<int>(std::ceil(config_.grid_size_m[1] / config_.cell_m)));
  } else {
    std::vector<Eigen::Vector2d> points;
    for (const auto& s : advected_samples(obs, now, options)) points.push_back(s.position_m);
    auto g = grid_around(points, config_.margin_m, config_.cell_m);
    if (!g) return make_error(ErrorCode::kNotFound, "no sky observation recent enough to interpolate");
    grid = *g;
  }
  auto field = interpolate(obs, grid, now, options);
  if (!field) return field.error();
  auto shared = std::make_shared<const Field>(std::move(*field));
  bool store_now = false;
  {
    std::lock_guard lock(mu_);
    field_ = shared;
    const auto period = from_seconds(config_.store_period_s);
    if (!last_stored_ || now - *last_stored_ >= period) {
      last_stored_ = now;
      store_now = true;
    }
  }
  if (store_now) {
    if (auto st = store_.put(to_stored(*shared)); !st) return std::move(st).error().with_context("storing the cloud field");
  }
  return ok();
}

void CloudService::start() {
  std::lock_guard lock(mu_);
  if (thread_.joinable()) return;
  stopping_ = false;
  thread_ = std::thread([this] { loop(); });
}

void CloudService::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void CloudService::loop() {
  const auto period = from_seconds(config_.update_period_s);
  std::string last_error;
  for (;;) {
    {
      std::unique_lock lock(mu_);
      if (wake_.wait_for(lock, period, [this] { return stopping_; })) return;
      if (latest_obs_.empty()) continue;
    }
    if (auto st = update(clock_.utc_now()); !st) {
      if (st.error().message != last_error) log_->warn("cloud field not updated: {}", st.error().message);
      last_error = st.error().message;
    } else {
      last_error.clear();
    }
  }
}

std::shared_ptr<const Field> CloudService::latest() const {
  std::lock_guard lock(mu_);
  return field_;
}

}  // namespace livemap::hub::clouds
