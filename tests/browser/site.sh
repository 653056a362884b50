# Sourced by the browser tests: the processes behind a map page. With $bin, $src, $tmp, $port
# and $domain set and $tmp/hub.yaml written, starts the hub, a simulated edge (sim-0: four
# segments, twelve moving objects, its CameraInfo) and a sky camera (sky-0) replaying the
# WSISEG stills, stops them on exit (copying the hub's log to $work), and waits for the hub.
"$bin/livemap-hub" --config "$tmp/hub.yaml" > "$tmp/hub.log" 2>&1 & hub=$!
"$bin/livemap-bench" edge-sim --camera sim-0 --domain "$domain" --outbox-dir "$tmp/outbox" --rate 4 --segments 4 --objects 12 > "$tmp/sim.log" 2>&1 & sim=$!
sky_data="$src/../shared/data/sky/wsiseg"
"$bin/livemap-edge" --config "$src/config/cameras/wsiseg-sky.yaml" --set id=sky-0 --set "source.uri=$sky_data/images" \
  --set source.fps_override=4 --set sky.analysis_period_s=0.25 --set sky.window_s=10 --set "sky.valid_mask=$sky_data/mask_cam.png" \
  --set "outbox.dir=$tmp/outbox" --set "dds.domain_id=$domain" > "$tmp/sky.log" 2>&1 & sky=$!
trap 'kill $sim $sky $hub 2>/dev/null || true; wait 2>/dev/null || true; cp "$tmp/hub.log" "$work/hub.log" 2>/dev/null || true; rm -rf "$tmp"' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
# Waits (up to 30 s) until at least $2 segments have status $1.
wait_for_segments() {
  for _ in $(seq 150); do
    [[ $(curl -sf "http://127.0.0.1:$port/api/v1/segments" | grep -o "\"status\":\"$1\"" | wc -l) -ge "$2" ]] && return; sleep 0.2
  done
}
# Waits (up to 30 s) for the sky camera's first window to make a cloud field.
wait_for_clouds() {
  for _ in $(seq 150); do curl -sf "http://127.0.0.1:$port/api/v1/clouds" >/dev/null && return; sleep 0.2; done
}
