#!/usr/bin/env bash
# The V4L2 backend against a real kernel driver: boots Debian's kernel under
# qemu-system-x86_64 -accel tcg with an initramfs holding busybox, the vivid module (the
# kernel's virtual video test driver) and tests/device/v4l2_probe, runs the probe on
# /dev/video0 and checks what it captured. Opt-in (labels device;slow): about a minute.
#   run_vivid_test.sh PROBE_BINARY WORK_DIR
# Needs qemu-system-x86, busybox-static, cpio (boards/common/install-deps.sh installs them
# with LIVEMAP_WITH_DEVICE_TESTS=1) and Debian's linux-image-amd64 package file, fetched with
# apt-get download into WORK_DIR when /boot and /lib/modules do not have the driver.
set -euo pipefail
probe="$1"
work="$2"
mkdir -p "$work"
for tool in qemu-system-x86_64 cpio; do
  command -v "$tool" >/dev/null || { echo "vivid test: $tool is missing (apt-get install qemu-system-x86 cpio)" >&2; exit 1; }
done
busybox=/bin/busybox
[ -x "$busybox" ] && file -L "$busybox" 2>/dev/null | grep -q static || busybox=/usr/bin/busybox
[ -x "$busybox" ] || { echo "vivid test: busybox-static is missing" >&2; exit 1; }

# The kernel and its modules: the running system's if they include vivid, else the package.
kernel=""
moddir=""
for k in /boot/vmlinuz-*; do
  v="${k#/boot/vmlinuz-}"
  if [ -f "/lib/modules/$v/kernel/drivers/media/test-drivers/vivid/vivid.ko" ]; then kernel="$k"; moddir="/lib/modules/$v"; fi
done
if [ -z "$kernel" ]; then
  if ! ls "$work"/pkg/linux-image-6*.deb >/dev/null 2>&1; then
    mkdir -p "$work/pkg"
    dep="$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-6/{print $2; exit}')"
    (cd "$work/pkg" && apt-get download "$dep" >/dev/null) || { echo "vivid test: cannot download $dep" >&2; exit 1; }
  fi
  rm -rf "$work/kernel" && mkdir -p "$work/kernel"
  dpkg-deb -x "$(ls "$work"/pkg/linux-image-6*.deb | head -n 1)" "$work/kernel"
  kernel="$(ls "$work"/kernel/boot/vmlinuz-* | head -n 1)"
  moddir="$(ls -d "$work"/kernel/lib/modules/* | head -n 1)"
fi
echo "vivid test: kernel $kernel"

root="$work/initramfs"
rm -rf "$root" && mkdir -p "$root"/{bin,dev,proc,sys,lib/modules,tmp}
cp "$busybox" "$root/bin/busybox"
for applet in sh mount insmod sleep ls poweroff cat echo; do ln -s busybox "$root/bin/$applet"; done

# vivid and the modules it depends on, in load order (from each module's depends= field).
declare -A found=()
order=()
module_path() { find "$moddir/kernel" -name "$1.ko" -o -name "${1//-/_}.ko" | head -n 1; }
add_module() {
  local name="$1" path deps d
  [ -n "${found[$name]:-}" ] && return
  path="$(module_path "$name")"
  [ -n "$path" ] || { echo "vivid test: module $name not found under $moddir" >&2; exit 1; }
  found[$name]=1
  deps="$(strings -a "$path" | sed -n 's/^depends=//p' | head -n 1)"
  for d in ${deps//,/ }; do add_module "$d"; done
  order+=("$path")
}
add_module vivid
for m in "${order[@]}"; do cp "$m" "$root/lib/modules/"; done

# The probe and every shared library it needs.
cp "$probe" "$root/bin/v4l2_probe"
ldd "$probe" | awk '/=> \//{print $3} /^\t\/lib/{print $1}' | sort -u | while read -r lib; do
  mkdir -p "$root$(dirname "$lib")"
  cp -L "$lib" "$root$lib"
done
mkdir -p "$root/lib64"
cp -L /lib64/ld-linux-x86-64.so.2 "$root/lib64/"

{
  echo '#!/bin/sh'
  echo 'mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev'
  for m in "${order[@]}"; do
    b="$(basename "$m")"
    if [ "$b" = vivid.ko ]; then
      echo "insmod /lib/modules/$b n_devs=1 node_types=0x1 || echo 'INSMOD-FAILED $b'"
    else
      echo "insmod /lib/modules/$b || echo 'INSMOD-FAILED $b'"
    fi
  done
  echo 'i=0; while [ ! -e /dev/video0 ] && [ $i -lt 50 ]; do sleep 0.2; i=$((i+1)); done'
  echo '/bin/v4l2_probe /dev/video0 30 || echo "PROBE-EXIT $?"'
  echo 'poweroff -f'
} >"$root/init"
chmod +x "$root/init"
(cd "$root" && find . | cpio -o -H newc --quiet) >"$work/initramfs.cpio"

log="$work/console.log"
timeout 900 qemu-system-x86_64 -accel tcg -m 2048 -smp 1 -nographic -no-reboot \
  -kernel "$kernel" -initrd "$work/initramfs.cpio" \
  -append "console=ttyS0 panic=-1 quiet rdinit=/init" >"$log" 2>&1 || true
line="$(grep -ao 'V4L2-PROBE {.*}' "$log" | tail -n 1 || true)"
if [ -z "$line" ]; then
  echo "vivid test: the probe printed nothing; console:" >&2
  tail -n 40 "$log" >&2
  exit 1
fi
echo "$line"
json="${line#V4L2-PROBE }"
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
