#include "hub/live/live_map.hpp"

#include <algorithm>
#include <cmath>

namespace livemap::hub {

bool better_count_view(const SegmentObservation& a, const SegmentObservation& b, uint32_t most_samples) {
  // Views that measured fewer than 80 % of the most objects miss some (part of the segment out
  // of view, a far camera's misses); more objects is no better, since a view that loses
  // objects and finds them again as new ones measures more. Among the rest, the one that
  // follows each object longest: the fewest lost.
  const bool a_full = 5u * a.samples >= 4u * most_samples, b_full = 5u * b.samples >= 4u * most_samples;
  if (a_full != b_full) return a_full;
  const bool a_timed = a.time_spent_s > 0 && a.samples > 0, b_timed = b.time_spent_s > 0 && b.samples > 0;
  if (a_timed != b_timed) return a_timed;
  if (a_timed) {
    const double da = a.time_spent_s / a.samples, db = b.time_spent_s / b.samples;
    if (da != db) return da > db;
  }
  if (a.samples != b.samples) return a.samples > b.samples;
  if (a.count != b.count) return a.count > b.count;
  return a.camera_id < b.camera_id;
}

SegmentState fuse(const std::string& segment_id, const std::vector<std::pair<SegmentObservation, UtcTime>>& obs,
                  const std::string& count_camera) {
  SegmentState s;
  s.segment_id = segment_id;
  if (obs.empty()) return s;
  // Only windows that overlap the newest one are fused: an old window of a camera that stopped
  // reporting must not drag the state back.
  UtcTime newest_end;
  for (const auto& [o, t] : obs) newest_end = std::max(newest_end, o.window_start + o.window);
  const SegmentObservation* best = nullptr;
  const SegmentObservation* chosen = nullptr;
  double speed_n = 0, speed2_n = 0;
  uint32_t most_samples = 0;
  for (const auto& [o, t] : obs) {
    if (o.window_start + o.window + o.window >= newest_end) most_samples = std::max<uint32_t>(most_samples, o.samples);
  }
  for (const auto& [o, t] : obs) {
    const UtcTime end = o.window_start + o.window;
    if (end + o.window < newest_end) continue;  // more than one window behind the newest
    s.cameras.push_back(o.camera_id);
    if (o.window_start >= s.window_start) {
      s.window_start = o.window_start;
      s.window = o.window;
    }
    s.t_updated = std::max(s.t_updated, t);
    // Counts once: two cameras on one segment see the same vehicles, so the count (and the
    // flow, density and occupancy made from it) is the best view's, never a sum
    // (better_count_view).
    if (!best || better_count_view(o, *best, most_samples)) best = &o;
    if (!count_camera.empty() && o.camera_id == count_camera) chosen = &o;
    // Speeds of the same vehicles from two views are samples of one mean: pooled.
    s.samples += o.samples;
    speed_n += o.speed_mean_mps * o.samples;
    speed2_n += (o.speed_sd_mps * o.speed_sd_mps + o.speed_mean_mps * o.speed_mean_mps) * o.samples;
  }
  if (chosen) best = chosen;
  if (best) {
    s.count_camera = best->camera_id;
    s.count = best->count;
    for (std::size_t c = 0; c < kObjectClassCount; ++c) s.counts_by_class[c] = best->counts_by_class[c];
    s.flow_vph = best->flow_vph;
    s.density_vpkm = best->density_vpkm;
    s.occupancy = best->occupancy;
    // Poisson: a count n over w seconds gives a flow sd of sqrt(n) * 3600 / w.
    const double w = std::chrono::duration<double>(best->window).count();
    if (w > 0) s.flow_sd_vph = std::sqrt(std::max<double>(best->count, 1.0)) * 3600.0 / w;
  }
  if (s.samples > 0) {
    const double n = static_cast<double>(s.samples);
    s.speed_mps = speed_n / n;
    s.speed_spread_mps = std::sqrt(std::max(0.0, speed2_n / n - s.speed_mps * s.speed_mps));
    s.speed_sd_mps = s.speed_spread_mps / std::sqrt(n);
  }
  std::sort(s.cameras.begin(), s.cameras.end());
  return s;
}

LiveMap::LiveMap(Duration object_ttl, std::size_t max_objects_per_camera, Duration max_track_id_age, fusion::FusionConfig fusion)
    : object_ttl_(object_ttl), max_objects_per_camera_(max_objects_per_camera), max_track_id_age_(max_track_id_age), fusion_(fusion) {}

void LiveMap::set_count_views(std::map<std::string, std::string> views) {
  std::lock_guard lock(mu_);
  count_views_ = std::move(views);
  for (const auto& [segment, camera] : count_views_) {
    if (segments_.contains(segment)) dirty_segments_.insert(segment);
  }
  ++version_;
}

bool LiveMap::on_segment(const SegmentObservation& o, UtcTime received) {
  std::lock_guard lock(mu_);
  auto& per_camera = segments_[o.segment_id];
  auto it = per_camera.find(o.camera_id);
  if (it != per_camera.end() && it->second.first.window_start > o.window_start) return false;
  per_camera[o.camera_id] = {o, received};
  dirty_segments_.insert(o.segment_id);
  ++version_;
  return true;
}

LiveMap::Admission LiveMap::on_object(const ObjectState& s, double lon, double lat, UtcTime received, MonoTime received_mono) {
  std::lock_guard lock(mu_);
  const ObjectKey key{s.camera_id, s.track_id};
  if (max_track_id_age_ > Duration::zero() && retired_.count(key)) return Admission::kTrackIdRetired;
  auto it = objects_.find(key);
  if (it != objects_.end()) {
    if (it->second.state.t_capture > s.t_capture) return Admission::kAccepted;  // out of order
    const UtcTime first = it->second.t_first;
    if (max_track_id_age_ > Duration::zero() && s.t_capture - first > max_track_id_age_) {
      // Kept no longer: the map and the stream drop it at the next expiry pass.
      constexpr std::size_t kMaxRetired = 100'000;
      ++objects_over_age_;
      retired_.insert(key);
      retired_order_.push_back(key);
      if (retired_order_.size() > kMaxRetired) {
        retired_.erase(retired_order_.front());
        retired_order_.pop_front();
      }
      it->second.received_mono = MonoTime{};  // expired
      queue_for_fusion(Forget{key.first, key.second});
      ++version_;
      return Admission::kTrackIdRetired;
    }
    it->second = LiveObject{s, lon, lat, received, received_mono, first};
    queue_for_fusion(std::pair{s, received});
  } else {
    std::size_t& n = objects_per_camera_[s.camera_id];
    if (n >= max_objects_per_camera_) {
      ++objects_refused_;
      return Admission::kCameraFull;
    }
    ++n;
    objects_.emplace(key, LiveObject{s, lon, lat, received, received_mono, s.t_capture});
    queue_for_fusion(std::pair{s, received});
  }
  ++version_;
  return Admission::kAccepted;
}

uint64_t LiveMap::objects_over_age() const {
  std::lock_guard lock(mu_);
  return objects_over_age_;
}

uint64_t LiveMap::objects_refused() const {
  std::lock_guard lock(mu_);
  return objects_refused_;
}

SegmentState LiveMap::fused_locked(const std::string& id) const {
  std::vector<std::pair<SegmentObservation, UtcTime>> obs;
  for (const auto& [camera, entry] : segments_.at(id)) obs.push_back(entry);
  const auto view = count_views_.find(id);
  return hub::fuse(id, obs, view == count_views_.end() ? std::string() : view->second);  // the segment fusion, not the member
}

std::vector<SegmentState> LiveMap::segments() const {
  std::lock_guard lock(mu_);
  std::vector<SegmentState> out;
  out.reserve(segments_.size());
  for (const auto& [id, per_camera] : segments_) out.push_back(fused_locked(id));
  return out;
}

std::optional<SegmentState> LiveMap::segment(const std::string& id) const {
  std::lock_guard lock(mu_);
  if (!segments_.count(id)) return std::nullopt;
  return fused_locked(id);
}

std::vector<LiveObject> LiveMap::objects(MonoTime now) const {
  std::lock_guard lock(mu_);
  std::vector<LiveObject> out;
  for (const auto& [key, o] : objects_) {
    if (now - o.received_mono <= object_ttl_) out.push_back(o);
  }
  return out;
}

LiveChanges LiveMap::take_changes(MonoTime now) {
  std::lock_guard lock(mu_);
  LiveChanges c;
  for (const auto& id : dirty_segments_) c.segments.push_back(fused_locked(id));
  dirty_segments_.clear();
  for (uint64_t id : dirty_fused_) {
    auto it = fused_.find(id);
    if (it != fused_.end()) c.objects.push_back(it->second);
  }
  dirty_fused_.clear();
  c.objects_gone.assign(gone_fused_.begin(), gone_fused_.end());
  gone_fused_.clear();
  for (auto it = objects_.begin(); it != objects_.end();) {
    if (now - it->second.received_mono > object_ttl_) {
      if (auto n = objects_per_camera_.find(it->first.first); n != objects_per_camera_.end() && --n->second == 0) objects_per_camera_.erase(n);
      it = objects_.erase(it);
      ++version_;
    } else {
      ++it;
    }
  }
  return c;
}

void LiveMap::queue_for_fusion(FusionInput in) {
  // Bounded even when nothing calls fuse(): past the bound the queue is applied here, if
  // fusion is free (never waiting for it: fuse() holds it while it takes mu_).
  constexpr std::size_t kMaxPending = 200'000;
  bool full = false;
  {
    std::lock_guard lock(pending_mu_);
    pending_.push_back(std::move(in));
    full = pending_.size() > kMaxPending;
  }
  if (full) {
    std::unique_lock fusion_lock(fusion_mu_, std::try_to_lock);
    if (fusion_lock.owns_lock()) drain_fusion_input();
  }
}

void LiveMap::drain_fusion_input() const {
  std::vector<FusionInput> in;
  {
    std::lock_guard lock(pending_mu_);
    in.swap(pending_);
  }
  for (auto& item : in) {
    if (auto* o = std::get_if<std::pair<ObjectState, UtcTime>>(&item)) {
      fusion_.observe(o->first, o->second);
    } else if (auto* f = std::get_if<Forget>(&item)) {
      fusion_.forget(f->camera, f->track);
    } else if (auto* c = std::get_if<Coverage>(&item)) {
      fusion_.set_coverage(c->camera, std::move(c->ring));
    }
  }
}

void LiveMap::fuse(UtcTime now, const LonLatFn& lonlat) {
  std::lock_guard fusion_lock(fusion_mu_);
  drain_fusion_input();
  fusion_.update(now);
  std::map<uint64_t, LiveFused> next;
  for (const auto& o : fusion_.objects()) {
    const auto ll = lonlat(o.position.x(), o.position.y());
    if (!ll) continue;
    next.emplace_hint(next.end(), o.id, LiveFused{o, ll->first, ll->second});
  }
  std::lock_guard lock(mu_);
  for (const auto& [id, f] : next) {
    dirty_fused_.insert(id);
    gone_fused_.erase(id);
  }
  for (const auto& [id, f] : fused_) {
    if (!next.count(id)) {
      gone_fused_.insert(id);
      dirty_fused_.erase(id);
    }
  }
  if (!next.empty() || !fused_.empty()) ++version_;
  fused_ = std::move(next);
}

std::vector<LiveFused> LiveMap::fused_objects() const {
  std::lock_guard lock(mu_);
  std::vector<LiveFused> out;
  out.reserve(fused_.size());
  for (const auto& [id, f] : fused_) out.push_back(f);
  return out;
}

std::vector<fusion::CameraCheck> LiveMap::camera_checks() const {
  std::lock_guard lock(fusion_mu_);
  drain_fusion_input();
  return fusion_.camera_checks();
}

void LiveMap::set_camera_coverage(const std::string& camera, const std::vector<Vec2>& ring) {
  std::vector<Eigen::Vector2d> r;
  r.reserve(ring.size());
  for (const Vec2& v : ring) r.emplace_back(v.x, v.y);
  queue_for_fusion(Coverage{camera, std::move(r)});
}

std::map<std::string, fusion::CoverageCheck> LiveMap::coverage_checks() const {
  std::lock_guard lock(fusion_mu_);
  drain_fusion_input();
  return fusion_.coverage_checks();
}

std::map<std::string, fusion::CameraInputStats> LiveMap::fusion_input_stats() const {
  std::lock_guard lock(fusion_mu_);
  drain_fusion_input();
  return fusion_.input_stats();
}

fusion::FusionStats LiveMap::fusion_stats() const {
  std::lock_guard lock(fusion_mu_);
  drain_fusion_input();
  return fusion_.stats();
}

uint64_t LiveMap::version() const {
  std::lock_guard lock(mu_);
  return version_;
}

}  // namespace livemap::hub
