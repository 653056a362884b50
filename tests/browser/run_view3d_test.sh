#!/usr/bin/env bash
# Opt-in browser test of the 3D view (ctest -L browser) on the city demo: the Athens hub
# (config/hub-athens.yaml: the real DSM as scene.dsm, the road graph derived from it), its six
# simulated roof cameras as livemap-edge processes (source.kind simulated; 10 s windows so that
# segments are observed within the test), a sky camera replaying the WSISEG stills, loopback
# DDS, and headless Chromium (WebGL through SwiftShader) opening http://127.0.0.1:PORT/#view=3d.
# Needs Debian's chromium (LIVEMAP_WITH_BROWSER=1 boards/common/install-deps.sh) and
# playwright-core from the npm registry (installed here). Screenshots land in WORK.
set -euo pipefail
bin="$1"; src="$2"; work="$3"
source "$src/tests/browser/prepare.sh"
cp "$src/tests/browser/view3d.mjs" "$work/"
epoch=$(date +%s)
"$bin/livemap-hub" --config "$src/config/hub-athens.yaml" --set "database.path=$tmp/hub.sqlite3" --set "http.port=$port" \
  --set "dds.domain_id=$domain" --set traffic.update_period_s=2 --set clouds.update_period_s=1 \
  --set "scene.truth_file=$tmp/truth.json" > "$tmp/hub.log" 2>&1 & pids=($!)
"$bin/livemap-edge" truth --scenario "$src/config/sites/athens-scenario.yaml" --epoch-unix-s "$epoch" -o "$tmp/truth.json" \
  > "$tmp/truth.log" 2>&1 & pids+=($!)
for cfg in "$src"/config/cameras/athens-*.yaml; do
  "$bin/livemap-edge" --config "$cfg" --set "source.epoch_unix_s=$epoch" --set measure.window_s=10 --set "dds.domain_id=$domain" \
    --set "georef.cache_dir=$tmp/cache" --set "outbox.dir=$tmp/outbox" > "$tmp/$(basename "$cfg" .yaml).log" 2>&1 & pids+=($!)
done
sky_data="$src/../shared/data/sky/wsiseg"
"$bin/livemap-edge" --config "$src/config/cameras/wsiseg-sky.yaml" --set id=sky-athens --set "site=$src/config/sites/athens.yaml" \
  --set "source.uri=$sky_data/images" --set source.fps_override=4 --set sky.analysis_period_s=0.25 --set sky.window_s=10 \
  --set "sky.valid_mask=$sky_data/mask_cam.png" --set "outbox.dir=$tmp/outbox" --set "dds.domain_id=$domain" > "$tmp/sky.log" 2>&1 & pids+=($!)
trap 'kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; cp "$tmp"/*.log "$work/" 2>/dev/null || true; rm -rf "$tmp"' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
# Waits (up to 60 s) until at least $2 segments have status $1, and for the first cloud field.
for _ in $(seq 300); do
  [[ $(curl -sf "http://127.0.0.1:$port/api/v1/segments" | grep -o '"status":"observed"' | wc -l) -ge 4 ]] && break; sleep 0.2
done
for _ in $(seq 150); do curl -sf "http://127.0.0.1:$port/api/v1/clouds" >/dev/null && break; sleep 0.2; done
node "$work/view3d.mjs" "http://127.0.0.1:$port/" "$work"
