#include "edge/tracking/mot_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "edge/perception/detection.hpp"
#include "edge/tracking/assignment.hpp"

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
  auto in_range = [&](int64_t f) { return (first_frame <= 0 || f >= first_frame) && (last_frame <= 0 || f <= last_frame); };
  std::map<int64_t, std::vector<const MotBox*>> ref_by_frame, trk_by_frame;
  std::set<int64_t> ref_ids, trk_ids;
  for (const auto& b : reference) {
    if (in_range(b.frame)) ref_by_frame[b.frame].push_back(&b), ref_ids.insert(b.id);
  }
  for (const auto& b : tracks) {
    if (in_range(b.frame)) trk_by_frame[b.frame].push_back(&b), trk_ids.insert(b.id);
  }
  std::set<int64_t> frames;
  for (const auto& [f, v] : ref_by_frame) frames.insert(f);
  for (const auto& [f, v] : trk_by_frame) frames.insert(f);

  MotScore s;
  s.reference_ids = static_cast<int64_t>(ref_ids.size());
  s.track_ids = static_cast<int64_t>(trk_ids.size());
  std::map<int64_t, int64_t> last_match;            // reference id → track id it last matched
  std::map<std::pair<int64_t, int64_t>, int64_t> co;  // (ref id, track id) → frames matched at the threshold
  double iou_sum = 0;
  static const std::vector<const MotBox*> none;
  for (const int64_t f : frames) {
    const auto& rs = ref_by_frame.contains(f) ? ref_by_frame[f] : none;
    const auto& ts = trk_by_frame.contains(f) ? trk_by_frame[f] : none;
    s.reference_boxes += static_cast<int64_t>(rs.size());
    s.track_boxes += static_cast<int64_t>(ts.size());
    Eigen::MatrixXd iou(static_cast<Eigen::Index>(rs.size()), static_cast<Eigen::Index>(ts.size()));
    for (std::size_t i = 0; i < rs.size(); ++i) {
      for (std::size_t j = 0; j < ts.size(); ++j) {
        const double v = intersection_over_union(rs[i]->box, ts[j]->box);
        iou(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = v;
        if (v >= iou_threshold) ++co[{rs[i]->id, ts[j]->id}];
      }
    }
    // CLEAR MOT: keep last frame's correspondences that still overlap, assign the rest.
    std::vector<int> ref_to(rs.size(), -1);
    std::vector<char> trk_used(ts.size(), 0);
    for (std::size_t i = 0; i < rs.size(); ++i) {
      auto it = last_match.find(rs[i]->id);
      if (it == last_match.end()) continue;
      for (std::size_t j = 0; j < ts.size(); ++j) {
        if (!trk_used[j] && ts[j]->id == it->second && iou(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) >= iou_threshold) {
          ref_to[i] = static_cast<int>(j);
          trk_used[j] = 1;
        }
      }
    }
    std::vector<int> free_r, free_t;
    for (std::size_t i = 0; i < rs.size(); ++i) {
      if (ref_to[i] < 0) free_r.push_back(static_cast<int>(i));
    }
    for (std::size_t j = 0; j < ts.size(); ++j) {
      if (!trk_used[j]) free_t.push_back(static_cast<int>(j));
    }
    Eigen::MatrixXd cost(static_cast<Eigen::Index>(free_r.size()), static_cast<Eigen::Index>(free_t.size()));
    for (std::size_t a = 0; a < free_r.size(); ++a) {
      for (std::size_t b = 0; b < free_t.size(); ++b) {
        const double v = iou(free_r[a], free_t[b]);
        cost(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) = v >= iou_threshold ? 1 - v : std::numeric_limits<double>::infinity();
      }
    }
    for (const auto& [a, b] : solve_assignment(cost)) {
      ref_to[static_cast<std::size_t>(free_r[static_cast<std::size_t>(a)])] = free_t[static_cast<std::size_t>(b)];
      trk_used[static_cast<std::size_t>(free_t[static_cast<std::size_t>(b)])] = 1;
    }
    for (std::size_t i = 0; i < rs.size(); ++i) {
      if (ref_to[i] < 0) {
        ++s.misses;
        continue;
      }
      ++s.matches;
      iou_sum += iou(static_cast<Eigen::Index>(i), ref_to[i]);
      const int64_t tid = ts[static_cast<std::size_t>(ref_to[i])]->id;
      auto it = last_match.find(rs[i]->id);
      if (it != last_match.end() && it->second != tid) ++s.id_switches;
      last_match[rs[i]->id] = tid;
    }
    for (std::size_t j = 0; j < ts.size(); ++j) {
      if (!trk_used[j]) ++s.false_positives;
    }
  }
  s.mota = s.reference_boxes > 0 ? 1.0 - static_cast<double>(s.misses + s.false_positives + s.id_switches) / s.reference_boxes : 0;
  s.motp = s.matches > 0 ? iou_sum / static_cast<double>(s.matches) : 0;

  // IDF1: the identity mapping that maximises matched frames.
  std::vector<int64_t> rid(ref_ids.begin(), ref_ids.end()), tid(trk_ids.begin(), trk_ids.end());
  Eigen::MatrixXd cost = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(rid.size()), static_cast<Eigen::Index>(tid.size()),
                                                   std::numeric_limits<double>::infinity());
  std::map<int64_t, Eigen::Index> rix, tix;
  for (std::size_t i = 0; i < rid.size(); ++i) rix[rid[i]] = static_cast<Eigen::Index>(i);
  for (std::size_t j = 0; j < tid.size(); ++j) tix[tid[j]] = static_cast<Eigen::Index>(j);
  for (const auto& [key, n] : co) cost(rix[key.first], tix[key.second]) = -static_cast<double>(n);
  int64_t idtp = 0;
  for (const auto& [i, j] : solve_assignment(cost)) idtp += static_cast<int64_t>(-cost(i, j));
  const double denom = static_cast<double>(s.reference_boxes + s.track_boxes);
  s.idf1 = denom > 0 ? 2.0 * static_cast<double>(idtp) / denom : 0;
  s.idp = s.track_boxes > 0 ? static_cast<double>(idtp) / static_cast<double>(s.track_boxes) : 0;
  s.idr = s.reference_boxes > 0 ? static_cast<double>(idtp) / static_cast<double>(s.reference_boxes) : 0;
  return s;
}

}  // namespace livemap::edge
