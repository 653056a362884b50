#include "edge/sim/scenario.hpp"

#include <cmath>

#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace livemap::sim {

Result<std::unique_ptr<Scenario>> Scenario::load(const std::filesystem::path& file, const std::vector<std::string>& overrides) {
  auto cfg = config::load_scenario(file, overrides);
  if (!cfg) return std::move(cfg).error().with_context("scenario " + file.string());
  auto s = std::make_unique<Scenario>();
  s->config = std::move(*cfg);
  const auto& c = s->config;
  auto graph = hub::RoadGraph::load(c.road_graph);
  if (!graph) return std::move(graph).error().with_context("scenario " + file.string() + ": road_graph");
  s->graph = std::move(*graph);
  if (!c.ground.empty()) {
    auto g = geo::Dsm::load(c.ground, c.site);
    if (!g) return std::move(g).error().with_context("scenario " + file.string() + ": ground");
    s->ground = std::make_unique<geo::Dsm>(std::move(*g));
  }
  if (!c.surface.empty()) {
    auto d = geo::Dsm::load(c.surface, c.site);
    if (!d) return std::move(d).error().with_context("scenario " + file.string() + ": surface");
    s->surface = std::make_unique<geo::Dsm>(std::move(*d));
    s->caster = std::make_unique<geo::RayCaster>(*s->surface);
  }
  auto projection = geometry::SiteProjection::create(c.site);
  if (!projection) return std::move(projection).error().with_context("scenario " + file.string() + ": site");
  const auto to_site = [&](const hub::LonLat& ll) { return projection->to_site({ll.lon, ll.lat}); };
  NetworkOptions o;
  o.seed = static_cast<uint64_t>(c.seed);
  o.step_s = c.step_s;
  o.entry_flow_vph = c.traffic.entry_flow_vph;
  o.entry_flow_spread = c.traffic.entry_flow_spread;
  o.interior_trips_vph = c.traffic.interior_trips_vph;
  o.trip_end_share = c.traffic.trip_end_share;
  o.straight_weight = c.traffic.straight_weight;
  o.speed_limit_mps = c.traffic.speed_limit_mps;
  o.pedestrians = c.traffic.pedestrians;
  auto network = Network::create(s->graph, to_site, s->ground.get(), o);
  if (!network) return std::move(network).error().with_context("scenario " + file.string());
  s->network = std::make_unique<Network>(std::move(*network));
  return s;
}

double Scenario::network_time(UtcTime t, UtcTime epoch) const {
  return std::chrono::duration<double>(t - epoch).count() + config.warmup_s;
}

bool Scenario::advance_to(UtcTime t, UtcTime epoch) {
  const double at = network_time(t, epoch);
  if (at < 0) return false;
  network->advance_to(at);
  return true;
}

std::string truth_json(const Network& network, UtcTime t, double window_s) {
  nlohmann::json segments = nlohmann::json::array();
  for (const auto& s : network.truth(window_s)) {
    const double v = s.speed_mps();
    segments.push_back({{"id", s.id},
                        {"flow_vph", std::round(s.flow_vph() * 10) / 10},
                        {"speed_mps", std::isfinite(v) ? nlohmann::json(std::round(v * 100) / 100) : nlohmann::json(nullptr)},
                        {"density_vpkm", std::round(s.density_vpkm() * 100) / 100},
                        {"passed", s.passed},
                        {"window_s", s.window_s}});
  }
  return nlohmann::json{{"t", t.iso8601()},
                        {"window_s", window_s},
                        {"vehicles", network.vehicles()},
                        {"pedestrians", network.pedestrians()},
                        {"entered", network.entered()},
                        {"gave_up", network.gave_up()},
                        {"segments", std::move(segments)}}
      .dump();
}

Status write_truth(const std::filesystem::path& file, const Network& network, UtcTime t, double window_s) {
  const auto tmp = file.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return make_error(ErrorCode::kIo, "cannot write " + tmp);
    out << truth_json(network, t, window_s);
    if (!out.flush()) return make_error(ErrorCode::kIo, "writing " + tmp + " failed");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, file, ec);
  if (ec) return make_error(ErrorCode::kIo, "renaming " + tmp + " to " + file.string() + ": " + ec.message());
  return ok();
}

UtcTime scenario_epoch(double epoch_unix_s, UtcTime now) {
  if (epoch_unix_s > 0) return UtcTime::from_ns(static_cast<int64_t>(std::llround(epoch_unix_s * 1e9)));
  constexpr int64_t kHour = 3600LL * 1'000'000'000LL;
  return UtcTime::from_ns(now.ns() / kHour * kHour);
}

}  // namespace livemap::sim
