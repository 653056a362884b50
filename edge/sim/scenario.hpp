// A simulated city loaded from its scenario file (config::ScenarioConfig): the road graph,
// the ground and surface it stands on, and the traffic network running on them. Every
// process of one scenario (each simulated camera, `livemap-bench city`) loads the same file
// and runs its own copy of the network; with one epoch they agree on every agent.
#pragma once

#include <filesystem>
#include <memory>

#include "common/config/livemap_config.hpp"
#include "common/core/time.hpp"
#include "common/geometry/crs.hpp"
#include "common/geometry/dsm.hpp"
#include "common/geometry/raycast.hpp"
#include "edge/sim/network.hpp"
#include "hub/graph/road_graph.hpp"

namespace livemap::sim {

struct Scenario {
  config::ScenarioConfig config;
  hub::RoadGraph graph;
  std::unique_ptr<geo::Dsm> ground;       // null: z = 0
  std::unique_ptr<geo::Dsm> surface;      // null: nothing hides the agents
  std::unique_ptr<geo::RayCaster> caster;  // on `surface`
  std::unique_ptr<Network> network;

  static Result<std::unique_ptr<Scenario>> load(const std::filesystem::path& file, const std::vector<std::string>& overrides = {});
  // The network's time at the UTC instant `t` for a scenario whose time zero is `epoch`
  // (the network starts warmup_s before it).
  double network_time(UtcTime t, UtcTime epoch) const;
  // Steps the network to `t`; false when `t` is before the network's start.
  bool advance_to(UtcTime t, UtcTime epoch);
};

// The truth of every segment over the last `window_s` as the hub's truth layer reads it
// (scene.truth_file, /api/v1/scene/truth): {"t", "window_s", "vehicles", "pedestrians",
// "entered", "gave_up" (vehicles so far, and those that left a gridlock),
// "segments": [{"id", "flow_vph", "speed_mps" (null: no vehicle), "density_vpkm", "passed"}]}.
std::string truth_json(const Network& network, UtcTime t, double window_s);
// Writes it to `file` through a temporary file and a rename, so a reader never sees half of it.
Status write_truth(const std::filesystem::path& file, const Network& network, UtcTime t, double window_s);

// The epoch a camera config names (source.epoch_unix_s): that instant, or the start of the
// UTC hour of `now` when 0.
UtcTime scenario_epoch(double epoch_unix_s, UtcTime now);

}  // namespace livemap::sim
