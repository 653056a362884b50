#include "edge/app/track_id_rotation.hpp"

#include <sys/random.h>

#include <stdexcept>

namespace livemap::edge {

namespace {

uint64_t kernel_random() {
  uint64_t v = 0;
  // 8 bytes never block once the pool is initialised, and never return short.
  if (getrandom(&v, sizeof v, 0) != static_cast<ssize_t>(sizeof v)) throw std::runtime_error("getrandom failed");
  return v;
}

}  // namespace

TrackIdRotation::TrackIdRotation(double max_age_s, RandomId random_id)
    : max_age_s_(max_age_s), random_id_(random_id ? std::move(random_id) : RandomId(kernel_random)) {}

uint64_t TrackIdRotation::fresh() {
  for (;;) {
    const uint64_t id = random_id_();
    if (id != 0 && issued_.insert(id).second) return id;
  }
}

uint64_t TrackIdRotation::wire_id(uint64_t track, double t_s) {
  auto it = ids_.find(track);
  if (it == ids_.end()) return ids_.emplace(track, Entry{fresh(), t_s}).first->second.id;
  Entry& e = it->second;
  if (t_s - e.since_s >= max_age_s_) {
    issued_.erase(e.id);
    e = Entry{fresh(), t_s};
    ++rotations_;
  }
  return e.id;
}

void TrackIdRotation::retain(const std::unordered_set<uint64_t>& live) {
  for (auto it = ids_.begin(); it != ids_.end();) {
    if (live.count(it->first)) {
      ++it;
    } else {
      issued_.erase(it->second.id);
      it = ids_.erase(it);
    }
  }
}

}  // namespace livemap::edge
