#include "edge/tracking/mot_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "edge/perception/detection.hpp"

namespace livemap::edge {

Result<std::vector<MotBox>> read_mot(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) return make_error(ErrorCode::kNotFound, "cannot read " + file.string());
  std::vector<MotBox> out;
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream s(line);
    double frame = 0, id = 0;
    MotBox b;
    if (!(s >> frame >> id >> b.box.left >> b.box.top >> b.box.width >> b.box.height)) {
      return make_error(ErrorCode::kInvalidArgument, file.string() + ":" + std::to_string(line_no) + ": not frame,id,left,top,width,height");
    }
    if (!(b.box.width > 0 && b.box.height > 0)) {
      return make_error(ErrorCode::kInvalidArgument, file.string() + ":" + std::to_string(line_no) + ": box without area");
    }
    // Frame and id are integers (some writers print them as 1.0); anything else, or a box that
    // is not finite, would reach integer conversions and IoU arithmetic as garbage.
    constexpr double kMaxExact = 9'007'199'254'740'992.0;  // 2^53
    auto whole = [&](double v) { return std::isfinite(v) && std::floor(v) == v && std::fabs(v) <= kMaxExact; };
    if (!whole(frame) || !whole(id)) {
      return make_error(ErrorCode::kInvalidArgument, file.string() + ":" + std::to_string(line_no) + ": frame and id must be integers");
    }
    if (!std::isfinite(b.box.left) || !std::isfinite(b.box.top) || !std::isfinite(b.box.width) || !std::isfinite(b.box.height)) {
      return make_error(ErrorCode::kInvalidArgument, file.string() + ":" + std::to_string(line_no) + ": box is not finite");
    }
    b.frame = static_cast<int64_t>(frame);
    b.id = static_cast<int64_t>(id);
    out.push_back(b);
  }
  return out;
}

MotScore score_mot(const std::vector<MotBox>& reference, const std::vector<MotBox>& tracks, double iou_threshold, int64_t first_frame,
                   int64_t last_frame) {
  std::vector<track::TrackPoint> r, t;
  r.reserve(reference.size());
  t.reserve(tracks.size());
  for (const auto& b : reference) r.push_back({b.frame, b.id});
  for (const auto& b : tracks) t.push_back({b.frame, b.id});
  // Matched at IoU >= the threshold: a distance of 1 - IoU at most 1 - threshold.
  MotScore s = track::score_tracks(
      r, t, [&](std::size_t i, std::size_t j) { return 1.0 - intersection_over_union(reference[i].box, tracks[j].box); }, 1.0 - iou_threshold,
      first_frame, last_frame);
  if (s.matches > 0) s.motp = 1.0 - s.motp;  // mean IoU of the matches
  return s;
}

}  // namespace livemap::edge
