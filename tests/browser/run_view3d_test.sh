#!/usr/bin/env bash
# Opt-in browser test of the 3D view (ctest -L browser): a hub over the real Athens DSM
# (scene.dsm) with a street grid on it, a simulated edge publishing segment windows, moving
# objects and its CameraInfo over loopback DDS, a sky camera replaying the WSISEG stills, and
# headless Chromium (WebGL through SwiftShader) opening http://127.0.0.1:PORT/#view=3d.
# Needs Debian's chromium (LIVEMAP_WITH_BROWSER=1 boards/common/install-deps.sh) and
# playwright-core from the npm registry (installed here). Screenshots land in WORK.
set -euo pipefail
bin="$1"; src="$2"; work="$3"
source "$src/tests/browser/prepare.sh"
cp "$src/tests/browser/view3d.mjs" "$work/"
dsm="$src/../shared/data/dsm/athens/DSM.tif"
python3 - "$tmp" "$port" "$domain" "$src" "$dsm" <<'PY'
import json, sys
tmp, port, domain, src, dsm = sys.argv[1:6]
# A 6 x 6 grid of two-way streets of two lanes each way around the DSM's centre (WGS84),
# 60 m blocks; the simulated edge observes seg-0..seg-3, the hub infers the rest.
lon0, lat0, dlon, dlat, side = 23.7380, 38.00305, 0.00068, 0.00054, 6
feats, n = [], 0
def street(a, b):
    global n
    feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[lon0 + a[0] * dlon, lat0 + a[1] * dlat], [lon0 + b[0] * dlon, lat0 + b[1] * dlat]]},
                  "properties": {"id": f"seg-{n}", "from": f"n{a[0]}{a[1]}", "to": f"n{b[0]}{b[1]}", "name": f"Street {n}", "oneway": True, "lanes": 2}})
    n += 1
for i in range(side):
    for j in range(side):
        for di, dj in ((1, 0), (0, 1)):
            if i + di < side and j + dj < side:
                street((i, j), (i + di, j + dj)); street((i + di, j + dj), (i, j))
json.dump({"type": "FeatureCollection", "features": feats}, open(f"{tmp}/roads.geojson", "w"))
open(f"{tmp}/hub.yaml", "w").write(f"""id: hub-view3d
site: {{name: athens, crs_epsg: 2100, origin: [477000, 4206050, 100]}}
http: {{bind_address: 127.0.0.1, port: {port}, anonymous_scope: objects}}
database: {{path: {tmp}/hub.sqlite3}}
cameras: [{{id: sim-0, name: Simulated camera, position: [0, -45]}}, {{id: sky-0, role: sky, position: [40, 60]}}]
road_graph: {tmp}/roads.geojson
scene: {{dsm: {dsm}}}
clouds: {{update_period_s: 1, cell_m: 100, margin_m: 1500}}
traffic: {{update_period_s: 2}}
dds: {{domain_id: {domain}}}
""")
PY
source "$src/tests/browser/site.sh"
wait_for_segments inferred 8   # the edge's segments and an inference update over the rest
wait_for_clouds
node "$work/view3d.mjs" "http://127.0.0.1:$port/" "$work"
