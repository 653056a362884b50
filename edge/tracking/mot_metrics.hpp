// Scoring tracks against reference tracks, both in MOTChallenge text form
// (frame,id,left,top,width,height,...): CLEAR MOT (MOTA, MOTP, identity switches; a reference
// box and a track box match at IoU ≥ the threshold, matches carried over from the previous
// frame are kept while they still overlap, the rest by minimum-cost assignment) and the
// identity measures IDF1/IDP/IDR (one-to-one mapping of reference to track identities that
// maximises the frames they match, Ristani et al. 2016).
#pragma once

#include <filesystem>
#include <map>
#include <vector>

#include "common/core/result.hpp"
#include "common/geometry/object_geometry.hpp"

namespace livemap::edge {

struct MotBox {
  int64_t frame = 0;
  int64_t id = 0;
  geo::BoxPx box;
};

Result<std::vector<MotBox>> read_mot(const std::filesystem::path& file);

struct MotScore {
  int64_t reference_boxes = 0, track_boxes = 0;
  int64_t matches = 0, misses = 0, false_positives = 0, id_switches = 0;
  double mota = 0, motp = 0;  // motp: mean IoU of matches
  double idf1 = 0, idp = 0, idr = 0;
  int64_t reference_ids = 0, track_ids = 0;
};

// Only frames in [first_frame, last_frame] count (0: no bound).
MotScore score_mot(const std::vector<MotBox>& reference, const std::vector<MotBox>& tracks, double iou_threshold = 0.5,
                   int64_t first_frame = 0, int64_t last_frame = 0);

}  // namespace livemap::edge
