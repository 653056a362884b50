#include "hub/federation/district_exchange.hpp"

#include <cmath>

#include "hub/federation/shares.hpp"

namespace livemap::hub::federation {

namespace fed = livemap::federation;

DistrictExchange::DistrictExchange(DistrictExchangeOptions options, const Clock& clock, std::function<uint32_t()> cameras_online)
    : options_(std::move(options)), clock_(clock), cameras_online_(std::move(cameras_online)), log_(log::component("hub.district")) {}

DistrictExchange::~DistrictExchange() { stop(); }

Result<std::unique_ptr<DistrictExchange>> DistrictExchange::open(DistrictExchangeOptions options, const Clock& clock,
                                                                 std::function<uint32_t()> cameras_online, Store* store) {
  std::unique_ptr<DistrictExchange> x(new DistrictExchange(std::move(options), clock, std::move(cameras_online)));
  x->store_ = store;
  auto link = dds::DistrictLink::open(x->options_.link, x->options_.district, x->handlers());
  if (!link) return std::move(link).error().with_context("federation link");
  x->link_.store(std::shared_ptr<dds::DistrictLink>(std::move(*link)));
  return x;
}

dds::DistrictHandlers DistrictExchange::handlers() {
  DistrictExchange* raw = this;
  return {.on_prior =
           [raw](const fed::WindowPrior& p) {
             {
               std::lock_guard lock(raw->mu_);
               raw->priors_[p.t.ms()] = p;
               raw->last_contact_ms_ = raw->clock_.utc_now().ms();
               while (raw->priors_.size() > 8) raw->priors_.erase(raw->priors_.begin());
             }
             raw->cv_.notify_all();
           },
       .on_belief =
           [raw](const fed::SeparatorBelief& b) {
             {
               std::lock_guard lock(raw->mu_);
               raw->beliefs_[b.t.ms()] = b;
               raw->last_contact_ms_ = raw->clock_.utc_now().ms();
               while (raw->beliefs_.size() > 8) raw->beliefs_.erase(raw->beliefs_.begin());
             }
             raw->cv_.notify_all();
           },
       .on_params =
           [raw](const fed::DistrictParams& p) {
             std::lock_guard lock(raw->mu_);
             if (!raw->params_ || raw->params_->t_fit < p.t_fit) raw->params_ = p;
           },
       .on_window = !options_.on_border_window ? std::function<void(const SegmentObservation&)>()
                                                  : [raw](const SegmentObservation& o) {
                                                      if (!raw->options_.on_border_window(o)) return;
                                                      std::lock_guard lock(raw->mu_);
                                                      ++raw->stats_.border_windows;
                                                    }};
}

Status DistrictExchange::reopen(const dds::LinkOptions& link) {
  std::lock_guard reopening(reopen_mu_);
  if (auto old = link_.exchange(nullptr)) old->stop();  // the old participant goes with its last user
  auto fresh = dds::DistrictLink::open(link, options_.district, handlers());
  if (!fresh) return std::move(fresh).error().with_context("federation link");
  std::shared_ptr<dds::DistrictLink> l(std::move(*fresh));
  if (auto st = l->start(); !st) return st;
  link_.store(std::move(l));
  ++link_generation_;
  return ok();
}

Status DistrictExchange::start() {
  if (auto st = link_.load()->start(); !st) return st;
  {
    std::lock_guard lock(mu_);
    stopping_ = false;
  }
  health_ = std::thread([this] { health_loop(); });
  return ok();
}

void DistrictExchange::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (health_.joinable()) health_.join();
  if (auto l = link_.load()) l->stop();
}

void DistrictExchange::heartbeat() {
  fed::DistrictHealth h{.district_id = options_.district, .hub_id = options_.hub_id, .t_sent = clock_.utc_now(),
                        .segments = owned_.load(), .cameras_online = cameras_online_ ? cameras_online_() : 0,
                        .last_window_ms = last_window_ms_.load()};
  const auto l = link_.load();
  if (!l) return;
  if (auto st = l->publish(h); !st) log_->warn("district heartbeat not sent: {}", st.error().message);
}

