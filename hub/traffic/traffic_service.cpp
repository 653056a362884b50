#include "hub/traffic/traffic_service.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

namespace livemap::hub {

const infer::SegmentEstimate* TrafficSnapshot::find(const std::string& id) const {
  auto it = std::lower_bound(ids.begin(), ids.end(), id);
  if (it == ids.end() || *it != id) return nullptr;
  return &segments[static_cast<std::size_t>(it - ids.begin())];
}

TrafficService::TrafficService(config::TrafficConfig config, const RoadGraph& graph, Store& store, const LiveMap& live, const Clock& clock)
    : config_(config), graph_(graph), store_(store), live_(live), clock_(clock), log_(log::component("hub.traffic")),
      topo_(infer::RoadTopology::from_graph(graph)) {
  // Snapshots list segments sorted by id, for TrafficSnapshot::find.
  by_id_.resize(static_cast<std::size_t>(topo_.size()));
  for (int i = 0; i < topo_.size(); ++i) by_id_[static_cast<std::size_t>(i)] = i;
  std::sort(by_id_.begin(), by_id_.end(),
            [&](int a, int b) { return topo_.ids[static_cast<std::size_t>(a)] < topo_.ids[static_cast<std::size_t>(b)]; });
}

TrafficService::TrafficService(config::TrafficConfig config, const RoadGraph& graph, Store& store, const LiveMap& live, const Clock& clock,
                               std::string district, WindowExchange& exchange)
    : TrafficService(config, graph, store, live, clock) {
  district_ = std::move(district);
  exchange_ = &exchange;
}

TrafficService::~TrafficService() { stop(); }

Result<infer::RoadModelParams> fit_from_store(const infer::RoadTopology& topo, Store& store, UtcTime now, double history_days,
                                              infer::FitReport* report) {
  std::vector<infer::HistoryPoint> history;
  const UtcTime from = now - from_seconds(history_days * 86400.0);
  for (int s = 0; s < topo.size(); ++s) {
    auto points = store.segment_series(topo.ids[static_cast<std::size_t>(s)], from, now, SeriesSource::kRollup15m,
                                       std::chrono::minutes(15), 100'000);
    if (!points) return std::move(points).error().with_context("traffic history of " + topo.ids[static_cast<std::size_t>(s)]);
    for (const SegmentPoint& p : *points) {
      infer::HistoryPoint h{s, p.t, p.flow_vph, std::nullopt};
      if (p.samples > 0) h.speed_mps = p.speed_mean_mps;
      history.push_back(h);
    }
  }
  return infer::fit_road_model(topo, history, infer::RoadModelParams{}, std::chrono::minutes(15), report);
}

Status TrafficService::fit(UtcTime now) {
  infer::FitReport report;
  auto fitted = fit_from_store(topo_, store_, now, config_.history_days, &report);
  if (!fitted) return std::move(fitted).error();
  infer::RoadModelParams params = std::move(*fitted);
  // A district solves with its district estimator only; a hub on its own with the whole one.
  if (!district_.empty()) {
    auto d = infer::DistrictEstimator::create(graph_, district_, std::move(params));
    if (!d) return std::move(d).error();
    district_estimator_ = std::make_unique<infer::DistrictEstimator>(std::move(*d));
  } else {
    estimator_ = std::make_unique<infer::RoadEstimator>(topo_, std::move(params));
  }
  {
    std::lock_guard lock(mu_);
    fit_report_ = report;
    last_fit_ = now;
  }
  log_->info("traffic model for {} segments, {} junctions: {}", topo_.size(), topo_.junctions.size(), report.summary());
  return ok();
}

Status TrafficService::adopt_city_params() {
  const auto t = exchange_->city_fit();
  if (!t || (city_fit_used_ && *city_fit_used_ == *t)) return ok();
  auto params = exchange_->city_params(topo_);
  if (!params) return ok();
  // As a refit: the filters start again, as the single hub's do when it refits.
  auto d = infer::DistrictEstimator::create(graph_, district_, std::move(*params));
  if (!d) return std::move(d).error();
  district_estimator_ = std::make_unique<infer::DistrictEstimator>(std::move(*d));
  {
    std::lock_guard lock(mu_);
    city_fit_used_ = *t;
  }
  log_->info("traffic model of district {}: the city's parameters, fitted at {}", district_, t->iso8601());
  return ok();
}

std::optional<UtcTime> TrafficService::city_fit_used() const {
  std::lock_guard lock(mu_);
  return city_fit_used_;
}

Status TrafficService::update(UtcTime now) {
  if (topo_.size() == 0) return ok();
  if (!district_.empty()) {
    // Every district names a window by its scheduled update time, whatever the scheduler's
    // jitter: the latest multiple of the period plus the grace at or before now.
    const auto period = from_seconds(config_.update_period_s);
    now = next_traffic_update(now - period, period, from_seconds(std::min(config_.update_grace_s, config_.update_period_s * 0.9)));
  }
  if (exchange_) {
    if (auto st = adopt_city_params(); !st) log_->warn("model parameters from the city not used: {}", st.error().message);
  }
  const auto refit = from_seconds(config_.refit_period_h * 3600.0);
  if ((!estimator_ && !district_estimator_) || (last_fit_ && now - *last_fit_ >= refit && !city_fit_used_)) {
    if (auto st = fit(now); !st) return st;
  }
  const auto max_age = from_seconds(config_.max_observation_age_s);
  std::vector<infer::SegmentMeasurement> meas;
  // Every live window, whether it enters the filter now or already did: the level the
  // window's empirical prior is drawn from. Camera windows (60 s) are longer than the update
  // period (10–30 s) in many sites, so most updates bring fewer than three new windows, and
  // the prior of every segment no camera sees fell back to the generic one (300 ± 900 veh/h)
  // on those updates.
  std::vector<infer::SegmentMeasurement> live;
  std::map<int, SegmentState> seen;  // the observed segments' own numbers
  for (SegmentState& s : live_.segments()) {
    const int idx = topo_.find(s.segment_id);
    if (idx < 0 || now - (s.window_start + s.window) > max_age) continue;
    // A window enters the filter once: later updates that still see it as the newest add
    // nothing new (the filter carries it), counting it again would shrink its uncertainty.
    const UtcTime window_end = s.window_start + s.window;
    auto used = used_window_end_.find(idx);
    infer::SegmentMeasurement m{idx, s.flow_vph, std::max(s.flow_sd_vph, 1.0), std::nullopt, std::max(s.speed_sd_mps, 0.1)};
    if (s.samples > 0) m.speed_mps = s.speed_mps;
    live.push_back(m);
    if (used == used_window_end_.end() || used->second < window_end || s.t_updated > used_updated_[idx]) {
      meas.push_back(m);
      used_window_end_[idx] = window_end;
      used_updated_[idx] = s.t_updated;
    }
    seen.emplace(idx, std::move(s));
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::string solver;
  auto u = solve(now, meas, live, solver);
  if (!u) return std::move(u).error().with_context("traffic update");
  auto snap = std::make_shared<TrafficSnapshot>();
  snap->update_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  snap->t = now;
  snap->period = std::chrono::duration_cast<Duration>(std::chrono::duration<double>(config_.update_period_s));
  snap->solver = solver;
  StoredTrafficState stored;
  stored.t = now;
  snap->ids.reserve(by_id_.size());
  snap->segments.reserve(by_id_.size());
  for (int i : by_id_) {
    auto e = u->segments[static_cast<std::size_t>(i)];
    // A district solves its own segments and the halo segments its junctions share; the rest
    // of its halo is another district's to say.
    if (district_estimator_ && !district_estimator_->owns(i) && !std::isfinite(e.flow_sd_vph)) continue;
    // One truth per segment: a segment a camera sees carries the camera's numbers (and their
    // standard errors) here as everywhere else. The inference used them as measurements for
    // the segments around it; its posterior for the seen segment itself is shrunk towards the
    // model's prior and would be a second, different flow for the same street.
    if (auto it = seen.find(i); it != seen.end()) {
      const SegmentState& o = it->second;
      e.flow_vph = o.flow_vph;
      e.flow_sd_vph = o.flow_sd_vph;
      if (o.samples > 0) {
        e.speed_mps = o.speed_mps;
        e.speed_sd_mps = o.speed_sd_mps;
      }
      e.observed = true;
    }
    snap->ids.push_back(topo_.ids[static_cast<std::size_t>(i)]);
    snap->segments.push_back(e);
    snap->observed += e.observed;
    stored.segments.push_back({topo_.ids[static_cast<std::size_t>(i)], e.flow_vph, e.flow_sd_vph, e.speed_mps, e.speed_sd_mps, e.observed});
  }
  if (exchange_) exchange_->published(*snap, district_estimator_->evidence(), with_city_);
  {
    std::lock_guard lock(mu_);
    snapshot_ = std::move(snap);
  }
  // Updates come once a period, give or take the scheduler: half a period's slack, so a store
  // period equal to the update period stores every update rather than every other one.
  const auto store_period = from_seconds(config_.store_period_s);
  const auto slack = from_seconds(config_.update_period_s / 2);
  if (last_stored_ && now - *last_stored_ + slack < store_period) return ok();
  last_stored_ = now;
  return store_.put(stored);
}

Result<infer::RoadUpdate> TrafficService::solve(UtcTime now, const std::vector<infer::SegmentMeasurement>& meas,
                                                const std::vector<infer::SegmentMeasurement>& live, std::string& solver) {
  if (!district_estimator_) {
    const auto method = config_.solver == config::TrafficSolver::kBeliefPropagation ? infer::SolveMethod::kBeliefPropagation
                                                                                    : infer::SolveMethod::kExact;
    const infer::MeasurementSums level = infer::measurement_sums(live, topo_.size());
    auto u = estimator_->update(now, meas, method, &level);
    if (u) solver = method == infer::SolveMethod::kExact ? "exact" : (u->used_bp ? "bp" : "bp→exact");
    return u;
  }
  // A district's window with its city (hub/infer/district.hpp): the city-wide prior, the
  // separator share, the separator's belief; alone when the city does not answer in time.
  infer::DistrictEstimator& d = *district_estimator_;
  const infer::MeasurementSums sums = d.sums(live);
  auto prior = exchange_->prior(now, sums);
  auto schur = d.eliminate(now, meas, prior ? *prior : infer::window_prior(d.params(), sums));
  if (!schur) return std::move(schur).error();
  auto beliefs = prior ? exchange_->beliefs(now, *schur) : std::nullopt;
  with_city_ = beliefs.has_value();
  solver = with_city_ ? "exact, with the city" : "exact, alone";
  return with_city_ ? d.complete(beliefs->first, beliefs->second) : d.complete_alone();
}

void TrafficService::start() {
  if (thread_.joinable() || topo_.size() == 0) return;
  stopping_ = false;
  thread_ = std::thread([this] { loop(); });
}

void TrafficService::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

UtcTime next_traffic_update(UtcTime now, Duration period, Duration grace) {
  // Windows end on multiples of the period (edges cut them on the minute); an update runs
  // `grace` after each end, once the windows that closed there have arrived.
  const int64_t p = period.count(), g = grace.count();
  const int64_t t = now.ns() - g;
  const int64_t floor_k = t >= 0 ? t / p : -((-t + p - 1) / p);
  return UtcTime::from_ns((floor_k + 1) * p + g);
}

void TrafficService::loop() {
  const auto period = from_seconds(config_.update_period_s);
  const auto grace = from_seconds(std::min(config_.update_grace_s, config_.update_period_s * 0.9));
  std::string last_error;
  for (;;) {
    if (auto st = update(clock_.utc_now()); !st) {
      if (st.error().message != last_error) log_->warn("traffic not updated: {}", st.error().message);
      last_error = st.error().message;
    } else {
      last_error.clear();
    }
    const UtcTime now = clock_.utc_now();
    const auto wait = std::chrono::duration_cast<std::chrono::nanoseconds>(next_traffic_update(now, period, grace) - now);
    std::unique_lock lock(mu_);
    if (wake_.wait_for(lock, std::max(wait, std::chrono::nanoseconds(std::chrono::milliseconds(1))), [this] { return stopping_; })) return;
  }
}

std::shared_ptr<const TrafficSnapshot> TrafficService::latest() const {
  std::lock_guard lock(mu_);
  return snapshot_;
}

infer::FitReport TrafficService::last_fit() const {
  std::lock_guard lock(mu_);
  return fit_report_;
}

}  // namespace livemap::hub
