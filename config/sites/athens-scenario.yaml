# The Athens city demo's simulated traffic (edge/sim/network.hpp): vehicles on the streets of
# athens-roads.geojson (derived from the DSM, README "A road graph from the DSM"), pedestrians
# on their pavements, standing on the DEM and hidden from the cameras by the DSM. Every
# simulated camera (config/cameras/athens-*.yaml) and `livemap-bench city` read this file.
name: athens
site: athens.yaml
road_graph: athens-roads.geojson
ground: ../../../shared/data/dsm/athens/DEM.tif
surface: ../../../shared/data/dsm/athens/DSM.tif
seed: 7
step_s: 0.1
warmup_s: 600
traffic:
  entry_flow_vph: 250        # per edge of the tile a street leaves it
  entry_flow_spread: 0.6
  interior_trips_vph: 800    # trips starting inside the tile (parking, side streets)
  trip_end_share: 0.07
  straight_weight: 3
  speed_limit_mps: 13.9      # 50 km/h, the urban limit
  pedestrians: 200
detection:
  miss_rate: 0.08
  pixel_noise_px: 1.5
  pixel_noise_share: 0.02
  false_alarms_per_frame: 0.05