void DistrictExchange::health_loop() {
  // Each city hub that matches gets every window received since the city last answered a
  // window (it may have died just after), less a margin: its store settles the duplicates.
  constexpr auto kReplayMargin = std::chrono::seconds(30);
  const UtcTime started = clock_.utc_now();
  uint32_t matches = 0;
  uint64_t generation = link_generation_.load();
  bool connected = false;
  for (;;) {
    heartbeat();
    const auto l = link_.load();
    if (generation != link_generation_.load()) {
      generation = link_generation_.load();
      matches = 0;  // a reopened link: its first city is a city that came back
    }
    const uint32_t now_matches = l ? l->city_matches() : 0;
    const bool now_connected = l && l->city_connected();
    if (now_matches > matches) {
      const int64_t contact = last_contact_ms_.load();
      replay((contact > 0 ? UtcTime::from_ms(contact) : started) - kReplayMargin);
    }
    if (!now_connected && connected) log_->warn("the city hub is gone; what arrives meanwhile is replayed to it when it is back");
    matches = now_matches;
    connected = now_connected;
    std::unique_lock lock(mu_);
    if (cv_.wait_for(lock, options_.health_period, [this] { return stopping_; })) return;
  }
}

void DistrictExchange::replay(UtcTime from) {
  if (!store_) return;
  constexpr std::size_t kPage = 5000;
  std::size_t sent = 0;
  for (std::size_t offset = 0;; offset += kPage) {
    auto page = store_->segment_observations_received(from, offset, kPage);
    if (!page) {
      log_->warn("replay to the city hub stopped: {}", page.error().message);
      break;
    }
    for (const SegmentObservation& o : *page) forward(o);
    sent += page->size();
    if (page->size() < kPage) break;
    heartbeat();  // a long replay must not make the city take this district for silent
  }
  {
    std::lock_guard lock(mu_);
    ++stats_.replays;
    stats_.windows_replayed += sent;
  }
  if (sent) log_->info("replayed {} windows received since {} to the city hub", sent, from.iso8601());
}

std::optional<infer::WindowPrior> DistrictExchange::prior(UtcTime t, const infer::MeasurementSums& s) {
  const auto link = link_.load();
  if (!link || !link->city_connected()) return std::nullopt;
  fed::WindowSums w{.district_id = options_.district, .t = t, .flows = static_cast<uint32_t>(s.flows), .speeds = static_cast<uint32_t>(s.speeds),
                    .flow_sum = s.flow_sum, .flow_sq = s.flow_sq, .speed_sum = s.speed_sum, .speed_sq = s.speed_sq};
  if (auto st = link->publish(w); !st) {
    log_->warn("window {}: sums not sent: {}", t.iso8601(), st.error().message);
    return std::nullopt;
  }
  std::unique_lock lock(mu_);
  if (!cv_.wait_for(lock, options_.timeout, [&] { return stopping_ || priors_.count(t.ms()); }) || stopping_) {
    log_->warn("window {}: no prior from the city hub within {:.1f} s; solving alone", t.iso8601(), std::chrono::duration<double>(options_.timeout).count());
    return std::nullopt;
  }
  const fed::WindowPrior& p = priors_.at(t.ms());
  return infer::WindowPrior{p.flow_vph, p.flow_sd_vph, p.speed_mps, p.speed_sd_mps};
}

std::optional<std::pair<infer::SeparatorBelief, infer::SeparatorBelief>> DistrictExchange::beliefs(UtcTime t, const infer::DistrictSchur& schur) {
  if (schur.flow.keys.size() > fed::kMaxSeparator) {
    log_->error("window {}: {} separator segments, a share holds at most {}; solving alone", t.iso8601(), schur.flow.keys.size(), fed::kMaxSeparator);
    return std::nullopt;
  }
  const auto link = link_.load();
  if (!link) return std::nullopt;
  if (auto st = link->publish(to_share(options_.district, t, schur)); !st) {
    log_->warn("window {}: separator share not sent: {}", t.iso8601(), st.error().message);
    return std::nullopt;
  }
  std::unique_lock lock(mu_);
  if (!cv_.wait_for(lock, options_.timeout, [&] { return stopping_ || beliefs_.count(t.ms()); }) || stopping_) {
    log_->warn("window {}: no separator belief from the city hub within {:.1f} s; solving alone", t.iso8601(), std::chrono::duration<double>(options_.timeout).count());
    return std::nullopt;
  }
  const fed::SeparatorBelief b = beliefs_.at(t.ms());
  lock.unlock();
  if (b.keys != schur.flow.keys) {
    log_->warn("window {}: the city's belief names other separator segments than this district's share; solving alone", t.iso8601());
    return std::nullopt;
  }
  return from_belief(b);
}

