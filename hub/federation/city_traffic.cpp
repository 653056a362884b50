#include "hub/federation/city_traffic.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "hub/federation/shares.hpp"

namespace livemap::hub::federation {

namespace fed = livemap::federation;

CityTraffic::CityTraffic(CityTrafficOptions options, const RoadGraph& graph, Store& store, const Clock& clock)
    : options_(std::move(options)), graph_(graph), store_(store), clock_(clock), log_(log::component("hub.city")) {}

CityTraffic::~CityTraffic() { stop(); }

Result<std::unique_ptr<CityTraffic>> CityTraffic::open(CityTrafficOptions options, const RoadGraph& graph, Store& store, const Clock& clock) {
  std::unique_ptr<CityTraffic> c(new CityTraffic(std::move(options), graph, store, clock));
  const auto names = graph.districts();
  if (names.empty()) return make_error(ErrorCode::kInvalidArgument, "road_graph: no segment names a district (property `district`)");
  for (const RoadSegment& s : graph.segments()) {
    if (s.district.empty()) return make_error(ErrorCode::kInvalidArgument, "road_graph: segment " + s.id + " names no district");
  }
  for (const std::string& d : names) {
    auto g = graph.district_graph(d);
    if (!g) return std::move(g).error();
    District& dist = c->districts_[d];
    dist.status.id = d;
    dist.graph = std::move(*g);
  }
  std::vector<std::pair<std::string, std::string>> ids;
  for (const RoadSegment& s : graph.segments()) {
    ids.emplace_back(s.id, s.district);
    ++c->districts_[s.district].status.segments;
  }
  std::sort(ids.begin(), ids.end());
  for (auto& [id, d] : ids) c->ids_.push_back(id), c->owner_.push_back(d);
  auto link = dds::CityLink::open(c->options_.link, c->options_.city_id, c->handlers());
  if (!link) return std::move(link).error().with_context("federation link");
  c->link_.store(std::shared_ptr<dds::CityLink>(std::move(*link)));
  c->log_->info("city hub over {} districts ({} segments)", names.size(), c->ids_.size());
  return c;
}

CityTraffic::District* CityTraffic::heard(const std::string& d, const char* what) {
  auto it = districts_.find(d);
  if (it == districts_.end()) {
    ++stats_.malformed;
    log_->warn("{} from district \"{}\", which the city's road graph does not name: ignored", what, d);
    return nullptr;
  }
  return &it->second;
}

dds::CityHandlers CityTraffic::handlers() {
  CityTraffic* raw = this;
  auto heard = [raw](const std::string& d, const char* what) { return raw->heard(d, what); };
  return {.on_health =
           [raw, heard](const fed::DistrictHealth& h) {
             std::lock_guard lock(raw->mu_);
             District* d = heard(h.district_id, "a heartbeat");
             if (!d) return;
             d->last_heard = raw->clock_.mono_now();
             d->status.last_health = h.t_sent;
             d->status.hub_id = h.hub_id;
             d->status.cameras_online = h.cameras_online;
           },
       .on_traffic =
           [raw, heard](const fed::DistrictTraffic& t) {
             {
               std::lock_guard lock(raw->mu_);
               District* d = heard(t.district_id, "traffic");
               if (!d) return;
               d->last_heard = raw->clock_.mono_now();
               d->status.last_window_ms = t.t.ms();
               d->status.solver = t.solver;
               d->own = t;
               raw->dirty_ = true;
             }
             raw->cv_.notify_all();
           },
       .on_sums =
           [raw, heard](const fed::WindowSums& s) {
             {
               std::lock_guard lock(raw->mu_);
               if (!heard(s.district_id, "window sums")) return;
               Window& w = raw->windows_[s.t.ms()];
               if (w.sums.empty()) w.first = raw->clock_.mono_now();
               w.sums[s.district_id] = s;
             }
             raw->cv_.notify_all();
           },
       .on_share =
           [raw, heard](const fed::SeparatorShare& s) {
             {
               std::lock_guard lock(raw->mu_);
               if (!heard(s.district_id, "a separator share")) return;
               Window& w = raw->windows_[s.t.ms()];
               if (w.sums.empty() && w.shares.empty()) w.first = raw->clock_.mono_now();
               w.shares[s.district_id] = s;
             }
             raw->cv_.notify_all();
           },
       .on_sky =
           [raw](const SkyObservation& o) {
             if (raw->options_.on_sky) raw->options_.on_sky(o);
           },
       .on_window =
           [raw](const SegmentObservation& o) {
             if (raw->options_.on_window) raw->options_.on_window(o);
           },
       .on_object =
           [raw](const ObjectState& o) {
             if (raw->options_.on_object) raw->options_.on_object(o);
           },
       .on_malformed =
           [raw](std::string_view topic, const Error& why) {
             std::lock_guard lock(raw->mu_);
             ++raw->stats_.malformed;
             raw->log_->warn("malformed {} sample: {}", topic, why.message);
           },
       .on_impersonation =
           [raw](std::string_view topic, const std::string& claimed, const std::string& partition) {
             std::lock_guard lock(raw->mu_);
             // Logged once per claim and sender; every refusal is counted.
             if (++raw->stats_.impersonations < 1000 && raw->impersonators_.emplace(claimed + "\n" + partition).second) {
               raw->log_->warn("refused {} claiming \"{}\" from the partition \"{}\": a district speaks only for itself", topic, claimed,
                               partition);
             }
           }};
}

Status CityTraffic::reopen(const dds::LinkOptions& link) {
  std::lock_guard reopening(reopen_mu_);
  if (auto old = link_.exchange(nullptr)) old->stop();  // the old participant goes with its last user
  auto fresh = dds::CityLink::open(link, options_.city_id, handlers());
  if (!fresh) return std::move(fresh).error().with_context("federation link");
  std::shared_ptr<dds::CityLink> l(std::move(*fresh));
  if (auto st = l->start(); !st) return st;
  std::map<std::string, fed::DistrictParams> params;
  {
    std::lock_guard lock(mu_);
    params = params_;
  }
  for (const auto& [name, r] : params) {
    if (auto st = l->publish(r); !st) log_->warn("model parameters for district {} not sent: {}", name, st.error().message);
  }
  link_.store(std::move(l));
  return ok();
}

Status CityTraffic::start() {
  if (auto st = link_.load()->start(); !st) return st;
  {
    std::lock_guard lock(mu_);
    stopping_ = false;
  }
  thread_ = std::thread([this] { loop(); });
  return ok();
}

void CityTraffic::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (auto l = link_.load()) l->stop();
}

