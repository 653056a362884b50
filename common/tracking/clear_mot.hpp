// CLEAR MOT (Bernardin & Stiefelhagen 2008) and the identity measures IDF1/IDP/IDR (Ristani
// et al. 2016) over any kind of track point: image boxes matched by IoU (edge/tracking's
// MOTChallenge scoring) or ground positions matched by distance (the hub's fused tracks).
// A reference point and a track point of one frame match when their distance is at most
// `max_distance`. Per frame, last frame's correspondences that still match are kept and the
// rest are assigned at minimum total distance; identities are mapped one to one so that the
// frames they match are most.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

namespace livemap::track {

struct TrackPoint {
  int64_t frame = 0;
  int64_t id = 0;
};

struct MotScore {
  int64_t reference_boxes = 0, track_boxes = 0;  // points, in whatever the caller scores
  int64_t matches = 0, misses = 0, false_positives = 0, id_switches = 0;
  double mota = 0;
  double motp = 0;  // mean distance of the matches
  double idf1 = 0, idp = 0, idr = 0;
  int64_t reference_ids = 0, track_ids = 0;
};

// `distance(r, t)` is called with indices into `reference` and `tracks` of points in the same
// frame. Only frames in [first_frame, last_frame] count (0: no bound).
MotScore score_tracks(const std::vector<TrackPoint>& reference, const std::vector<TrackPoint>& tracks,
                      const std::function<double(std::size_t, std::size_t)>& distance, double max_distance,
                      int64_t first_frame = 0, int64_t last_frame = 0);

}  // namespace livemap::track
