// The tracks of a replay as MOTChallenge rows (frame,id,left,top,width,height,conf,-1,-1,-1),
// the form MOT scorers read. Tracks get small ids in the order they are confirmed; a track
// stitched to a predecessor (Track::root) writes under the predecessor's id. Rows of a
// tentative track wait until it is confirmed (a track that never is writes none), so the
// file shows each track from its first detection, as an offline reader expects. A track found
// again after missing up to `max_gap_frames` frames gets the frames it missed filled by linear
// interpolation between its box before and its box after, as MOTChallenge trackers report a
// walker through an occlusion; a longer gap stays empty. Nothing is written for a lost track
// that is never found again.
#pragma once

#include <cstdint>
#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "common/geometry/object_geometry.hpp"
#include "edge/tracking/tracker.hpp"

namespace livemap::edge {

class MotWriter {
 public:
  // `out` may be null (nothing is written; ids are still given).
  MotWriter(std::ostream* out, int64_t max_gap_frames) : out_(out), max_gap_(max_gap_frames) {}

  // The tracks after frame `frame` (1-based, as MOTChallenge counts) was processed; only those
  // `keep` accepts (a class filter) are written.
  template <typename Keep>
  void write(int64_t frame, const std::vector<Track>& tracks, Keep keep) {
    for (const auto& t : tracks) {
      if (t.matched_this_frame && keep(t)) add(frame, t);
    }
    forget_dead(tracks);
  }
  void write(int64_t frame, const std::vector<Track>& tracks) {
    write(frame, tracks, [](const Track&) { return true; });
  }

  // The small id of a confirmed track (of its root); 0 when it has none yet.
  int id_of(const Track& t) const;
  std::size_t tracks_written() const { return ids_.size(); }
  uint64_t rows() const { return rows_; }
  uint64_t filled_rows() const { return filled_; }

 private:
  struct Seen {
    int64_t frame = 0;
    geo::BoxPx box;
    double confidence = 0;
  };
  void add(int64_t frame, const Track& t);
  void fill(const Seen& before, const Seen& now, int id);
  void emit(int64_t frame, int id, const geo::BoxPx& box, double confidence);
  void forget_dead(const std::vector<Track>& tracks);

  std::ostream* out_;
  int64_t max_gap_;
  std::map<uint64_t, int> ids_;                      // track id → small id
  std::map<uint64_t, std::vector<Seen>> pending_;    // tentative tracks' rows
  std::map<uint64_t, Seen> last_;                    // last written row, by root
  uint64_t rows_ = 0, filled_ = 0;
};

}  // namespace livemap::edge
