// The microscopic traffic simulator of a road network: vehicles driving the hub's road graph
// (its GeoJSON, read by hub/graph as the hub reads it) and pedestrians walking its pavements,
// in the site frame, with the truth of every segment kept for scoring.
//
// Vehicles
//   - enter at the graph's source nodes (Poisson, a rate per source drawn around
//     `entry_flow_vph`) and at random points of the network's segments (trips that start in
//     the city, `interior_trips_vph` in all), and leave at sink nodes or where their trip ends
//     (each junction passed ends it with probability `trip_end_share`, at a random point of
//     the next segment);
//   - choose their next segment at each junction among the ones leaving it, no U-turn unless
//     it is the only way on, going straight (< 30° of turn) `straight_weight` times as likely
//     as turning, weighted by lanes;
//   - follow their leader in their lane with the intelligent driver model (Treiber, Hennecke
//     and Helbing 2000; a = 1.4, b = 2.0 m/s², T = 1.2 s, s0 = 2 m), across segment ends;
//   - cross a junction one at a time: a vehicle within its braking distance (plus 10 m) of the
//     stop line asks for the junction; it is given to the vehicle that has asked longest, when
//     its next segment has room at the entrance; until then the stop line is its leader. It is
//     released when the holder is a vehicle length into its next segment; while it crosses,
//     vehicles behind it on the same approach may follow it in for 6 s (a platoon does not
//     conflict with itself; then the other approaches have their turn). A vehicle that has
//     waited two minutes for a junction (gridlock: queues around a block each waiting for the
//     next) leaves the network, as SUMO's time-to-teleport does; gave_up() counts them.
//   Desired speed: each segment has a limit drawn from [0.55, 1] × `speed_limit_mps` (wider
//   streets faster), each vehicle a factor from N(1, 0.08).
// Pedestrians walk the pavement on the right of a segment (its lanes' width plus 1.5 m from
// the centre line) at 1.1-1.6 m/s, choosing a segment at each node, turning back included;
// they do not interact.
//
// Truth per segment and window, for vehicles, with Edie's definitions as the edge's segment
// meter uses them (edge/measure/segment_meter.hpp): total time spent TT and distance D on the
// segment; flow D / (L·T), space-mean speed D / TT, density TT / (L·T); and the vehicles that
// passed the segment's middle.
//
// Deterministic: the same graph, options and seed give the same agents at the same time on
// every machine running this build, so each camera process runs its own copy and all agree.
#pragma once

#include <cstdint>
#include <deque>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/core/result.hpp"
#include "common/geometry/dsm.hpp"
#include "common/records/records.hpp"
#include "hub/graph/road_graph.hpp"

namespace livemap::sim {

struct NetworkOptions {
  uint64_t seed = 1;
  double step_s = 0.1;
  double entry_flow_vph = 300;      // mean arrival rate per source node
  double entry_flow_spread = 0.5;   // log-normal sd of the sources' rates
  double interior_trips_vph = 600;  // vehicles starting inside the network, in all
  double trip_end_share = 0.06;     // per junction passed
  double straight_weight = 3;
  double speed_limit_mps = 13.9;
  int pedestrians = 150;
};

// One agent now, as a camera would see it.
struct Agent {
  int64_t id = 0;
  ObjectClass object_class = ObjectClass::kCar;
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // site frame
  double z = 0;                                  // the ground under it
  double heading_rad = 0;                        // of travel, counter-clockwise from +x
  double speed_mps = 0;
  double length_m = 0, width_m = 0, height_m = 0;
  int segment = -1;                              // index into the network's segments
  int lane = 0;                                  // vehicles: 0 is the one next to the centre line
  double s_m = 0;                                // vehicles: its front along the segment
};

struct SegmentTruth {
  std::string id;
  double length_m = 0;
  double time_spent_s = 0, distance_m = 0;  // over the window
  uint32_t passed = 0;                      // vehicles across the middle
  double window_s = 0;
  double flow_vph() const { return window_s > 0 ? distance_m / length_m / window_s * 3600 : 0; }
  double density_vpkm() const { return window_s > 0 ? time_spent_s / length_m / window_s * 1000 : 0; }
  // Space-mean speed; NaN when no vehicle was on it.
  double speed_mps() const;
};

class Network {
 public:
  // The graph's segments in the site frame through `to_site` (WGS84 → site). `ground` (may be
  // null) gives the agents' heights; without it they stand at z = 0.
  static Result<Network> create(const hub::RoadGraph& graph, const std::function<Result<Eigen::Vector2d>(const hub::LonLat&)>& to_site,
                                const geo::Dsm* ground, NetworkOptions options);