bool CityTraffic::live(const District& d, MonoTime now) const { return d.last_heard && now - *d.last_heard < options_.stale_after; }

void CityTraffic::refit(UtcTime now) {
  // The whole city's topology over the city's store: what one hub over every camera fits.
  const infer::RoadTopology topo = infer::RoadTopology::from_graph(graph_);
  infer::FitReport report;
  auto params = fit_from_store(topo, store_, now, options_.history_days, &report);
  if (!params) {
    log_->warn("traffic model not fitted: {}", params.error().message);
    return;
  }
  std::map<std::string, fed::DistrictParams> records;
  for (const auto& [name, d] : districts_) {  // the names and shares never change after open
    const RoadGraph& share = d.graph;
    records[name] = params_record(name, now, *params, topo, [&share](const std::string& id) { return share.find(id) != nullptr; });
  }
  if (const auto link = link_.load()) {  // being reopened: reopen sends them
    for (const auto& [name, r] : records) {
      if (auto st = link->publish(r); !st) log_->warn("model parameters for district {} not sent: {}", name, st.error().message);
    }
  }
  log_->info("traffic model for the city's {} segments: {}; sent to {} districts", topo.size(), report.summary(), records.size());
  std::lock_guard lock(mu_);
  params_ = std::move(records);
  fit_report_ = report;
}

infer::RoadModelParams CityTraffic::stand_in_params(const std::string& district, const RoadGraph& share) const {
  auto it = params_.find(district);
  return it == params_.end() ? infer::RoadModelParams{} : params_of(it->second, infer::RoadTopology::from_graph(share));
}

infer::FitReport CityTraffic::last_fit() const {
  std::lock_guard lock(mu_);
  return fit_report_;
}

void CityTraffic::loop() {
  std::unique_lock lock(mu_);
  while (!stopping_) {
    if (!last_fit_ || clock_.mono_now() - *last_fit_ >= options_.refit_period) {
      last_fit_ = clock_.mono_now();
      lock.unlock();
      refit(clock_.utc_now());
      lock.lock();
      continue;
    }
    step(clock_.mono_now());
    if (dirty_) rebuild();
    cv_.wait_for(lock, std::chrono::milliseconds(100));
  }
}

