#include "hub/live/camera_registry.hpp"

#include <algorithm>
#include <cstdlib>

namespace livemap::hub {

void ClockFilter::add(int64_t sample_ms) {
  const auto est = offset_ms();
  if (est && sample_ms < *est - kStepMs) {
    if (++below_ >= kStepConfirm) {
      // The edge clock stepped back: keep only the samples taken since.
      samples_.erase(samples_.begin(), samples_.end() - static_cast<std::ptrdiff_t>(below_ - 1));
      below_ = 0;
      ++steps_;
    }
  } else {
    if (est && sample_ms > *est + kStepMs) ++steps_;  // forward: the maximum takes it at once
    below_ = 0;
  }
  samples_.push_back(sample_ms);
  if (samples_.size() > kWindow) samples_.erase(samples_.begin());
}

std::optional<int64_t> ClockFilter::offset_ms() const {
  if (samples_.empty()) return std::nullopt;
  // While a step back is being confirmed, its samples do not count.
  const auto end = samples_.end() - static_cast<std::ptrdiff_t>(std::min(below_, samples_.size() - 1));
  return *std::max_element(samples_.begin(), end);
}

CameraRegistry::CameraRegistry(std::vector<config::RegisteredCamera> cameras, Duration offline_after, Duration clock_fault_above)
    : offline_after_(offline_after), clock_fault_above_(clock_fault_above) {
  for (auto& c : cameras) {
    std::string id = c.id;
    entries_.emplace(std::move(id), Entry{std::move(c), std::nullopt, std::nullopt, std::nullopt, {}});
  }
}

bool CameraRegistry::is_registered(const std::string& id) const {
  std::lock_guard lock(mu_);
  return entries_.count(id) != 0;
}

void CameraRegistry::on_heartbeat(const EdgeHealth& h, UtcTime received, MonoTime received_mono) {
  std::lock_guard lock(mu_);
  auto it = entries_.find(h.camera_id);
  if (it == entries_.end()) return;
  it->second.clock.add(h.t_sent.ms() - received.ms());
  it->second.health = h;
  it->second.received = received;
  it->second.received_mono = received_mono;
}

void CameraRegistry::restore(const EdgeHealth& h, UtcTime received) {
  std::lock_guard lock(mu_);
  auto it = entries_.find(h.camera_id);
  if (it == entries_.end() || it->second.health) return;
  it->second.health = h;
  it->second.received = received;
}

void CameraRegistry::on_info(const CameraInfo& info, UtcTime received) {
  std::lock_guard lock(mu_);
  auto it = entries_.find(info.camera_id);
  if (it == entries_.end()) return;
  it->second.info = info;
  it->second.info_received = received;
}

void CameraRegistry::restore(const CameraInfo& info, UtcTime received) {
  std::lock_guard lock(mu_);
  auto it = entries_.find(info.camera_id);
  if (it == entries_.end() || it->second.info) return;
  it->second.info = info;
  it->second.info_received = received;
}

std::optional<Duration> CameraRegistry::clock_offset(const std::string& id) const {
  std::lock_guard lock(mu_);
  auto it = entries_.find(id);
  if (it == entries_.end()) return std::nullopt;
  const auto ms = it->second.clock.offset_ms();
  if (!ms) return std::nullopt;
  return std::chrono::milliseconds(*ms);
}

ClockView CameraRegistry::clock_view(const Entry& e) const {
  ClockView v{e.clock.offset_ms(), e.clock.steps(), false};
  const int64_t limit_ms = std::chrono::duration_cast<std::chrono::milliseconds>(clock_fault_above_).count();
  v.fault = (v.offset_ms && std::llabs(*v.offset_ms) > limit_ms) ||
            (e.health && e.received_mono && e.health->clock_sync == ClockSync::kUnsynchronised);
  return v;
}

std::vector<CameraView> CameraRegistry::snapshot(MonoTime now) const {
  std::lock_guard lock(mu_);
  std::vector<CameraView> out;
  out.reserve(entries_.size());
  for (const auto& [id, e] : entries_) {
    CameraView v{e.camera, e.health, e.received, false, clock_view(e), e.info, e.info_received};
    v.online = e.received_mono && now - *e.received_mono < offline_after_ && e.health &&
               e.health->state != EdgeState::kStopping;
    out.push_back(std::move(v));
  }
  return out;
}

}  // namespace livemap::hub
