#!/usr/bin/env bash
# The libcamera backend against a real kernel pipeline: Debian's kernel under
# qemu-system-x86_64 -accel tcg with the vimc driver (built out of tree from linux-source-6.1,
# guest-lib.sh), udevd and Debian's libcamera (vimc pipeline handler, ipa_vimc) from the
# shared root. In the guest, `cam -l` checks independently that libcamera sees the camera,
# then tests/device/libcamera_probe captures through LibcameraSource, restarts, and runs the
# edge runner through an unbind and rebind of the device. Opt-in (labels device;slow).
#   run_vimc_test.sh PROBE_BINARY WORK_DIR [SECONDS]
set -euo pipefail
probe="$(readlink -f "$1")"
work="$2"
seconds="${3:-30}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=tests/device/guest-lib.sh
source "$here/guest-lib.sh"
mkdir -p "$work"
command -v cam >/dev/null || guest_die "libcamera-tools (cam) is missing"
[ -f /usr/lib/x86_64-linux-gnu/libcamera/ipa_vimc.so ] || guest_die "libcamera-ipa (ipa_vimc.so) is missing"
[ -x /lib/systemd/systemd-udevd ] || guest_die "udev is missing: libcamera enumerates only devices udev has initialised"
guest_kernel "$work"
vimc="$(guest_oot_module vimc "$work")"
echo "vimc test: kernel $GUEST_KVER ($GUEST_IMAGE_VERSION), $vimc"

cat >"$work/guest.sh" <<EOF
/lib/systemd/systemd-udevd --daemon --resolve-names=never >/dev/null 2>&1
udevadm trigger --action=add >/dev/null 2>&1
udevadm settle --timeout=60
echo "CAM-L-BEGIN"
LIBCAMERA_LOG_LEVELS='*:ERROR' cam -l 2>&1
echo "CAM-L-END"
LIBCAMERA_LOG_LEVELS='*:ERROR' "$probe" "platform/vimc.0 Sensor B" "$seconds" 3 640
EOF
log="$work/console.log"
guest_boot "$work" "$work/guest.sh" "$log" "$vimc"
echo "vimc test: the guest ran ${GUEST_SECONDS} s"
sed -n '/CAM-L-BEGIN/,/CAM-L-END/p' "$log" | tr -d '\r' | grep -v 'CAM-L-' || true
json="$(guest_result "$log" LIBCAMERA-PROBE)"
echo "LIBCAMERA-PROBE $json"
cam_saw="$(sed -n '/CAM-L-BEGIN/,/CAM-L-END/p' "$log" | grep -c "platform/vimc.0 Sensor B" || true)"
python3 - "$json" "$seconds" "$cam_saw" <<'PY'
import json, sys
r = json.loads(sys.argv[1]); seconds = float(sys.argv[2]); cam_saw = int(sys.argv[3])
problems = []
if cam_saw < 1: problems.append("cam -l does not list the vimc camera")
ids = [c["id"] for c in r.get("cameras", [])]
if r["camera"] not in ids: problems.append(f"libcamera enumerates {ids}, not {r['camera']}")
if r["camera"] not in r.get("refusal", ""): problems.append("an unknown id is not refused listing the camera: " + r.get("refusal", ""))
if "open_error" in r: problems.append("open: " + r["open_error"])
c = r.get("capture", {})
if "read_error" in c: problems.append("capture: " + c["read_error"])
if c.get("frames", 0) < 100: problems.append(f"{c.get('frames', 0)} frames in {seconds:.0f} s (at least 100)")
if c.get("right_size") != c.get("frames"): problems.append(f"{c.get('right_size')} of {c.get('frames')} frames are {r.get('size')} BGR")
if c.get("stamps_increasing") != c.get("frames", 0) - 1: problems.append(f"sensor stamps increase {c.get('stamps_increasing')} times in {c.get('frames')} frames")
if c.get("dropped", 1) != 0: problems.append(f"{c.get('dropped')} frames lost (sequence gaps or failed buffers)")
# vimc numbers only the frames it hands over: a frame made with no buffer queued shows as a
# gap in the sensor stamps (about twice the usual spacing).
if c.get("intervals_over_1_5_median", 1) != 0: problems.append(f"{c.get('intervals_over_1_5_median')} gaps in the sensor stamps over 1.5x their median spacing")
if not c.get("first_frame_nonblack"): problems.append("the first frame is black")
s = r.get("restart", {})
if "open_error" in s or "read_error" in s or s.get("frames", 0) < 10: problems.append(f"restart: {s}")
v = r.get("recovery", {})
if not v.get("running_before"): problems.append(f"the runner never ran: {v}")
if v.get("loss_seen_ms", -1) < 0: problems.append("the runner did not see the camera go")
if v.get("recovered_ms", -1) < 0: problems.append("the runner did not capture again after the rebind")
# Back within the runner's current back-off delay, plus one open (about 0.4 s under emulation).
elif v["recovered_ms"] > v.get("backoff_delay_ms", 0) + 1000: problems.append(f"recovered {v['recovered_ms']:.0f} ms after the rebind, the back-off was {v['backoff_delay_ms']} ms")
if problems:
    print("vimc test FAILED: " + "; ".join(problems)); sys.exit(1)
print(f"vimc test passed: {c['frames']} frames in {c['span_s']:.1f} s ({c['fps']:.1f} fps), none lost (stamp spacing median {c['interval_median_ms']:.1f} ms, max {c['interval_max_ms']:.1f} ms); restart {s['frames']} frames; "
      f"loss seen after {v['loss_seen_ms']:.0f} ms, captured again {v['recovered_ms']:.0f} ms after the rebind (back-off {v['backoff_delay_ms']} ms)")
PY