void CityTraffic::step(MonoTime now) {
  for (auto& [name, d] : districts_) {
    const bool l = live(d, now);
    if (l != d.status.live) {
      if (l) {
        log_->info("district {} is back (hub {})", name, d.status.hub_id);
      } else {
        log_->warn("district {} is stale: silent for {:.1f} s; the city infers its {} segments without its cameras", name,
                   d.last_heard ? std::chrono::duration<double>(now - *d.last_heard).count() : 0.0, d.status.segments);
      }
      d.status.live = l;
      dirty_ = true;
    }
  }
  // The city waits less than a district does for each answer, so a silent district makes the
  // city stand in for it while the others are still waiting for the city.
  const Duration phase = options_.timeout * 2 / 5;
  for (auto& [t_ms, w] : windows_) {
    if (w.solved) continue;
    const UtcTime t = UtcTime::from_ms(t_ms);
    if (!w.prior) {
      bool all = true;
      for (const auto& [name, d] : districts_) {
        if (d.status.live && !w.sums.count(name)) all = false;
      }
      if (!all && now - w.first < phase) continue;
      if (!all) ++stats_.partial_priors;
      infer::MeasurementSums total;
      for (const auto& [name, s] : w.sums) {
        total += infer::MeasurementSums{static_cast<int>(s.flows), static_cast<int>(s.speeds), s.flow_sum, s.flow_sq, s.speed_sum, s.speed_sq};
      }
      w.prior = infer::window_prior(infer::RoadModelParams{}, total);
      w.prior_sent = now;
      const fed::WindowPrior p{options_.city_id, t, w.prior->flow_vph, w.prior->flow_sd_vph, w.prior->speed_mps, w.prior->speed_sd_mps};
      const auto link = link_.load();
      if (!link) {
        log_->warn("window {}: prior not sent: the federation link is being reopened", t.iso8601());
      } else if (auto st = link->publish(p); !st) {
        log_->warn("window {}: prior not sent: {}", t.iso8601(), st.error().message);
      }
    }
    bool all = true;
    for (const auto& [name, s] : w.sums) {
      if (!w.shares.count(name)) all = false;
    }
    if (!all && now - w.prior_sent < phase) continue;
    solve(t, w);
    w.solved = true;
  }
  // Windows kept a while after they are solved: a late share must not open its window again.
  const int64_t newest = windows_.empty() ? 0 : windows_.rbegin()->first;
  for (auto it = windows_.begin(); it != windows_.end();) {
    it = newest - it->first > 15 * 60 * 1000 ? windows_.erase(it) : std::next(it);
  }
}

void CityTraffic::solve(UtcTime t, Window& w) {
  const auto t0 = std::chrono::steady_clock::now();
  infer::SeparatorSystem flow, speed;
  std::map<std::string, infer::DistrictSchur> shares;
  for (const auto& [name, s] : w.shares) {
    auto schur = from_share(s);
    if (!schur) {
      ++stats_.malformed;
      log_->warn("window {}: {}", t.iso8601(), schur.error().message);
      continue;
    }
    flow.add(schur->flow);
    speed.add(schur->speed);
    shares.emplace(name, std::move(*schur));
  }
  // Stand-ins for the districts that sent no share: their last evidence, no cameras.
  std::map<std::string, infer::DistrictSchur> standing;
  for (auto& [name, d] : districts_) {
    if (shares.count(name)) {
      d.estimator.reset();
      continue;
    }
    if (!d.estimator) {
      auto e = infer::DistrictEstimator::create(d.graph, name, stand_in_params(name, d.graph));
      if (!e) {
        log_->error("window {}: no stand-in for district {}: {}", t.iso8601(), name, e.error().message);
        continue;
      }
      d.estimator = std::make_unique<infer::DistrictEstimator>(std::move(*e));
      if (d.own) d.estimator->restore(evidence_of(*d.own), d.own->t);
    }
    auto schur = d.estimator->eliminate(t, {}, *w.prior);
    if (!schur) {
      log_->error("window {}: stand-in for district {}: {}", t.iso8601(), name, schur.error().message);
      d.estimator.reset();
      continue;
    }
    flow.add(schur->flow);
    speed.add(schur->speed);
    standing.emplace(name, std::move(*schur));
  }
  if (auto st = flow.solve(); !st) {
    log_->error("window {}: the city's separator system (flow): {}", t.iso8601(), st.error().message);
    return;
  }
  if (auto st = speed.solve(); !st) {
    log_->error("window {}: the city's separator system (speed): {}", t.iso8601(), st.error().message);
    return;
  }
  for (const auto& [name, s] : shares) {
    auto fb = flow.belief(s.flow.keys);
    auto sb = speed.belief(s.speed.keys);
    if (!fb || !sb) continue;
    const auto link = link_.load();
    if (!link) break;  // being reopened: the districts solve this window alone
    if (auto st = link->publish(to_belief(name, t, *fb, *sb)); !st) {
      log_->warn("window {}: belief for district {} not sent: {}", t.iso8601(), name, st.error().message);
    }
  }
  for (const auto& [name, schur] : standing) {
    District& d = districts_.at(name);
    auto fb = flow.belief(schur.flow.keys);
    auto sb = speed.belief(schur.speed.keys);
    auto u = fb && sb ? d.estimator->complete(*fb, *sb) : Result<infer::RoadUpdate>(make_error(ErrorCode::kInvalidArgument, "no belief"));
    if (!u) {
      log_->error("window {}: stand-in for district {}: {}", t.iso8601(), name, u.error().message);
      d.estimator.reset();
      continue;
    }
    const infer::DistrictEvidence ev = d.estimator->evidence();  // its own segments, in topology order
    fed::DistrictTraffic out;
    out.district_id = name;
    out.t = t;
    out.period = d.own ? d.own->period : Duration{};
    out.solver = "stand-in";
    for (int s = 0, i = 0; s < d.estimator->topology().size(); ++s) {
      if (!d.estimator->owns(s)) continue;
      infer::SegmentEstimate e = u->segments[static_cast<std::size_t>(s)];
      e.observed = false;  // none of its cameras
      out.segments.push_back(segment_record(e, ev, static_cast<std::size_t>(i++)));
    }
    d.standin = std::move(out);
    dirty_ = true;
  }
  stats_.last_solve_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  stats_.separator_size = flow.size();
  ++stats_.windows;
  if (!standing.empty()) ++stats_.stand_in_windows;
}

}  // namespace livemap::hub::federation

