// The ids objects carry on the wire. The tracker keeps one id per object for as long as it
// follows it (counts, speeds and stitching need that); what leaves the unit is a separate,
// random id that is replaced once it is `max_age` old, so no stored or served trajectory is
// longer than that. New ids come from the kernel's CSPRNG: an observer of the wire cannot
// tell which new id continues which old one.
#pragma once

#include <cstdint>
#include <functional>
#include <unordered_map>
#include <unordered_set>

namespace livemap::edge {

class TrackIdRotation {
 public:
  using RandomId = std::function<uint64_t()>;
  // `random_id` for tests; default: getrandom(2).
  explicit TrackIdRotation(double max_age_s, RandomId random_id = {});
  // The wire id of tracker id `track` at time `t_s` (seconds, monotonic).
  uint64_t wire_id(uint64_t track, double t_s);
  // Forgets the tracks not in `live` (they ended).
  void retain(const std::unordered_set<uint64_t>& live);
  std::size_t size() const { return ids_.size(); }
  uint64_t rotations() const { return rotations_; }

 private:
  struct Entry {
    uint64_t id;
    double since_s;
  };
  uint64_t fresh();
  double max_age_s_;
  RandomId random_id_;
  std::unordered_map<uint64_t, Entry> ids_;
  std::unordered_set<uint64_t> issued_;  // the ids in use: no two live tracks share one
  uint64_t rotations_ = 0;
};

}  // namespace livemap::edge
