# The Athens city demo's hub: six simulated street cameras on roofs of central Athens
# (config/cameras/athens-*.yaml), the road graph derived from the DSM, the DSM as the map's
# surface, loopback DDS, HTTP on 127.0.0.1:8080. `bash config/demo.sh athens` starts it with
# its cameras; `livemap-bench city` scores its inferred segments against the simulation.
id: hub-athens
site: sites/athens.yaml
http:
  bind_address: 127.0.0.1
  port: 8080
  threads: 2
  anonymous_scope: objects   # a loopback demo; see config/hub.yaml
database:
  path: /var/lib/livemap/hub-athens.sqlite3
cameras:
  - {id: athens-a, name: "Athens A (roof at n61, looking north-west)", role: street, position: [160.5, -14.5]}
  - {id: athens-b, name: "Athens B (roof at n84, looking south-east)", role: street, position: [-93.5, -85.5]}
  - {id: athens-c, name: "Athens C (roof at n48, looking north-east)", role: street, position: [-149.5, -75.5]}
  - {id: athens-d, name: "Athens D (roof at n89, looking south-west)", role: street, position: [11.5, -104.5]}
  - {id: athens-e, name: "Athens E (roof at n59, looking south-east)", role: street, position: [26.5, -36.5]}
  - {id: athens-f, name: "Athens F (roof at n16, looking south)", role: street, position: [147.5, 141.5]}
  - {id: sky-athens, name: "All-sky camera on a roof (replaying the WSISEG stills)", role: sky, position: [0, 0]}
road_graph: sites/athens-roads.geojson
clouds:
  cell_m: 100
  margin_m: 1500
  update_period_s: 10
traffic:
  update_period_s: 30
scene:
  dsm: ../../shared/data/dsm/athens/DSM.tif
ingest:
  offline_after_s: 3.0
  max_clock_skew_s: 300
dds:
  domain_id: 0
  config: dds/loopback.xml
log_level: info
