#!/usr/bin/env bash
# Opt-in browser test of the map page (ctest -L browser): a hub with a small road graph, a
# simulated edge publishing segments and moving objects over loopback DDS, a sky camera
# replaying the WSISEG stills, and headless Chromium loading http://127.0.0.1:PORT/. Needs Debian's chromium (LIVEMAP_WITH_BROWSER=1
# boards/common/install-deps.sh) and playwright-core from the npm registry (installed here).
set -euo pipefail
bin="$1"; src="$2"; work="$3"
source "$src/tests/browser/prepare.sh"
cp "$src/tests/browser/map_page.mjs" "$work/"
python3 - "$tmp" "$port" "$domain" "$src" <<'PY'
import json, sys
tmp, port, domain, src = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
lon0, lat0, d = -0.9425, 51.4388, 0.0006
pts = [(0, 0), (1, 0), (2, 0), (2, 1), (1, 1)]
feats = [{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[lon0 + a[0] * d, lat0 + a[1] * d], [lon0 + b[0] * d, lat0 + b[1] * d]]},
          "properties": {"id": f"seg-{i}", "from": f"n{i}", "to": f"n{i + 1}", "name": f"Road {i}"}} for i, (a, b) in enumerate(zip(pts, pts[1:]))]
feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[lon0, lat0 + d], [lon0, lat0 + 2 * d]]},
              "properties": {"id": "quiet", "from": "q0", "to": "q1", "mode": "footway"}})
json.dump({"type": "FeatureCollection", "features": feats}, open(f"{tmp}/roads.geojson", "w"))
open(f"{tmp}/hub.yaml", "w").write(f"""id: hub-browser
site: {{name: browser test, crs_epsg: 27700, origin: [473600, 171600, 0]}}
http: {{bind_address: 127.0.0.1, port: {port}, anonymous_scope: objects}}
database: {{path: {tmp}/hub.sqlite3}}
cameras: [{{id: sim-0, name: Simulated camera, position: [5, 5]}}, {{id: sky-0, role: sky, position: [40, 60]}}]
road_graph: {tmp}/roads.geojson
clouds: {{update_period_s: 1, districts: {src}/config/sites/pets2009-districts.geojson}}
traffic: {{update_period_s: 2}}
dds: {{domain_id: {domain}}}
""")
PY
source "$src/tests/browser/site.sh"
wait_for_segments observed 4   # the edge's segments
wait_for_clouds
node "$work/map_page.mjs" "http://127.0.0.1:$port/" "$work/map_page.png"
