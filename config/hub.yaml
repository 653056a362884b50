# The demo hub: a street camera (PETS View_001) and a sky camera, loopback DDS, HTTP on 127.0.0.1:8080.
id: hub-demo
site: sites/pets2009.yaml
http:
  bind_address: 127.0.0.1
  port: 8080
  threads: 2
  # The loopback demo's map shows people and vehicles to anyone on this machine. A hub on a
  # network keeps the default (public: aggregates only) and gives readers of live positions
  # a token with scope objects (http.token_file; `livemap-hub token new`).
  anonymous_scope: objects
database:
  path: /var/lib/livemap/hub.sqlite3
cameras:
  - id: pets-view001
    name: PETS 2009 S2 View 001 (campus)
    role: street
    position: [-28.94, -19.53]   # the calibrated camera centre in the site frame
  - id: sky-campus
    name: All-sky camera on the campus roof
    role: sky
    position: [40, 60]
road_graph: sites/pets2009-roads.geojson
clouds:
  cell_m: 250
  margin_m: 3000
  update_period_s: 10
  districts: sites/pets2009-districts.geojson
ingest:
  offline_after_s: 3.0
  max_clock_skew_s: 300
dds:
  domain_id: 0
  config: dds/loopback.xml
log_level: info
