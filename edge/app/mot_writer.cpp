#include "edge/app/mot_writer.hpp"

#include <set>

#include <fmt/format.h>

namespace livemap::edge {

int MotWriter::id_of(const Track& t) const {
  const auto it = ids_.find(t.root());
  return it == ids_.end() ? 0 : it->second;
}

void MotWriter::emit(int64_t frame, int id, const geo::BoxPx& b, double confidence) {
  ++rows_;
  if (out_) *out_ << fmt::format("{},{},{:.2f},{:.2f},{:.2f},{:.2f},{:.3f},-1,-1,-1\n", frame, id, b.left, b.top, b.width, b.height, confidence);
}

void MotWriter::fill(const Seen& before, const Seen& now, int id) {
  const int64_t missed = now.frame - before.frame - 1;
  if (missed <= 0 || missed > max_gap_) return;
  for (int64_t k = 1; k <= missed; ++k) {
    const double a = static_cast<double>(k) / static_cast<double>(missed + 1);
    auto mix = [a](double x, double y) { return x + (y - x) * a; };
    const geo::BoxPx b{mix(before.box.left, now.box.left), mix(before.box.top, now.box.top), mix(before.box.width, now.box.width),
                       mix(before.box.height, now.box.height)};
    emit(before.frame + k, id, b, std::min(before.confidence, now.confidence));
    ++filled_;
  }
}

void MotWriter::add(int64_t frame, const Track& t) {
  const Seen now{frame, t.box, t.confidence};
  if (t.status == TrackStatus::kTentative) {
    pending_[t.id].push_back(now);
    return;
  }
  // Rows go under the track's root: a track stitched to a predecessor keeps its identity.
  const uint64_t key = t.root();
  const int id = ids_.try_emplace(key, static_cast<int>(ids_.size()) + 1).first->second;
  std::vector<Seen> rows;
  if (auto p = pending_.find(t.id); p != pending_.end()) {
    rows = std::move(p->second);
    pending_.erase(p);
  }
  rows.push_back(now);
  for (const auto& row : rows) {
    if (auto l = last_.find(key); l != last_.end()) fill(l->second, row, id);
    emit(row.frame, id, row.box, row.confidence);
    last_[key] = row;
  }
}

void MotWriter::forget_dead(const std::vector<Track>& tracks) {
  if (pending_.size() + last_.size() < 2 * tracks.size() + 256) return;
  std::set<uint64_t> alive;
  for (const auto& t : tracks) alive.insert(t.id), alive.insert(t.root());
  std::erase_if(pending_, [&](const auto& kv) { return !alive.contains(kv.first); });
  std::erase_if(last_, [&](const auto& kv) { return !alive.contains(kv.first); });
}

}  // namespace livemap::edge
