// Multi-camera fusion: the cameras' tracks of one person or vehicle become one fused object
// in the site frame (seed 000 §5.2, seed 004). Pure: no I/O, no clock of its own; every call
// is given the hub's time.
//
// Each camera's track is a local track. It is bound to at most one fused object, and a fused
// object holds at most one track per camera. Once per update:
//   1. Local tracks not heard from for `local_ttl` end.
//   2. Camera by camera, all its live tracks, bound or not, are assigned to the places they
//      may take: the objects other cameras see now (at those cameras' estimate without this
//      one) or that no camera sees now (coasting), or "alone" (an object only this camera
//      sees, or a new one). A minimum-cost assignment (not greedy) on the squared Mahalanobis
//      distance of position and velocity plus log det of the innovation, gated by χ² with 4
//      degrees of freedom and by class; "alone" costs a match on the gate, and a track's
//      current place is favoured by `switch_margin_chi2`. An unbound track takes its place at
//      once; a bound one moves only once the assignment has preferred the same other place for
//      `unbind_after` updates (out of other cameras' object: its tracker swapped two people),
//      or `merge_after` (its own object joined to other cameras': the two are merged).
//   3. Two objects with disjoint cameras that agree within the gate for `merge_after` updates
//      are one: the younger is merged into the older.
//   4. An object no camera has seen for `object_ttl` dies; until then it coasts on its
//      velocity, so a track of the next camera takes it over (a hand-over).
//   5. Camera clock offsets and position biases are estimated from co-observed objects.
//
// The estimate: each track's last sample is predicted to the update's time (its capture time
// corrected by its camera's estimated clock offset) and the tracks are combined by covariance
// intersection (Julier & Uhlmann 1997) with the fast, non-iterative weights of Niehsen (2002),
// ω_i ∝ 1/tr P_i. Not the independent-errors (information-sum) combination: the cameras'
// errors are correlated (they share the DSM and the site survey behind their poses, walkers'
// heights bias every view's foot point the same way, and each tracker's smoothing carries
// the same motion), and summing correlated information makes the fused covariance too small
// to gate on. Covariance intersection is consistent for any correlation; with one camera it
// is that camera's estimate. Robust to one wrong track: while the member that fits the rest
// worst lies beyond `position_gate_chi2` from them it is left out of the estimate (of two that
// disagree, the one bound longer is kept) until the assignment moves it. Velocities are
// combined the same way on their own variance, which is large for a young track (its
// tracker's start-up transient: `young_velocity_sd_mps`).
//
// Clock offset δ_c (a camera's stamps later than the site's by δ_c) and position bias b_c
// (its positions displaced by b_c): a camera's sample at stamped time t is p(t − δ_c) + b_c
// ≈ p(t) − v δ_c + b_c. Every pair of cameras seeing one object gives, at a common stamped
// time, r = p_i − p_j = (b_i − b_j) − v (δ_i − δ_j): linear in the unknowns, which are solved
// for all cameras at once by weighted least squares on exponentially forgotten normal
// equations (horizon `check_horizon`). Only differences are observable: the solution is
// centred on the median camera, so one faulty camera among several reads as that camera's
// fault; between two cameras alone it cannot be told which is off. Only the tracks behind an
// object's estimate (those that agree) give pairs, so a swapped track does not read as a bias.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "common/core/time.hpp"
#include "common/records/records.hpp"

