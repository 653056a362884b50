# The scenario simulator: real trajectories and a road network's simulated traffic through
# real calibrated cameras (scene, network), and the simulated camera source of livemap-edge.
livemap_library(NAME livemap_edge_sim
  SOURCES scene.cpp network.cpp scenario.cpp simulated_source.cpp truth_cli.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_geometry livemap_edge_capture livemap_edge_perception livemap_hub_graph Eigen3::Eigen CLI11::CLI11
  PRIVATE_DEPS fmt::fmt nlohmann_json::nlohmann_json)