void DistrictExchange::published(const TrafficSnapshot& snap, const infer::DistrictEvidence& ev, bool with_city) {
  fed::DistrictTraffic out;
  out.district_id = options_.district;
  out.t = snap.t;
  out.period = snap.period;
  out.solver = with_city ? "city" : "alone";
  out.segments.reserve(ev.ids.size());
  for (std::size_t i = 0; i < ev.ids.size(); ++i) {
    if (const infer::SegmentEstimate* e = snap.find(ev.ids[i])) out.segments.push_back(segment_record(*e, ev, i));
  }
  owned_ = static_cast<uint32_t>(out.segments.size());
  last_window_ms_ = snap.t.ms();
  {
    std::lock_guard lock(mu_);
    (with_city ? stats_.windows_with_city : stats_.windows_alone)++;
  }
  const auto link = link_.load();
  if (!link) return;
  if (auto st = link->publish(out); !st) log_->warn("window {}: district traffic not sent: {}", snap.t.iso8601(), st.error().message);
}

void DistrictExchange::forward(const SkyObservation& o) {
  const auto link = link_.load();
  if (!link) return;
  if (auto st = link->publish(o); !st) log_->warn("sky window of {} not forwarded to the city: {}", o.camera_id, st.error().message);
}

void DistrictExchange::forward(const SegmentObservation& o) {
  const auto link = link_.load();
  if (!link) return;  // being reopened: replayed once the new link meets the city
  if (auto st = link->publish(o); !st) {
    log_->warn("window {}/{} of {} not forwarded to the city: {}", o.camera_id, o.seq, o.segment_id, st.error().message);
  }
}

DistrictExchangeStats DistrictExchange::stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}

}  // namespace livemap::hub::federation

namespace livemap::hub::federation {

// A fused object as one track of its district: what the city's live map fuses with the
// neighbouring districts' tracks where cameras on both sides of a border see one object.
std::optional<UtcTime> DistrictExchange::city_fit() const {
  std::lock_guard lock(mu_);
  return params_ ? std::optional<UtcTime>(params_->t_fit) : std::nullopt;
}

std::optional<infer::RoadModelParams> DistrictExchange::city_params(const infer::RoadTopology& topo) const {
  std::lock_guard lock(mu_);
  if (!params_) return std::nullopt;
  return params_of(*params_, topo);
}

ObjectState district_track(const std::string& district, const fusion::FusedObject& f) {
  ObjectState s;
  s.camera_id = district;
  s.track_id = f.id;
  s.t_capture = f.t;
  s.object_class = f.object_class;
  s.position_in_site_m = Vec3{f.position.x(), f.position.y(), f.z};
  s.velocity_in_site_mps = Vec2{f.velocity.x(), f.velocity.y()};
  s.heading_deg = f.heading_deg;
  s.length_m = f.length_m;
  s.width_m = f.width_m;
  s.height_m = f.height_m;
  s.confidence = f.confidence;
  s.segment_id = f.segment_id;
  s.position_sd = error_ellipse(f.covariance(0, 0), f.covariance(0, 1), f.covariance(1, 1));
  return s;
}

void DistrictExchange::forward(const std::vector<LiveFused>& changed, const std::vector<uint64_t>& gone) {
  const auto link = link_.load();
  if (!link) return;
  uint64_t sent = 0;
  std::string first_error;
  for (const LiveFused& f : changed) {
    if (auto st = link->publish(district_track(options_.district, f.object)); st) {
      ++sent;
    } else if (first_error.empty()) {
      first_error = st.error().message;
    }
  }
  for (const uint64_t id : gone) link->retire_object(id);
  if (!first_error.empty()) log_->warn("live objects not all forwarded to the city: {}", first_error);
  std::lock_guard lock(mu_);
  stats_.objects_forwarded += sent;
}

}  // namespace livemap::hub::federation
