#include "common/tracking/clear_mot.hpp"

#include <limits>
#include <map>
#include <set>

#include <Eigen/Core>

#include "common/tracking/assignment.hpp"

namespace livemap::track {

MotScore score_tracks(const std::vector<TrackPoint>& reference, const std::vector<TrackPoint>& tracks,
                      const std::function<double(std::size_t, std::size_t)>& distance, double max_distance, int64_t first_frame,
                      int64_t last_frame) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  auto in_range = [&](int64_t f) { return (first_frame <= 0 || f >= first_frame) && (last_frame <= 0 || f <= last_frame); };
  std::map<int64_t, std::vector<std::size_t>> ref_by_frame, trk_by_frame;
  std::set<int64_t> ref_ids, trk_ids;
  for (std::size_t i = 0; i < reference.size(); ++i) {
    if (in_range(reference[i].frame)) ref_by_frame[reference[i].frame].push_back(i), ref_ids.insert(reference[i].id);
  }
  for (std::size_t j = 0; j < tracks.size(); ++j) {
    if (in_range(tracks[j].frame)) trk_by_frame[tracks[j].frame].push_back(j), trk_ids.insert(tracks[j].id);
  }
  std::set<int64_t> frames;
  for (const auto& [f, v] : ref_by_frame) frames.insert(f);
  for (const auto& [f, v] : trk_by_frame) frames.insert(f);

  MotScore s;
  s.reference_ids = static_cast<int64_t>(ref_ids.size());
  s.track_ids = static_cast<int64_t>(trk_ids.size());
  std::map<int64_t, int64_t> last_match;              // reference id → track id it last matched
  std::map<std::pair<int64_t, int64_t>, int64_t> co;  // (ref id, track id) → frames matched
  double distance_sum = 0;
  static const std::vector<std::size_t> none;
  for (const int64_t f : frames) {
    const auto& rs = ref_by_frame.contains(f) ? ref_by_frame[f] : none;
    const auto& ts = trk_by_frame.contains(f) ? trk_by_frame[f] : none;
    s.reference_boxes += static_cast<int64_t>(rs.size());
    s.track_boxes += static_cast<int64_t>(ts.size());
    const auto nr = static_cast<Eigen::Index>(rs.size()), nt = static_cast<Eigen::Index>(ts.size());
    Eigen::MatrixXd d(nr, nt);
    for (Eigen::Index i = 0; i < nr; ++i) {
      for (Eigen::Index j = 0; j < nt; ++j) {
        const double v = distance(rs[static_cast<std::size_t>(i)], ts[static_cast<std::size_t>(j)]);
        d(i, j) = v <= max_distance ? v : kInf;
        if (v <= max_distance) ++co[{reference[rs[static_cast<std::size_t>(i)]].id, tracks[ts[static_cast<std::size_t>(j)]].id}];
      }
    }
    // Keep last frame's correspondences that still match, assign the rest.
    std::vector<Eigen::Index> ref_to(rs.size(), -1);
    std::vector<char> trk_used(ts.size(), 0);
    for (Eigen::Index i = 0; i < nr; ++i) {
      auto it = last_match.find(reference[rs[static_cast<std::size_t>(i)]].id);
      if (it == last_match.end()) continue;
      for (Eigen::Index j = 0; j < nt; ++j) {
        if (!trk_used[static_cast<std::size_t>(j)] && tracks[ts[static_cast<std::size_t>(j)]].id == it->second && d(i, j) < kInf) {
          ref_to[static_cast<std::size_t>(i)] = j;
          trk_used[static_cast<std::size_t>(j)] = 1;
          break;
        }
      }
    }
    std::vector<Eigen::Index> free_r, free_t;
    for (Eigen::Index i = 0; i < nr; ++i) {
      if (ref_to[static_cast<std::size_t>(i)] < 0) free_r.push_back(i);
    }
    for (Eigen::Index j = 0; j < nt; ++j) {
      if (!trk_used[static_cast<std::size_t>(j)]) free_t.push_back(j);
    }
    Eigen::MatrixXd cost(static_cast<Eigen::Index>(free_r.size()), static_cast<Eigen::Index>(free_t.size()));
    for (std::size_t a = 0; a < free_r.size(); ++a) {
      for (std::size_t b = 0; b < free_t.size(); ++b) cost(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) = d(free_r[a], free_t[b]);
    }
    for (const auto& [a, b] : solve_assignment(cost)) {
      ref_to[static_cast<std::size_t>(free_r[static_cast<std::size_t>(a)])] = free_t[static_cast<std::size_t>(b)];
      trk_used[static_cast<std::size_t>(free_t[static_cast<std::size_t>(b)])] = 1;
    }
    for (Eigen::Index i = 0; i < nr; ++i) {
      const Eigen::Index j = ref_to[static_cast<std::size_t>(i)];
      if (j < 0) {
        ++s.misses;
        continue;
      }
      ++s.matches;
      distance_sum += d(i, j);
      const int64_t rid = reference[rs[static_cast<std::size_t>(i)]].id;
      const int64_t tid = tracks[ts[static_cast<std::size_t>(j)]].id;
      auto it = last_match.find(rid);
      if (it != last_match.end() && it->second != tid) ++s.id_switches;
      last_match[rid] = tid;
    }
    for (std::size_t j = 0; j < ts.size(); ++j) {
      if (!trk_used[j]) ++s.false_positives;
    }
  }
  s.mota = s.reference_boxes > 0 ? 1.0 - static_cast<double>(s.misses + s.false_positives + s.id_switches) / static_cast<double>(s.reference_boxes) : 0;
  s.motp = s.matches > 0 ? distance_sum / static_cast<double>(s.matches) : 0;

  // IDF1: the identity mapping that maximises matched frames. Pairs that never match cost 0,
  // not a forbidden value: solve_assignment pairs as many rows as it can before it minimises
  // the cost, so with forbidden pairs it would map a reference id to a fragment that matched
  // it for a few frames, to free the track that followed it all along for a reference id that
  // has no other; an identity mapped to a zero-cost partner is one left unmapped, as in the
  // (reference + track)-sized matrix of Ristani et al.
  std::vector<int64_t> rid(ref_ids.begin(), ref_ids.end()), tid(trk_ids.begin(), trk_ids.end());
  Eigen::MatrixXd cost = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(rid.size()), static_cast<Eigen::Index>(tid.size()));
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

}  // namespace livemap::track
