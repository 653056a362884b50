# The demo hub: one camera (PETS View_001), loopback DDS, HTTP on 127.0.0.1:8080.
id: hub-demo
site: sites/pets2009.yaml
http:
  bind_address: 127.0.0.1
  port: 8080
  threads: 2
database:
  path: /var/lib/livemap/hub.sqlite3
cameras:
  - id: pets-view001
    name: PETS 2009 S2 View 001 (campus)
    role: street
    position: [-28.94, -19.53]   # the calibrated camera centre in the site frame
road_graph: ""
ingest:
  offline_after_s: 3.0
  max_clock_skew_s: 300
dds:
  domain_id: 0
  config: dds/loopback.xml
log_level: info
