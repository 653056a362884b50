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
#   run_boot_test.sh BUILD_DIR WORK_DIR [arm64]
#
# amd64 (the default): qemu-system-x86_64 on the build tree's packages. arm64: qemu-system-aarch64
# -M virt -cpu cortex-a72 on the arm64 packages of boards/common/build-arm64.sh (BUILD_DIR is
# build-arm64), the Raspberry Pi 4 board profile, Debian's arm64 kernel. An arm64 root cannot
# be finished in a chroot here (no binfmt_misc): debootstrap unpacks it on this machine
# (--foreign) and its second stage, like the packages' installation, runs in the guest, with a
# shell as PID 1.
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
arch="${3:-amd64}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
src="$(cd "$here/../.." && pwd)"
# shellcheck source=tests/device/guest-lib.sh
source "$here/guest-lib.sh"
[ "$(id -u)" = 0 ] || { echo "boot test: needs root (debootstrap, chroot, a 9p root with real owners)"; exit 77; }
for tool in debootstrap chroot cpack; do command -v "$tool" >/dev/null || guest_die "$tool is missing"; done
case "$arch" in
  amd64) qemu=(qemu-system-x86_64 -accel tcg); console=ttyS0; board=x86-generic ;;
  arm64) qemu=(qemu-system-aarch64 -M virt -cpu cortex-a72); console=ttyAMA0; board=rpi4
         command -v qemu-system-aarch64 >/dev/null || guest_die "qemu-system-aarch64 is missing (qemu-system-arm)" ;;
  *) guest_die "architecture $arch: amd64 or arm64" ;;
esac
cam=pets-view001
video=/usr/share/doc/opencv-doc/examples/data/vtest.avi
[ -f "$video" ] || guest_die "$video is missing (opencv-doc)"

guest_kernel "$work"
mirror="$(awk '/^URIs:/ { print $2; exit }' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)"
mirror="${mirror:-http://deb.debian.org/debian}"
if [ "$arch" = amd64 ]; then
  # The packages, as CPack builds them.
  rm -rf "$work/pkg-livemap" && mkdir -p "$work/pkg-livemap"
  (cd "$build" && cpack -G DEB -B "$work/pkg-livemap" >"$work/cpack.log" 2>&1) || { cat "$work/cpack.log"; guest_die "cpack failed"; }
  debs=("$work"/pkg-livemap/livemap-common_*.deb "$work"/pkg-livemap/livemap-edge_*.deb)
  provision="$build/bin/livemap-provision"
else
  # The packages of boards/common/build-arm64.sh, and the arm64 kernel of the same release as
  # the amd64 one, fetched through that build's arm64 apt (boards/common/arm64-sysroot.sh).
  debs=("$build"/livemap-common_*_arm64.deb "$build"/livemap-edge_*_arm64.deb)
  [ -f "${debs[0]}" ] && [ -f "${debs[1]}" ] || guest_die "no arm64 packages in $build: run boards/common/build-arm64.sh"
  [ -d "$build/apt" ] || guest_die "no arm64 apt in $build/apt (boards/common/arm64-sysroot.sh)"
  apt_arm64=(apt-get -q -o "Dir=$build/apt" -o "Dir::State::status=$build/apt/var/lib/dpkg/status"
             -o APT::Architecture=arm64 -o "APT::Architectures::=arm64" -o Debug::NoLocking=1 -o APT::Install-Recommends=false)
  kpkg="linux-image-${GUEST_KVER%-amd64}-arm64"
  if [ ! -f "$work/kernel-arm64/$kpkg/.unpacked" ]; then
    rm -rf "$work/kernel-arm64" && mkdir -p "$work/kernel-arm64/$kpkg"
    (cd "$work/kernel-arm64" && "${apt_arm64[@]}" download "$kpkg" >/dev/null 2>&1) || guest_die "cannot download $kpkg"
    dpkg-deb -x "$work"/kernel-arm64/"$kpkg"_*.deb "$work/kernel-arm64/$kpkg" && touch "$work/kernel-arm64/$kpkg/.unpacked"
  fi
  GUEST_KVER="${GUEST_KVER%-amd64}-arm64"
  GUEST_KERNEL="$work/kernel-arm64/$kpkg/boot/vmlinuz-$GUEST_KVER"
  GUEST_MODDIR="$work/kernel-arm64/$kpkg/lib/modules/$GUEST_KVER"
  # livemap-provision runs here, on the provisioning machine: the amd64 build's.
  provision="$(readlink -f "$src/build/bin/livemap-provision" 2>/dev/null || true)"
  [ -x "$provision" ] || guest_die "the arm64 boot test provisions with the amd64 build's $src/build/bin/livemap-provision: build it first"
fi
echo "boot test: $arch, kernel $GUEST_KVER"

