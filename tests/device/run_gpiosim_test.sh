#!/usr/bin/env bash
# The appliance on real GPIO lines: Debian's kernel under qemu-system-x86_64 -accel tcg with
# the gpio-sim driver (built out of tree from linux-source-6.1, guest-lib.sh). In the guest a
# gpio-sim chip is made through configfs with the label and line names of the Raspberry Pi 5
# profile (boards/rpi5/profile.yaml: pinctrl-rp1, GPIO17/22/27), and a second chip that the
# tree's refuse_bias test module makes refuse the pull-up bias; gpiod's `gpioinfo` checks the
# lines independently, then tests/device/gpio_probe runs the appliance on them through
# libgpiod. Opt-in (labels device;slow).
#   run_gpiosim_test.sh PROBE_BINARY WORK_DIR [SECONDS_PER_PATTERN] [TAMPER_CHANGES]
set -euo pipefail
probe="$(readlink -f "$1")"
work="$2"
seconds="${3:-10}"
changes="${4:-100}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
profile="$(readlink -f "$here/../../boards/rpi5/profile.yaml")"
# shellcheck source=tests/device/guest-lib.sh
source "$here/guest-lib.sh"
mkdir -p "$work"
command -v gpioinfo >/dev/null || guest_die "gpiod (gpioinfo) is missing"
guest_kernel "$work"
sim="$(guest_oot_module gpio-sim "$work")"
refuse="$(guest_oot_module refuse_bias "$work")"
echo "gpio-sim test: kernel $GUEST_KVER ($GUEST_IMAGE_VERSION), $sim"

cat >"$work/guest.sh" <<EOF
cfg=/sys/kernel/config/gpio-sim/livemap
mkdir \$cfg \$cfg/bank0 \$cfg/bank1
echo 28 >\$cfg/bank0/num_lines
echo pinctrl-rp1 >\$cfg/bank0/label
for l in 17:GPIO17 22:GPIO22 27:GPIO27; do mkdir \$cfg/bank0/line\${l%%:*}; echo \${l#*:} >\$cfg/bank0/line\${l%%:*}/name; done
echo 4 >\$cfg/bank1/num_lines
echo livemap-no-pull >\$cfg/bank1/label
mkdir \$cfg/bank1/line2; echo DOOR >\$cfg/bank1/line2/name
echo 1 >\$cfg/live || echo "GPIOSIM-NOT-LIVE"
dev=\$(cat \$cfg/dev_name)
chip0=\$(cat \$cfg/bank0/chip_name)
chip1=\$(cat \$cfg/bank1/chip_name)
insmod "$refuse" label=livemap-no-pull || echo "GPIOSIM-NO-REFUSE-MODULE"
echo "GPIOINFO-BEGIN"
gpioinfo pinctrl-rp1 | grep -E 'GPIO(17|22|27)'
gpioinfo livemap-no-pull | grep DOOR
echo "GPIOINFO-END"
sed 's/^tamper_switch:.*/tamper_switch: {chip: livemap-no-pull, line: DOOR}/' "$profile" >/run/no-pull.yaml
"$probe" "$profile" /sys/devices/platform/\$dev/\$chip0 /run/no-pull.yaml /sys/devices/platform/\$dev/\$chip1 "$seconds" "$changes"
EOF
log="$work/console.log"
guest_boot "$work" "$work/guest.sh" "$log" "$sim"
echo "gpio-sim test: the guest ran ${GUEST_SECONDS} s"
grep -aq 'GPIOSIM-NOT-LIVE\|GPIOSIM-NO-REFUSE-MODULE' "$log" && { tail -n 40 "$log" >&2; guest_die "the gpio-sim chips could not be made"; }
sed -n '/GPIOINFO-BEGIN/,/GPIOINFO-END/p' "$log" | tr -d '\r' | grep -v 'GPIOINFO-' || true
named="$(sed -n '/GPIOINFO-BEGIN/,/GPIOINFO-END/p' "$log" | grep -cE '"(GPIO17|GPIO22|GPIO27|DOOR)"' || true)"
json="$(guest_result "$log" GPIO-PROBE)"
echo "GPIO-PROBE $json"
warned="$(grep -ac "line 'DOOR' on chip '.*': the chip refuses the pull-up bias" "$log" || true)"
python3 - "$json" "$changes" "$named" "$warned" <<'PY'
import json, sys
r = json.loads(sys.argv[1]); changes = int(sys.argv[2]); named = int(sys.argv[3]); warned = int(sys.argv[4])
problems = []
if warned < 1: problems.append("no warning in the log that the no-pull chip refused the pull-up")
if named != 4: problems.append(f"gpioinfo shows {named} of the 4 named lines")
lines = r.get("lines", {})
if not (lines.get("led") and lines.get("tamper") and lines.get("illuminator")) or lines.get("problems"):
    problems.append(f"the profile's lines: {lines}")
for p in r.get("led", []):
    if p.get("runs", 0) < 4: problems.append(f"LED {p['pattern']}: {p.get('runs')} runs seen")
    elif p["worst_abs_error_ms"] > 10: problems.append(f"LED {p['pattern']}: runs off by up to {p['worst_abs_error_ms']:.1f} ms (median {p['median_abs_error_ms']:.1f})")
    if p.get("shown") != p["pattern"]: problems.append(f"LED {p['pattern']}: the appliance showed {p.get('shown')}")
t = r.get("tamper", {})
if t.get("changes_seen") != changes or t.get("wrong_level_after_rest") != 0 or t.get("openings") != changes // 2:
    problems.append(f"tamper: {t}")
if t.get("stamp_worst_error_ms", 1e9) > 50: problems.append(f"tamper change times off by up to {t.get('stamp_worst_error_ms')} ms")
i = r.get("illuminator", {})
sw = i.get("switch_times", [])
if i.get("switches") != 2 or len(sw) != 2 or not sw[0]["on"] or sw[1]["on"]:
    problems.append(f"illuminator: {i}")
else:
    for s in sw:
        if not (i["dwell_s"] <= s["after_crossing_s"] <= i["dwell_s"] + 0.25):
            problems.append(f"illuminator switched {s['after_crossing_s']:.3f} s after the crossing (dwell {i['dwell_s']} s)")
a = r.get("absent_line", {})
if a.get("illuminator") or not a.get("led") or not a.get("tamper") or not any("illuminator" in m and "GPIO99" in m for m in a.get("problems", [])):
    problems.append(f"absent line: {a}")
b = r.get("refused_bias", {})
if not b.get("direct_pull_up_refused"): problems.append(f"the no-pull chip accepted the pull-up: {b}")
sw = b.get("switch", {})
if not b.get("tamper") or b.get("problems") or sw.get("changes_seen") != 4 or sw.get("wrong_level_after_rest") != 0:
    problems.append(f"tamper on the no-pull chip: {b}")
if problems:
    print("gpio-sim test FAILED: " + "; ".join(problems)); sys.exit(1)
leds = ", ".join(f"{p['pattern']} {p['median_abs_error_ms']:.1f}/{p['worst_abs_error_ms']:.1f} ms" for p in r["led"])
print(f"gpio-sim test passed: LED run error median/worst {leds}; {t['changes_seen']} debounced changes from {changes} bouncing movements "
      f"(change times within {t['stamp_worst_error_ms']:.1f} ms); illuminator switched after "
      f"{i['switch_times'][0]['after_crossing_s']:.3f} s and {i['switch_times'][1]['after_crossing_s']:.3f} s (dwell {i['dwell_s']} s); "
      f"absent line and refused pull-up answered as documented")
PY