namespace livemap::hub::federation {

void CityTraffic::rebuild() {
  dirty_ = false;
  // Per district, its newer result: its own window, or the city's stand-in for it.
  struct Source {
    const fed::DistrictTraffic* traffic = nullptr;
    std::unordered_map<std::string, std::size_t> at;
    bool stale = false;
  };
  std::map<std::string, Source> src;
  UtcTime newest;
  Duration period{};
  bool any = false;
  for (auto& [name, d] : districts_) {
    Source s;
    if (d.own && (!d.standin || d.own->t >= d.standin->t)) s.traffic = &*d.own;
    else if (d.standin) s.traffic = &*d.standin;
    d.status.stand_in = s.traffic && s.traffic == (d.standin ? &*d.standin : nullptr);
    s.stale = !d.status.live;
    if (s.traffic) {
      for (std::size_t i = 0; i < s.traffic->segments.size(); ++i) s.at[s.traffic->segments[i].segment_id] = i;
      if (!any || s.traffic->t > newest) newest = s.traffic->t, period = s.traffic->period;
      any = true;
    }
    src.emplace(name, std::move(s));
  }
  if (!any) return;
  auto snap = std::make_shared<TrafficSnapshot>();
  snap->t = newest;
  snap->period = period;
  snap->solver = "federated";
  for (std::size_t i = 0; i < ids_.size(); ++i) {
    const Source& s = src.at(owner_[i]);
    if (!s.traffic) continue;
    auto it = s.at.find(ids_[i]);
    if (it == s.at.end()) continue;
    const fed::SegmentEstimate& e = s.traffic->segments[it->second];
    infer::SegmentEstimate out{e.flow_vph, e.flow_sd_vph, e.speed_mps, e.speed_sd_mps, e.observed, s.stale};
    snap->ids.push_back(ids_[i]);
    snap->segments.push_back(out);
    snap->observed += out.observed;
  }
  snapshot_ = snap;
  // Stored once per window and store period: a window is complete when every district has a
  // result for it (its own or a stand-in's).
  bool complete = true;
  for (const auto& [name, s] : src) {
    if (!s.traffic || s.traffic->t < newest) complete = false;
  }
  const Duration slack = period / 2;
  if (!complete || (last_stored_ && (newest <= *last_stored_ || newest - *last_stored_ + slack < options_.store_period))) return;
  StoredTrafficState stored;
  stored.t = newest;
  for (std::size_t i = 0; i < snap->ids.size(); ++i) {
    const infer::SegmentEstimate& e = snap->segments[i];
    stored.segments.push_back({snap->ids[i], e.flow_vph, e.flow_sd_vph, e.speed_mps, e.speed_sd_mps, e.observed});
  }
  last_stored_ = newest;
  if (auto st = store_.put(stored); !st) log_->warn("city traffic at {} not stored: {}", newest.iso8601(), st.error().message);
}

std::shared_ptr<const TrafficSnapshot> CityTraffic::latest() const {
  std::lock_guard lock(mu_);
  return snapshot_;
}

std::vector<DistrictStatus> CityTraffic::districts() const {
  std::lock_guard lock(mu_);
  std::vector<DistrictStatus> out;
  for (const auto& [name, d] : districts_) out.push_back(d.status);
  return out;
}

CityStats CityTraffic::stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}

}  // namespace livemap::hub::federation