# The initramfs: 9p's modules, the root over 9p read-write, then systemd, or the program the
# kernel's command line gives after "--" (a shell script as PID 1 for the arm64 root's setup).
guest_tools
GUEST_BUSYBOX_ARCH="$GUEST_BUSYBOX"
if [ "$arch" = arm64 ]; then
  if [ ! -x "$work/busybox-arm64/bin/busybox" ]; then
    rm -rf "$work/busybox-arm64" && mkdir -p "$work/busybox-arm64"
    (cd "$work/busybox-arm64" && "${apt_arm64[@]}" download busybox-static >/dev/null 2>&1 && dpkg-deb -x busybox-static_*.deb .) ||
      guest_die "cannot fetch busybox-static for arm64"
  fi
  GUEST_BUSYBOX_ARCH="$work/busybox-arm64/bin/busybox"
fi
declare -gA GUEST_FOUND=()
GUEST_ORDER=()
for m in 9p 9pnet_virtio virtio_pci; do guest_add_module "$m"; done
initramfs="$work/initramfs-$arch"
rm -rf "$initramfs" && mkdir -p "$initramfs"/{bin,dev,proc,sys,newroot,lib/modules}
cp "$GUEST_BUSYBOX_ARCH" "$initramfs/bin/busybox"
for b in sh mount insmod switch_root echo; do ln -s busybox "$initramfs/bin/$b"; done
mknod -m 600 "$initramfs/dev/console" c 5 1
{
  echo '#!/bin/sh'
  guest_module_init "$initramfs"
  echo 'mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144,cache=loose,rw guestroot /newroot || echo GUEST-NO-ROOT'
  echo 'echo GUEST-START'
  echo '[ $# -gt 0 ] || set -- /lib/systemd/systemd'
  echo 'exec switch_root /newroot "$@"'
} >"$initramfs/init"
chmod +x "$initramfs/init"
(cd "$initramfs" && find . | cpio -o -H newc --quiet) >"$work/initramfs-$arch.cpio"

# boot_guest ROOT LOG [PROGRAM ARGS...]: boots with ROOT as the guest's root.
boot_guest() {
  local dir="$1" log="$2" started=$SECONDS
  shift 2
  timeout "${GUEST_TIMEOUT:-1500}" "${qemu[@]}" -m 2048 -smp 2 -nographic -no-reboot -nic none \
    -kernel "$GUEST_KERNEL" -initrd "$work/initramfs-$arch.cpio" \
    -virtfs local,path="$dir",mount_tag=guestroot,security_model=passthrough,multidevs=remap \
    -append "console=$console panic=-1 rdinit=/init systemd.show_status=1${*:+ -- $*}" >"$log" 2>&1 || true
  GUEST_SECONDS=$((SECONDS - started))
  grep -aq 'GUEST-INSMOD-FAILED\|GUEST-NO-ROOT' "$log" && { tail -n 30 "$log" >&2; guest_die "the guest could not mount its root"; }
  return 0
}
# in_guest ROOT LOG SCRIPT: runs the shell SCRIPT as PID 1 of a guest on ROOT (arm64 programs
# run only there), which must print GUEST-SETUP-OK.
in_guest() {
  local dir="$1" log="$2"
  { echo '#!/bin/sh'
    echo 'mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev'
    echo 'export PATH=/usr/sbin:/usr/bin:/sbin:/bin'
    echo "( $3 ) && echo GUEST-SETUP-OK"
    echo 'sync; echo o > /proc/sysrq-trigger; sleep 10'
  } >"$dir/livemap-setup.sh"
  chmod +x "$dir/livemap-setup.sh"
  boot_guest "$dir" "$log" /bin/sh /livemap-setup.sh
  rm -f "$dir/livemap-setup.sh"
  grep -aq GUEST-SETUP-OK "$log" || { tail -n 40 "$log" >&2; guest_die "the setup in the guest failed (console: $log)"; }
}