namespace livemap::hub::fusion {

struct FusionConfig {
  double gate_chi2 = 18.47;              // 4 degrees of freedom (position, velocity), p = 0.999
  double position_gate_chi2 = 13.82;     // 2 degrees of freedom, p = 0.999
  double velocity_sd_mps = 0.5;          // of a settled track's velocity (not on the wire)
  // A young track's velocity is its tracker's start-up transient: its sd is taken as
  // hypot(velocity_sd_mps, young_velocity_sd_mps · exp(−age / young_velocity_tau)), age since
  // the hub first heard the track (livemap-bench fusion measured 1.4 m/s per axis in the first
  // half second, 0.8 in the next, settling to 0.35–0.4 after 1.5 s).
  double young_velocity_sd_mps = 1.4;
  Duration young_velocity_tau = std::chrono::milliseconds(600);
  double unknown_position_sd_m = 1.0;    // for samples sent without an uncertainty
  // Cameras' covariances are multiplied by this: trackers' own covariances are optimistic
  // (livemap-bench fusion measured NEES 1.9-6.7 against 2 for the edge tracker).
  double covariance_scale = 3.0;
  double process_accel_mps2 = 1.0;       // white acceleration, for predictions
  Duration stale_after = std::chrono::milliseconds(450);  // a track this quiet no longer holds its camera's place
  Duration local_ttl = std::chrono::seconds(2);           // ... and this quiet has ended
  Duration object_ttl = std::chrono::seconds(3);          // an object no camera saw for this long dies
  // A bound track moves when the assignment prefers another place for this many updates in a
  // row: out of an object other cameras see (its tracker swapped two people) ...
  int unbind_after = 4;
  // ... and its current place is favoured by this much χ² (hysteresis).
  double switch_margin_chi2 = 4.0;
  int merge_after = 3;                   // updates of agreement before two objects are merged
  // An object only one camera sees is shown once it has lasted this long: most such young
  // objects are a camera's track that has not been associated yet, or a false track.
  Duration confirm_single = std::chrono::milliseconds(500);
  // ... and, where it lies inside another camera's coverage (coverage_inner_m), once it has
  // lasted this long: where another camera should see the person too, an object only one
  // camera sees is most often a track not yet joined to the object the others see (young, or
  // placed off the person), and waits a little longer to be joined (livemap-bench fusion).
  Duration confirm_overlap = std::chrono::milliseconds(700);
  // An object several cameras see is shown at once, but while it is younger than this and lies
  // within beside_m of an older object it waits: two cameras' new tracks that agree with each
  // other beside an object the others see are most often a second object for that person
  // (each camera's tracker lost her in a group and started again), which the assignment or
  // a merge joins to the older one within a few updates (livemap-bench fusion). 0: never.
  Duration confirm_beside = std::chrono::milliseconds(400);
  double beside_m = 2.0;
  bool correct_clock_offsets = true;
  // A fused id is replaced after this long (privacy.max_track_id_age_s: the hub links tracks
  // across cameras and across the edges' own id rotation, so it rotates its ids too); 0: never.
  Duration max_id_age = Duration::zero();
  Duration check_horizon = std::chrono::seconds(60);      // memory of the clock and bias estimates
  double offset_flag_ms = 100;           // a camera is flagged past these
  double bias_flag_m = 0.3;
  int min_check_pairs = 50;              // co-observations before a camera's check is reported
  // A sample further than this outside its camera's own coverage (CameraInfo) is refused:
  // the camera cannot see there, so its calibration or its records are wrong.
  double coverage_margin_m = 5.0;
  // An object at least this far inside a camera's coverage is one that camera should see.
  double coverage_inner_m = 1.0;
  // A track its edge found again after going undetected this long (ObjectState::fix_gap_s)
  // leaves its object and is associated afresh, as a new track: an edge tracker that bridges a
  // gap in a group, or where one walker leaves and another arrives, has often taken another
  // person. Zero: never.
  Duration reassociate_gap = std::chrono::milliseconds(250);
  // A track is behind its object's estimate, and keeps it shown, only while it is current:
  // heard within this many of its camera's usual intervals between two samples of one track
  // (the median of its last ones), never longer than stale_after. An edge sends a track only
  // while its tracker detects it: one that is later than its next sample and a missed
  // detection frame has most likely been lost there, and the place the hub would predict for
  // it drifts off the person, whom the edge's next track then shows a second time. It still
  // holds its camera's place in its object until stale_after. 0: stale_after alone.
  double current_intervals = 1.5;
};

struct FusedObject {
  uint64_t id = 0;                       // random; carries no camera id
  ObjectClass object_class = ObjectClass::kUnknown;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // site frame, m
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();
  Eigen::Vector2d velocity = Eigen::Vector2d::Zero();
  double z = 0, length_m = 0, width_m = 0, height_m = 0, heading_deg = 0, confidence = 0;
  std::string segment_id;                // of the camera with the tightest view
  UtcTime t;                             // of the estimate (the update's time)
  UtcTime t_first;                       // first seen
  std::vector<std::string> cameras;      // whose tracks are behind it now
  std::vector<std::string> cameras_expected;  // whose coverage it lies in (coverage_inner_m inside)
};

struct CameraCheck {
  std::string camera_id;
  uint64_t pairs = 0;                    // co-observations behind the estimates
  bool estimated = false;                // at least min_check_pairs
  double clock_offset_ms = 0;            // positive: the camera's clock runs ahead
  double clock_offset_sd_ms = 0;
  Eigen::Vector2d bias_m = Eigen::Vector2d::Zero();
  double bias_sd_m = 0;
  bool offset_flagged = false, bias_flagged = false;
};

// Per camera: of the objects other cameras see inside its coverage, how many it sees too,
// over the last check_horizon (exponentially forgotten). A camera whose view is blocked, or
// whose pose is off, sees too few of them.
struct CoverageCheck {
  double expected = 0;                   // object-seconds inside its coverage that another camera sees
  double seen = 0;                       // ... of which it sees too
};

// Per camera: what fusion refused or noticed.
struct CameraInputStats {
  uint64_t samples = 0;
  uint64_t backwards = 0;                // older than the track's previous sample: refused
  uint64_t duplicate_track_ids = 0;      // one track id at one time in two places: refused
  uint64_t outside_coverage = 0;         // beyond coverage_margin_m outside its own coverage: refused
  uint64_t reassociated = 0;             // found again by its edge after reassociate_gap: associated afresh
};

struct FusionStats {
  uint64_t born = 0, died = 0, merged = 0, handovers = 0, released = 0;
  uint64_t ids_rotated = 0;
};

class Fusion {
 public:
  explicit Fusion(FusionConfig config = {}, std::optional<uint64_t> id_seed = std::nullopt);