  // Simulated time (s), starting at 0 with an empty network.
  double time() const { return t_; }
  // Steps until time() ≥ t.
  void advance_to(double t);
  std::vector<Agent> agents() const;
  std::size_t vehicles() const { return vehicles_.size(); }
  std::size_t pedestrians() const { return pedestrians_.size(); }

  struct Segment {
    std::string id;
    std::vector<Eigen::Vector2d> line;  // site frame
    std::vector<double> at;             // distance along the line at each point
    double length = 0;
    int lanes = 1;
    int from = -1, to = -1;             // node indices
    int reverse = -1;                   // the segment back along the same street
    double limit_mps = 0;
    bool road = true;                   // carries vehicles
    Eigen::Vector2d point(double s) const;  // past the ends: straight on
    Eigen::Vector2d direction(double s) const;
  };
  const std::vector<Segment>& segments() const { return segments_; }
  // Per segment over the last `window_s` (whole seconds, at most an hour; less when the
  // simulation is younger).
  std::vector<SegmentTruth> truth(double window_s) const;
  // Vehicles that entered and left so far.
  uint64_t entered() const { return entered_; }
  uint64_t left() const { return left_; }
  // Of those that left, the ones that waited two minutes for a junction (gridlock) and gave up.
  uint64_t gave_up() const { return gave_up_; }

 private:
  struct Node {
    std::vector<int> out;
    int holders = 0;                    // vehicles crossing the junction now
    int holders_from = -1;              // the segment they all come from
    double group_since = 0;             // when the first of them was given it
    bool source = false;
    double rate_per_s = 0;              // arrivals at a source
    double next_arrival = 0;
    int waiting = 0;                    // arrivals with no room yet
  };
  struct Vehicle {
    int64_t id = 0;
    ObjectClass object_class = ObjectClass::kCar;
    int seg = 0, lane = 0, next = -1, next_lane = 0;
    double s = 0, v = 0, v_factor = 1, len = 4.5, width = 1.8, height = 1.5;
    double end_at = -1;                 // the trip ends at this s on its segment; < 0: not here
    bool ends_after = false;            // the trip ends on the next segment
    double asked_since = -1;            // when it asked for the junction ahead
    bool holds = false;
    int held_node = -1;
  };
  struct Pedestrian {
    int64_t id = 0;
    int seg = 0;
    double s = 0, v = 1.3, height = 1.72;
  };
  struct Totals {
    std::vector<double> time_s, distance_m;
    std::vector<uint32_t> passed;
  };

  Network() = default;
  void step();
  void spawn_entries();
  void spawn_interior();
  // Picks the segment after `seg` for a vehicle (-1 at a sink) and whether the trip ends on it.
  void route(Vehicle& v);
  double desired_speed(const Vehicle& v) const { return segments_[v.seg].limit_mps * v.v_factor; }
  Vehicle make_vehicle();
  // The vehicles of one lane, front (largest s) first; rebuilt each step.
  const std::vector<int>& lane_of(int seg, int lane) const { return lanes_[lane_base_[seg] + lane]; }
  void index_lanes();
  bool room_at_entry(int seg, int lane, double need_m) const;
  int roomiest_lane(int seg) const;
  double ground_z(const Eigen::Vector2d& p) const;
  void release(int node);

  NetworkOptions options_;
  const geo::Dsm* ground_ = nullptr;
  std::vector<Segment> segments_;
  std::vector<Node> nodes_;
  std::vector<int> lane_base_;
  std::vector<std::vector<int>> lanes_;  // vehicle indices
  std::vector<Vehicle> vehicles_;
  std::vector<Pedestrian> pedestrians_;
  std::vector<double> road_length_cdf_;  // for interior spawns
  double next_interior_ = 0;
  std::mt19937_64 rng_;
  double t_ = 0;
  int64_t next_id_ = 1;
  uint64_t entered_ = 0, left_ = 0, gave_up_ = 0;
  Totals totals_;
  std::deque<Totals> history_;  // totals at each whole second, newest last
  double next_snapshot_ = 1;
};

}  // namespace livemap::sim
