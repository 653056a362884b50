#include "hub/live/camera_registry.hpp"

namespace livemap::hub {

CameraRegistry::CameraRegistry(std::vector<config::RegisteredCamera> cameras, Duration offline_after)
    : offline_after_(offline_after) {
  for (auto& c : cameras) {
    std::string id = c.id;
    entries_.emplace(std::move(id), Entry{std::move(c), std::nullopt, std::nullopt, std::nullopt});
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
  // Heartbeats can arrive out of order after a reconnect: keep the newest.
  if (it->second.health && it->second.health->t_sent > h.t_sent) return;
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

std::vector<CameraView> CameraRegistry::snapshot(MonoTime now) const {
  std::lock_guard lock(mu_);
  std::vector<CameraView> out;
  out.reserve(entries_.size());
  for (const auto& [id, e] : entries_) {
    CameraView v{e.camera, e.health, e.received, false};
    v.online = e.received_mono && now - *e.received_mono < offline_after_ && e.health &&
               e.health->state != EdgeState::kStopping;
    out.push_back(std::move(v));
  }
  return out;
}

}  // namespace livemap::hub
