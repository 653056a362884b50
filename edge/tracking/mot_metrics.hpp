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
#include "common/tracking/clear_mot.hpp"

namespace livemap::edge {

struct MotBox {
  int64_t frame = 0;
  int64_t id = 0;
  geo::BoxPx box;
};

Result<std::vector<MotBox>> read_mot(const std::filesystem::path& file);

// motp: the mean IoU of the matches.
using MotScore = track::MotScore;

// Only frames in [first_frame, last_frame] count (0: no bound).
MotScore score_mot(const std::vector<MotBox>& reference, const std::vector<MotBox>& tracks, double iou_threshold = 0.5,
                   int64_t first_frame = 0, int64_t last_frame = 0);

}  // namespace livemap::edge
