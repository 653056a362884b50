#!/usr/bin/env bash
# A real boot of the appliance: a Debian 12 root with systemd as PID 1 in a QEMU guest
# (qemu-system-x86_64 -accel tcg, Debian's own kernel), with livemap's packages installed as
# the README's golden image has them and a provisioning bundle on its boot partition. The
# first boot must install the bundle (livemap-firstboot.service), enable and start the
# camera's unit, which must reach READY (Type=notify) on a replayed video; a stopped edge
# must be killed by systemd's watchdog and restarted; the hardening must be in force.
# tests/device/boot_probe.sh checks it inside the guest; this script checks its verdict.
# Opt-in (labels device;slow): a few minutes.
#
#   run_boot_test.sh BUILD_DIR WORK_DIR
#
# The root: debootstrap --variant=minbase with systemd, then the packages' library
# dependencies (apt, from the machine's Debian mirror), kept in WORK_DIR/base and made again
# when the packages' Depends change. Each run copies it, installs the .debs built from
# BUILD_DIR (cpack) with dpkg and enables livemap-firstboot.service (the golden image's
# step), writes the bundle with livemap-provision into its /boot and boots it. The guest's
# root is that directory over virtio-9p (the kernel's block drivers are modules; 9p's are
# loaded by a busybox initramfs, which then hands over to systemd with switch_root).
set -euo pipefail
build="$(readlink -f "$1")"
work="$(mkdir -p "$2" && readlink -f "$2")"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
src="$(cd "$here/../.." && pwd)"
# shellcheck source=tests/device/guest-lib.sh
source "$here/guest-lib.sh"
[ "$(id -u)" = 0 ] || { echo "boot test: needs root (debootstrap, chroot, a 9p root with real owners)"; exit 77; }
for tool in debootstrap chroot cpack; do command -v "$tool" >/dev/null || guest_die "$tool is missing"; done
cam=pets-view001
video=/usr/share/doc/opencv-doc/examples/data/vtest.avi
[ -f "$video" ] || guest_die "$video is missing (opencv-doc)"

guest_kernel "$work"
echo "boot test: kernel $GUEST_KVER ($GUEST_IMAGE_VERSION)"

# The packages, as CPack builds them.
rm -rf "$work/pkg-livemap" && mkdir -p "$work/pkg-livemap"
(cd "$build" && cpack -G DEB -B "$work/pkg-livemap" >"$work/cpack.log" 2>&1) || { cat "$work/cpack.log"; guest_die "cpack failed"; }
debs=("$work"/pkg-livemap/livemap-common_*.deb "$work"/pkg-livemap/livemap-edge_*.deb)

# A command in a root as image builds run it: /proc mounted (systemd-tmpfiles needs it).
in_root() {
  local dir="$1" rc=0
  shift
  mount -t proc proc "$dir/proc"
  chroot "$dir" "$@" || rc=$?
  umount "$dir/proc"
  return $rc
}

# The base root, once per set of dependencies.
mirror="$(awk '/^URIs:/ { print $2; exit }' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)"
mirror="${mirror:-http://deb.debian.org/debian}"
depends="$(for d in "${debs[@]}"; do dpkg-deb -f "$d" Depends; done | sha256sum | cut -c1-16)"
base="$work/base"
if [ "$(cat "$base/.livemap-base" 2>/dev/null || true)" != "$depends" ]; then
  echo "boot test: making the base root (debootstrap from $mirror, then the packages' dependencies)"
  rm -rf "$base"
  debootstrap --variant=minbase --include=systemd,systemd-sysv,udev,util-linux bookworm "$base" "$mirror" >"$work/debootstrap.log" 2>&1 ||
    { tail -n 20 "$work/debootstrap.log"; guest_die "debootstrap failed"; }
  mkdir -p "$base/tmp/debs" && cp "${debs[@]}" "$base/tmp/debs/"
  # apt resolves the libraries the packages need; the packages themselves go again, so each
  # run installs them afresh.
  in_root "$base" /bin/sh -c 'apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends /tmp/debs/*.deb && dpkg --purge livemap-edge livemap-common && apt-get clean' \
    >"$work/base-apt.log" 2>&1 || { tail -n 30 "$work/base-apt.log"; guest_die "installing the packages' dependencies failed"; }
  rm -rf "$base/tmp/debs"
  echo "$depends" >"$base/.livemap-base"
fi

# This run's root: the golden image (packages installed, first boot enabled), the bundle on /boot.
root="$work/root"
rm -rf "$root" && cp -a "$base" "$root"
mkdir -p "$root/tmp/debs" && cp "${debs[@]}" "$root/tmp/debs/"
in_root "$root" /bin/sh -c 'dpkg -i /tmp/debs/livemap-common_*.deb /tmp/debs/livemap-edge_*.deb && systemctl enable livemap-firstboot.service' \
  >"$work/install.log" 2>&1 || { cat "$work/install.log"; guest_die "installing the packages in the image failed"; }
rm -rf "$root/tmp/debs"
mkdir -p "$root$(dirname "$video")" && cp "$video" "$root$video"
rm -rf "$work/bundle"
"$build/bin/livemap-provision" bundle --board "$src/boards/x86-generic/profile.yaml" --camera "$src/config/cameras/$cam.yaml" \
  --hub 127.0.0.1 --interface lo --insecure -o "$work/bundle" --target "$root/boot" >"$work/bundle.log" 2>&1 ||
  { cat "$work/bundle.log"; guest_die "livemap-provision bundle failed"; }