  // A camera's ground coverage (CameraInfo: a ring in the site frame); empty: not known, and
  // nothing is checked against it.
  void set_coverage(const std::string& camera, std::vector<Eigen::Vector2d> ring);
  // One sample of a camera's track. Refused (false, counted for the camera) when it goes back
  // in time for its track, repeats its track's last time at another place, or lies beyond
  // coverage_margin_m outside the camera's coverage.
  bool observe(const ObjectState& s, UtcTime now);
  // Forgets a camera's track at once (the hub retired its id: privacy.max_track_id_age_s).
  void forget(const std::string& camera, uint64_t track);
  // Association, fusion, expiry and the camera checks, at the hub's time `now`.
  void update(UtcTime now);

  // The fused objects with a current track (current_intervals), estimated at the last update.
  const std::vector<FusedObject>& objects() const { return output_; }
  std::vector<CameraCheck> camera_checks() const;
  std::map<std::string, CameraInputStats> input_stats() const { return input_; }
  std::map<std::string, CoverageCheck> coverage_checks() const { return coverage_checks_; }
  const FusionStats& stats() const { return stats_; }
  std::size_t local_tracks() const { return locals_.size(); }
  // The current clock offset applied to a camera's stamps (0 until estimated).
  double clock_offset_ms(const std::string& camera) const;

 private:
  struct Local {
    std::string camera;
    uint64_t track = 0;
    ObjectState last;
    Eigen::Vector2d p, v;
    Eigen::Matrix2d P;
    UtcTime t_raw;                       // capture time as the camera stamped it
    UtcTime heard;                       // hub time of the last sample
    Duration current_for{};              // it is current this long after `heard` (current_intervals)
    UtcTime first;                       // hub time of the first sample, or of its re-association (its velocity's age)
    uint64_t object = 0;                 // bound fused object; 0: none
    UtcTime bound;                       // when it took its place in its object
    uint64_t proposed = 0;               // where the assignment would move it instead
    int proposals = 0;                   // ... for this many updates in a row
  };
  struct Object {
    uint64_t id = 0;
    std::vector<std::size_t> members;    // indices into locals_ (rebuilt every update)
    std::vector<std::size_t> used;       // the live members behind its estimate
    Eigen::Vector2d p = Eigen::Vector2d::Zero(), v = Eigen::Vector2d::Zero();
    Eigen::Matrix2d P = Eigen::Matrix2d::Identity();
    double vv = 0.25;                    // variance of each velocity component
    UtcTime t, t_first, t_seen;
    UtcTime id_since;                    // when it took its current id
    ObjectClass object_class = ObjectClass::kUnknown;
    std::vector<std::string> last_cameras;
  };
  using LocalKey = std::pair<std::string, uint64_t>;
  struct KeyHash {
    std::size_t operator()(const LocalKey& k) const { return std::hash<std::string>()(k.first) ^ (k.second * 0x9e3779b97f4a7c15ULL); }
  };

