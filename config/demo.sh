#!/usr/bin/env bash
# The main job: installs what is missing, builds, starts livemap-hub, one livemap-edge
# replaying the PETS 2009 video (Debian's opencv-doc) against its calibration, and one sky
# camera replaying the WSISEG all-sky stills (../shared/data/sky/wsiseg, when present; the
# build trains its cloud classifier on them), and serves the hub on http://127.0.0.1:8080/
# until Ctrl-C.
#   LIVEMAP_DEMO_PORT=8081 bash config/demo.sh    another port
#
#   bash config/demo.sh athens    the city demo instead: central Athens on its DSM, six
#   simulated street cameras on roofs (config/cameras/athens-*.yaml, one livemap-edge each,
#   source.kind simulated: the scenario's traffic seen through each camera's real coverage,
#   tracked by the real edge tracker), the hub inferring the streets no camera sees, and the
#   simulation's truth served for the map's truth layer (livemap-edge truth).
set -euo pipefail
demo="${1:-${LIVEMAP_DEMO:-pets}}"
case "$demo" in pets|athens) ;; *) echo "usage: $0 [pets|athens]" >&2; exit 2 ;; esac
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/boards/common/install-deps.sh"
build="$(bash "$root/boards/common/build.sh" | tail -n 1)"
port="${LIVEMAP_DEMO_PORT:-8080}"
state="$build/demo"
mkdir -p "$state"
export CYCLONEDDS_URI="file://$root/config/dds/loopback.xml"

# Waits for the hub (pid $1, log $2) to answer /healthz; shows its log and fails if it exits.
wait_for_hub() {
  for _ in $(seq 1 50); do
    curl -fs "http://127.0.0.1:$port/healthz" >/dev/null 2>&1 && return 0
    if ! kill -0 "$1" 2>/dev/null; then cat "$2" >&2; exit 1; fi
    sleep 0.2
  done
}

if [ "$demo" = athens ]; then
  epoch="$(date +%s)"
  pids=()
  "$build/bin/livemap-hub" --config "$root/config/hub-athens.yaml" \
    --set "database.path=$state/hub-athens.sqlite3" --set "http.port=$port" \
    --set "scene.truth_file=$state/athens-truth.json" >"$state/hub-athens.log" 2>&1 &
  hub=$!
  pids+=("$hub")
  "$build/bin/livemap-edge" truth --scenario "$root/config/sites/athens-scenario.yaml" --epoch-unix-s "$epoch" \
    -o "$state/athens-truth.json" >"$state/athens-truth.log" 2>&1 &
  pids+=($!)
  for cfg in "$root"/config/cameras/athens-*.yaml; do
    name="$(basename "$cfg" .yaml)"
    "$build/bin/livemap-edge" --config "$cfg" --set "source.epoch_unix_s=$epoch" \
      --set "georef.cache_dir=$state/cache" --set "outbox.dir=$state/outbox" >"$state/$name.log" 2>&1 &
    pids+=($!)
  done
  sky_dir="$root/../shared/data/sky/wsiseg"
  if [ -d "$sky_dir/images" ]; then
    "$build/bin/livemap-edge" --config "$root/config/cameras/wsiseg-sky.yaml" --set id=sky-athens --set "site=$root/config/sites/athens.yaml" \
      --set "source.uri=$sky_dir/images" --set "sky.valid_mask=$sky_dir/mask_cam.png" \
      --set "outbox.dir=$state/outbox" >"$state/sky-athens.log" 2>&1 &
    pids+=($!)
  fi
  trap 'kill -TERM "${pids[@]}" 2>/dev/null || true; wait "${pids[@]}" 2>/dev/null || true' EXIT INT TERM
  wait_for_hub "$hub" "$state/hub-athens.log"
  cat <<MSG
livemap city demo (Athens) running (logs and database in $state):
  http://127.0.0.1:$port/                      the live map (Show 3D view; the layer "Simulation truth" shows the simulation)
  http://127.0.0.1:$port/api/v1/traffic        every segment: observed by a camera or inferred
  http://127.0.0.1:$port/api/v1/scene/truth    the simulation's truth per segment
  http://127.0.0.1:$port/api/v1/cameras        the six simulated cameras and their coverage
Press Ctrl-C to stop.
MSG
  wait "$hub"
  exit 0
fi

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

wait_for_hub "$hub" "$state/hub.log"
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
