#!/usr/bin/env bash
# The main job: installs what is missing, builds, starts livemap-hub, one livemap-edge
# replaying the PETS 2009 video (Debian's opencv-doc) against its calibration, and one sky
# camera replaying the WSISEG all-sky stills (../shared/data/sky/wsiseg, when present; the
# build trains its cloud classifier on them), and serves the hub on http://127.0.0.1:8080/
# until Ctrl-C.
#   LIVEMAP_DEMO_PORT=8081 bash config/demo.sh    another port
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/boards/common/install-deps.sh"
build="$(bash "$root/boards/common/build.sh" | tail -n 1)"
port="${LIVEMAP_DEMO_PORT:-8080}"
state="$build/demo"
mkdir -p "$state"
export CYCLONEDDS_URI="file://$root/config/dds/loopback.xml"

"$build/bin/livemap-hub" --config "$root/config/hub.yaml" \
  --set "database.path=$state/hub.sqlite3" --set "http.port=$port" >"$state/hub.log" 2>&1 &
hub=$!
"$build/bin/livemap-edge" --config "$root/config/cameras/pets-view001.yaml" \
  --set "georef.cache_dir=$state/cache" --set "outbox.dir=$state/outbox" >"$state/edge.log" 2>&1 &
edge=$!
sky_dir="$root/../shared/data/sky/wsiseg"
sky=""
if [ -d "$sky_dir/images" ]; then
  "$build/bin/livemap-edge" --config "$root/config/cameras/wsiseg-sky.yaml" \
    --set "source.uri=$sky_dir/images" --set "sky.valid_mask=$sky_dir/mask_cam.png" \
    --set "outbox.dir=$state/outbox" >"$state/sky.log" 2>&1 &
  sky=$!
fi
stop() {
  kill -TERM "$edge" "$hub" $sky 2>/dev/null || true
  wait "$edge" "$hub" $sky 2>/dev/null || true
}
trap stop EXIT INT TERM

for _ in $(seq 1 50); do
  curl -fs "http://127.0.0.1:$port/healthz" >/dev/null 2>&1 && break
  if ! kill -0 "$hub" 2>/dev/null; then cat "$state/hub.log" >&2; exit 1; fi
  sleep 0.2
done
cat <<MSG
livemap demo running (logs and database in $state):
  http://127.0.0.1:$port/                 the live map
  http://127.0.0.1:$port/api/v1/cameras   cameras and their health
  http://127.0.0.1:$port/api/v1/segments  road segments (GeoJSON)
  http://127.0.0.1:$port/api/v1/clouds    cloud field (first one after the sky camera's first minute)
  http://127.0.0.1:$port/metrics          Prometheus metrics
  http://127.0.0.1:$port/healthz          hub status
Press Ctrl-C to stop.
MSG
wait "$hub"
