#!/usr/bin/env bash
# The V4L2 backend against a real kernel driver: Debian's kernel under qemu-system-x86_64
# -accel tcg with the vivid module (the kernel's virtual video test driver), this machine's
# root shared read-only (guest-lib.sh); tests/device/v4l2_probe captures from /dev/video0 and
# the result is checked here. Opt-in (labels device;slow): about a minute.
#   run_vivid_test.sh PROBE_BINARY WORK_DIR
set -euo pipefail
probe="$(readlink -f "$1")"
work="$2"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=tests/device/guest-lib.sh
source "$here/guest-lib.sh"
mkdir -p "$work"
guest_kernel "$work"
echo "vivid test: kernel $GUEST_KVER ($GUEST_IMAGE_VERSION)"
cat >"$work/guest.sh" <<EOF
i=0; while [ ! -e /dev/video0 ] && [ \$i -lt 50 ]; do sleep 0.2; i=\$((i+1)); done
"$probe" /dev/video0 30 || echo "PROBE-EXIT \$?"
EOF
log="$work/console.log"
guest_boot "$work" "$work/guest.sh" "$log" "vivid=n_devs=1 node_types=0x1"
echo "vivid test: the guest ran ${GUEST_SECONDS} s"
json="$(guest_result "$log" V4L2-PROBE)"
echo "V4L2-PROBE $json"
python3 - "$json" <<'PY'
import json, sys
r = json.loads(sys.argv[1])
y = r.get("yuyv", {})
problems = []
if "error" in y: problems.append("YUYV open: " + y["error"])
if y.get("frames_ok", 0) != 30: problems.append(f"YUYV frames of 640x480 BGR: {y.get('frames_ok')} of 30")
if y.get("stamps_increasing", 0) != 29: problems.append(f"increasing driver stamps: {y.get('stamps_increasing')} of 29")
if not y.get("first_frame_nonblack"): problems.append("the first frame is black")
m = r.get("mjpeg", {})
# vivid has no compressed formats: a request for MJPEG either gets the driver's substitute
# (YUYV, read as such) or is refused naming the formats, never a crash or garbage frames.
if "error" in m:
    if "MJPG" not in m["error"] and "YUYV" not in m["error"]: problems.append("MJPEG refusal does not name the format: " + m["error"])
elif m.get("frames_ok", 0) != 30: problems.append(f"frames after asking for MJPEG: {m.get('frames_ok')} of 30")
if problems:
    print("vivid test FAILED: " + "; ".join(problems)); sys.exit(1)
print("vivid test passed: " + y.get("describe", ""))
PY