  // A local track's position and covariance predicted to site time `t`.
  void predict(const Local& l, UtcTime t, Eigen::Vector2d& p, Eigen::Matrix2d& P) const;
  UtcTime corrected(const Local& l) const;
  double velocity_var(const Local& l) const;  // of each component of its velocity
  bool live(const Local& l, UtcTime now) const;  // heard from within stale_after: it holds its camera's place
  bool current(const Local& l, UtcTime now) const;  // heard from within current_for: it is behind its object's estimate
  // Covariance intersection of the given members at time t; false when there are none.
  bool combine(const std::vector<std::size_t>& members, UtcTime t, Eigen::Vector2d& p, Eigen::Matrix2d& P, Eigen::Vector2d& v, double& vv,
               std::optional<std::size_t> skip = std::nullopt) const;
  void estimate(Object& o, UtcTime now);
  void associate(UtcTime now);
  // Binds a track to an object (the object's track of the same camera, if any, is let go).
  void join(std::size_t track, Object& o, UtcTime now);
  uint64_t start_object(std::size_t track, UtcTime now);
  // How long its live tracks have been bound to it, summed: the evidence behind its identity.
  Duration support(const Object& o, UtcTime now) const;
  // Of two objects being merged, whether a keeps its id: the one with more support (an object
  // a track has just been handed over to carries little of the person's past), then the older.
  bool keeps_id(const Object& a, const Object& b, UtcTime now) const;
  // Moves drop's tracks into keep and erases drop.
  void absorb(Object& keep, Object& drop, UtcTime now);
  void merge(UtcTime now);
  void accumulate_checks(UtcTime now);
  void solve_checks();
  void rotate_ids(UtcTime now);
  uint64_t new_id();

  FusionConfig config_;
  std::vector<Local> locals_;
  std::unordered_map<LocalKey, std::size_t, KeyHash> index_;
  std::map<uint64_t, Object> objects_;
  std::map<std::pair<uint64_t, uint64_t>, int> agree_;  // object pairs agreeing, for merging
  std::vector<FusedObject> output_;
  std::map<std::string, CameraInputStats> input_;
  // Per camera, the last intervals between two samples of one track (capture stamps, s) and
  // their median.
  struct Cadence {
    std::array<double, 31> intervals{};
    std::size_t n = 0;
    Duration median{};
  };
  std::unordered_map<std::string, Cadence> cadence_;
  struct Coverage {
    std::vector<Eigen::Vector2d> ring;
    Eigen::Vector2d lo, hi;              // bounding box
  };
  std::map<std::string, Coverage> coverage_;
  std::map<std::string, CoverageCheck> coverage_checks_;
  // The coverages by square cell of kCoverageCell m that their bounding box touches, so that
  // an object is tested against the few cameras near it, not every camera of the site; a
  // coverage over more than kMaxCoverageCells cells is tested for every object instead.
  // Rebuilt at the next update after a coverage changes.
  static constexpr double kCoverageCell = 50;
  static constexpr int64_t kMaxCoverageCells = 4096;
  std::vector<std::pair<std::string, Coverage>> coverage_list_;  // coverage_ at the last indexing
  std::unordered_map<int64_t, std::vector<uint32_t>> coverage_cells_;  // indices into coverage_list_
  std::vector<uint32_t> coverage_large_;
  bool coverage_index_stale_ = true;
  void index_coverage();
  // The cameras whose coverage holds p at least `inside` m within, sorted by id.
  void expected_cameras(const Eigen::Vector2d& p, std::vector<std::string>& out) const;
  // Whether an object only `camera` sees at p has waited long enough to be shown.
  bool confirmed_single(const Object& o, const std::string& camera, UtcTime now);
  // Whether an object several cameras see has waited long enough to be shown, given where the
  // objects with a current track are (by cell).
  bool confirmed_beside(const Object& o, const std::map<std::pair<int64_t, int64_t>, std::vector<uint64_t>>& grid, UtcTime now) const;
  std::vector<std::string> expected_scratch_;
  FusionStats stats_;
  uint64_t id_key_ = 0, id_counter_ = 0;
  UtcTime last_update_;

  // Clock and bias: per camera three unknowns (b_x, b_y, δ in s) in the normal equations.
  std::map<std::string, int> check_index_;
  std::vector<std::string> check_cameras_;
  std::vector<uint64_t> check_pairs_;
  Eigen::MatrixXd check_h_;
  Eigen::VectorXd check_g_;
  Eigen::VectorXd check_x_;              // the last solution
  Eigen::VectorXd check_sd_;
  UtcTime check_t_, check_solved_;
};

}  // namespace livemap::hub::fusion