# The base root, once per set of dependencies.
depends="$(for d in "${debs[@]}"; do dpkg-deb -f "$d" Depends; done | sha256sum | cut -c1-16)"
base="$work/base-$arch"
if [ "$(cat "$base/.livemap-base" 2>/dev/null || true)" != "$depends" ] && [ "$arch" = arm64 ]; then
  echo "boot test: making the arm64 base root (debootstrap --foreign from $mirror with the packages' dependencies; its second stage in the guest)"
  rm -rf "$base"
  # The packages' dependencies as apt resolves them (real names: debootstrap knows no virtual packages).
  include="$("${apt_arm64[@]}" -s install "${debs[@]}" systemd systemd-sysv udev util-linux 2>/dev/null |
             sed -n 's/^Inst \([^ ]*\) .*/\1/p' | grep -v '^livemap-' | paste -sd,)"
  [ -n "$include" ] || guest_die "the arm64 apt resolved no dependencies for the packages"
  debootstrap --arch=arm64 --foreign --variant=minbase --include="$include" bookworm "$base" "$mirror" >"$work/debootstrap-arm64.log" 2>&1 ||
    { tail -n 20 "$work/debootstrap-arm64.log"; guest_die "debootstrap (arm64, first stage) failed"; }
  # The first stage leaves /proc a link to the host's, for a chroot; the guest mounts its own.
  rm -f "$base/proc" && mkdir -p "$base/proc"
  # The second stage checks that device nodes work where the root is, by opening one it makes;
  # QEMU's 9p refuses to open device nodes (the guest's /dev is devtmpfs), so that check goes.
  echo 'check_sane_mount () { :; }' >>"$base/debootstrap/functions"
  in_guest "$base" "$work/second-stage.log" '/debootstrap/debootstrap --second-stage && apt-get clean'
  echo "boot test: the arm64 second stage ran ${GUEST_SECONDS} s in the guest"
  echo "$depends" >"$base/.livemap-base"
  rm -f "$base/.livemap-upgraded"
fi
if [ "$arch" = arm64 ] && [ ! -f "$base/.livemap-upgraded" ]; then
  # debootstrap takes one suite: the root is bookworm as released. A golden image is brought up
  # to date (the packages are built against the current point release and security updates,
  # and their shlibs-derived Depends ask for those versions): apt works out the upgrade against
  # the root's own dpkg status and downloads it here, dpkg installs it in the guest.
  mapfile -t upgrade < <("${apt_arm64[@]}" -o "Dir::State::status=$base/var/lib/dpkg/status" -s dist-upgrade 2>/dev/null |
                         sed -n 's/^Inst \([^ ]*\) \[[^]]*\] (\([^ ]*\) .*\[\([a-z0-9]*\)\]).*$/\1_\2_\3.deb/p')
  if [ ${#upgrade[@]} -gt 0 ]; then
    "${apt_arm64[@]}" -o "Dir::State::status=$base/var/lib/dpkg/status" --download-only -y dist-upgrade >"$work/upgrade-download.log" 2>&1 ||
      { tail -n 20 "$work/upgrade-download.log"; guest_die "downloading the arm64 root's updates failed"; }
    mkdir -p "$base/tmp/updates"
    for f in "${upgrade[@]}"; do cp "$build/apt/var/cache/apt/archives/${f//:/%3a}" "$base/tmp/updates/"; done
    # A second pass installs what a pre-dependency held back in the first.
    in_guest "$base" "$work/upgrade.log" 'export DEBIAN_FRONTEND=noninteractive; dpkg --skip-same-version -i /tmp/updates/*.deb || dpkg --skip-same-version -i /tmp/updates/*.deb'
    rm -rf "$base/tmp/updates"
    echo "boot test: ${#upgrade[@]} updates installed in the arm64 root in ${GUEST_SECONDS} s"
  fi
  touch "$base/.livemap-upgraded"
fi
[ "$arch" = amd64 ] && guest_amd64_base "$base" "$work" "$mirror" "" "${debs[@]}"

# This run's root: the golden image (packages installed, first boot enabled), the bundle on /boot.
root="$work/root"
rm -rf "$root" && cp -a "$base" "$root"
mkdir -p "$root/tmp/debs" && cp "${debs[@]}" "$root/tmp/debs/"
golden='DEBIAN_FRONTEND=noninteractive dpkg -i /tmp/debs/livemap-common_*.deb /tmp/debs/livemap-edge_*.deb && systemctl enable livemap-firstboot.service'
if [ "$arch" = amd64 ]; then
  guest_in_root "$root" /bin/sh -c "$golden" >"$work/install.log" 2>&1 || { cat "$work/install.log"; guest_die "installing the packages in the image failed"; }
else
  in_guest "$root" "$work/install.log" "$golden"
fi
rm -rf "$root/tmp/debs"
mkdir -p "$root$(dirname "$video")" && cp "$video" "$root$video"
rm -rf "$work/bundle"
"$provision" bundle --board "$src/boards/$board/profile.yaml" --camera "$src/config/cameras/$cam.yaml" --set "board=$board" \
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
TTYPath=/dev/$console
[Install]
WantedBy=multi-user.target
EOF
ln -sf /etc/systemd/system/livemap-boot-probe.service "$root/etc/systemd/system/multi-user.target.wants/livemap-boot-probe.service"
echo livemap-boot >"$root/etc/hostname"
# A machine id: this is the image's first boot for livemap, not for systemd (no first-boot prompts).
od -An -N16 -tx1 /dev/urandom | tr -d ' \n' >"$root/etc/machine-id" && echo >>"$root/etc/machine-id"

log="$work/console-$arch.log"
boot_guest "$root" "$log"
seconds=$GUEST_SECONDS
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