install -m 0755 "$here/boot_probe.sh" "$root/usr/local/sbin/livemap-boot-probe"
cat >"$root/etc/systemd/system/livemap-boot-probe.service" <<EOF
[Unit]
Description=livemap boot test probe
After=multi-user.target livemap-firstboot.service
[Service]
Type=oneshot
ExecStart=/usr/local/sbin/livemap-boot-probe $cam
StandardOutput=tty
StandardError=tty
TTYPath=/dev/ttyS0
[Install]
WantedBy=multi-user.target
EOF
ln -sf /etc/systemd/system/livemap-boot-probe.service "$root/etc/systemd/system/multi-user.target.wants/livemap-boot-probe.service"
echo livemap-boot >"$root/etc/hostname"
# A machine id: this is the image's first boot for livemap, not for systemd (no first-boot prompts).
od -An -N16 -tx1 /dev/urandom | tr -d ' \n' >"$root/etc/machine-id" && echo >>"$root/etc/machine-id"

# The initramfs: 9p's modules, the root over 9p read-write, then systemd.
guest_tools
declare -gA GUEST_FOUND=()
GUEST_ORDER=()
for m in 9p 9pnet_virtio virtio_pci; do guest_add_module "$m"; done
initramfs="$work/initramfs"
rm -rf "$initramfs" && mkdir -p "$initramfs"/{bin,dev,proc,sys,newroot,lib/modules}
cp "$GUEST_BUSYBOX" "$initramfs/bin/busybox"
for b in sh mount insmod switch_root echo; do ln -s busybox "$initramfs/bin/$b"; done
mknod -m 600 "$initramfs/dev/console" c 5 1
{
  echo '#!/bin/sh'
  guest_module_init "$initramfs"
  echo 'mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144,cache=loose,rw guestroot /newroot || echo GUEST-NO-ROOT'
  echo 'echo GUEST-START'
  echo 'exec switch_root /newroot /lib/systemd/systemd'
} >"$initramfs/init"
chmod +x "$initramfs/init"
(cd "$initramfs" && find . | cpio -o -H newc --quiet) >"$work/initramfs.cpio"

log="$work/console.log"
started=$SECONDS
timeout "${GUEST_TIMEOUT:-1500}" qemu-system-x86_64 -accel tcg -m 2048 -smp 2 -nographic -no-reboot -nic none \
  -kernel "$GUEST_KERNEL" -initrd "$work/initramfs.cpio" \
  -virtfs local,path="$root",mount_tag=guestroot,security_model=passthrough,multidevs=remap \
  -append "console=ttyS0 panic=-1 rdinit=/init systemd.show_status=1" >"$log" 2>&1 || true
seconds=$((SECONDS - started))
grep -aq 'GUEST-INSMOD-FAILED\|GUEST-NO-ROOT' "$log" && { tail -n 30 "$log" >&2; guest_die "the guest could not mount its root"; }
echo "boot test: the guest ran $seconds s"
json="$(guest_result "$log" BOOT-PROBE)"
echo "BOOT-PROBE $json"
grep -a 'boot probe:' "$log" | tr -d '\r'
python3 - "$json" "$seconds" <<'PY'
import json, sys
r = json.loads(sys.argv[1])
h = r["hardening"]
problems = []
def want(ok, what):
    if not ok: problems.append(what)
want(r["firstboot_state"] == "active" and r["firstboot_result"] == "success", f"livemap-firstboot.service {r['firstboot_state']}/{r['firstboot_result']}")
want(r["bundle_installed"] and r["camera_config"], "the bundle was not installed")
want(r["enabled"] == "enabled", f"the camera's unit is {r['enabled']!r}, not enabled")
want(r["ready"], "the edge never reached READY")
want(h.get("User") == "livemap", f"User={h.get('User')}")
want(h.get("ProtectSystem") == "strict", f"ProtectSystem={h.get('ProtectSystem')}")
want(h.get("NoNewPrivileges") == "yes", f"NoNewPrivileges={h.get('NoNewPrivileges')}")
want(h.get("DevicePolicy") == "closed", f"DevicePolicy={h.get('DevicePolicy')}")
want(h.get("CapabilityBoundingSet", "x") == "", f"CapabilityBoundingSet={h.get('CapabilityBoundingSet')}")
want(h.get("WatchdogUSec") == "30s", f"WatchdogUSec={h.get('WatchdogUSec')}")
want("Read-only file system" in r["write_etc"], f"a write to /etc/livemap in the unit's namespace: {r['write_etc']}")
want("Read-only file system" in r["write_usr"], f"a write to /usr in the unit's namespace: {r['write_usr']}")
want(r["write_state"] == "allowed", f"a write to /var/lib/livemap in the unit's namespace: {r['write_state']}")
want(r["killed_at_s"] is not None, "systemd never killed the stopped edge")
want(r["ready_again_at_s"] is not None, "the edge never became READY again")
want(r["restarts_after"] == r["restarts_before"] + 1, f"restarts {r['restarts_before']} -> {r['restarts_after']}")
want(r["watchdog_timeouts_logged"] >= 1, "no 'Watchdog timeout' in the unit's journal")
if r["killed_at_s"] is not None:
    kill_after = r["killed_at_s"] - r["stopped_at_s"]
    want(25 <= kill_after <= 75, f"killed {kill_after:.1f} s after the stop (WatchdogSec=30s)")
summary = {"guest_s": int(sys.argv[2]), "ready_s": r["ready_s"],
           "kill_after_stop_s": None if r["killed_at_s"] is None else round(r["killed_at_s"] - r["stopped_at_s"], 1),
           "ready_again_after_stop_s": None if r["ready_again_at_s"] is None else round(r["ready_again_at_s"] - r["stopped_at_s"], 1),
           "multi_user_to_poweroff_s": r["uptime_s"]}
print("boot test: " + json.dumps(summary))
if problems:
    print("boot test FAILED:\n  " + "\n  ".join(problems))
    sys.exit(1)
print("boot test: passed")
PY
