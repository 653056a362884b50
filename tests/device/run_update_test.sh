#!/usr/bin/env bash
# Signed A/B updates with RAUC on a real boot: an x86-64 unit in a QEMU guest (UEFI firmware,
# GRUB choosing the root slot as RAUC's GRUB backend asks, Debian 12 with systemd) on a disk
# with the layout of boards/x86-generic/rauc/README.md: a FAT boot partition (GRUB, its
# environment, the provisioning bundle), root slots A and B, and the data partition that holds
# the unit's identity, configuration, outbox and the hub's database. The unit runs the edge
# of the PETS camera on a replayed video and, to have its records acknowledged, a hub on the
# same machine (loopback DDS).
#
# The boots, each one QEMU run (the guest's reboot ends QEMU: -no-reboot; this script boots
# the disk again, as a power cycle would):
#   1. slot A, first boot: the bundle installed, the edge READY with its hub link; the health
#      check marks A good. The unit installs bundle v2 (signed by the site's update key) into B.
#   2. slot B on trial: the health check marks it good (update A -> B).
#   3. B again (the update survives a reboot). Refused, with nothing changed: a bundle signed
#      by another site's key and one truncated in transfer.
#   4. B installs v2 into A; the power is cut (QEMU killed) while RAUC writes the slot.
#   5. B boots (the old slot, untouched). It installs a release whose edge never becomes READY.
#   6. A on trial: the health check gives up after its timeout, marks A bad and reboots.
#   7. B boots by itself (rolled back).
# After every boot the outbox's first seq is the same (one outbox for the unit's life), its
# last seq grows, and the hub has stored every seq up to what it acknowledged.
# tests/device/update_probe.sh reports from inside the guest; this script checks its verdicts.
# Opt-in (labels device;slow): about 15 minutes, the first run also makes the base root.
#
#   run_update_test.sh BUILD_DIR WORK_DIR
set -euo pipefail
build="$(readlink -f "$1")"
work="$(mkdir -p "$2" && readlink -f "$2")"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
src="$(cd "$here/../.." && pwd)"
# shellcheck source=tests/device/guest-lib.sh
source "$here/guest-lib.sh"
[ "$(id -u)" = 0 ] || { echo "update test: needs root (debootstrap, chroot, file ownership in the images)"; exit 77; }
for tool in debootstrap chroot cpack rauc mksquashfs mke2fs sfdisk mkfs.vfat mcopy grub-mkstandalone grub-editenv openssl; do
  command -v "$tool" >/dev/null || guest_die "$tool is missing (LIVEMAP_WITH_DEVICE_TESTS=1 boards/common/install-deps.sh)"
done
ovmf_code=/usr/share/OVMF/OVMF_CODE_4M.fd ovmf_vars=/usr/share/OVMF/OVMF_VARS_4M.fd
[ -f "$ovmf_code" ] || guest_die "$ovmf_code is missing (ovmf)"
[ -d /usr/lib/grub/x86_64-efi ] || guest_die "GRUB for UEFI is missing (grub-efi-amd64-bin)"
cam=pets-view001
video=/usr/share/doc/opencv-doc/examples/data/vtest.avi
[ -f "$video" ] || guest_die "$video is missing (opencv-doc)"
board="$src/boards/x86-generic"
health_timeout=90
started_all=$SECONDS

guest_tools
guest_kernel "$work"
mirror="$(awk '/^URIs:/ { print $2; exit }' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)"
mirror="${mirror:-http://deb.debian.org/debian}"
rm -rf "$work/pkg-livemap" && mkdir -p "$work/pkg-livemap"
(cd "$build" && cpack -G DEB -B "$work/pkg-livemap" >"$work/cpack.log" 2>&1) || { cat "$work/cpack.log"; guest_die "cpack failed"; }
debs=("$work"/pkg-livemap/livemap-common_*.deb "$work"/pkg-livemap/livemap-edge_*.deb "$work"/pkg-livemap/livemap-hub_*.deb)
guest_amd64_base "$work/base-amd64" "$work" "$mirror" "rauc rauc-service dbus grub-common sqlite3 kmod e2fsprogs" "${debs[@]}"
echo "update test: kernel $GUEST_KVER"

# The site: its CA with the update key (on the provisioning machine, never on a unit), and
# another site's, whose signature every unit must refuse.
# LIVEMAP_UPDATE_TEST_REUSE=1 keeps the site, the images and the bundles of the last run
# (a developer's shortcut when only this script's boots changed).
reuse=""
[ "${LIVEMAP_UPDATE_TEST_REUSE:-}" = 1 ] && [ -f "$work/share/truncated.raucb" ] && [ -f "$work/images/rootfs-v1.ext4" ] && reuse=1
if [ -z "$reuse" ]; then
  rm -rf "$work/site" && mkdir -p "$work/site"
  "$build/bin/livemap-provision" ca init --dir "$work/site/ca" --site update-test >/dev/null
  "$build/bin/livemap-provision" ca init --dir "$work/site/other" --site elsewhere >/dev/null
fi

# Kernel modules the unit loads after boot (the bundle's loop device and dm-verity, squashfs,
# the boot partition's FAT, the test's 9p share), and the initramfs's (the virtio disk, ext4).
moddir="$work/modules"
rm -rf "$moddir" && mkdir -p "$moddir/lib/modules"
cp -a "$GUEST_MODDIR" "$moddir/lib/modules/" 2>/dev/null
depmod -b "$moddir" "$GUEST_KVER"
module_closure() { modprobe -a -d "$moddir" -S "$GUEST_KVER" --show-depends "$@" | awk '$1 == "insmod" { print $2 }' | awk '!seen[$0]++'; }
declare -gA GUEST_FOUND=()
GUEST_ORDER=()
for m in virtio_pci virtio_blk crc32c_generic ext4; do guest_add_module "$m"; done

if [ -z "$reuse" ]; then
# The slot's root file system: the golden image with livemap's three packages, RAUC and the
# A/B layout's mounts, the health check and the post-install handler enabled.
root="$work/root"
rm -rf "$root" && cp -a "$work/base-amd64" "$root"
mkdir -p "$root/tmp/debs" && cp "${debs[@]}" "$root/tmp/debs/"
guest_in_root "$root" /bin/sh -c 'DEBIAN_FRONTEND=noninteractive dpkg -i /tmp/debs/*.deb && systemctl enable livemap-firstboot.service livemap-update-health.service livemap-hub.service' \
  >"$work/install.log" 2>&1 || { cat "$work/install.log"; guest_die "installing the packages in the image failed"; }
rm -rf "$root/tmp/debs"
# What the data partition holds is mounted over these (fstab); the image's own copies go.
rm -rf "$root/etc/livemap" "$root/var/lib/livemap"
mkdir -p "$root/etc/livemap" "$root/var/lib/livemap" "$root/var/lib/livemap-update" "$root/data" "$root/boot/firmware"
cat >"$root/etc/fstab" <<'EOF'
# The A/B layout (boards/x86-generic/rauc/README.md): the root is the slot GRUB booted.
/dev/disk/by-partlabel/boot   /boot/firmware  vfat  umask=0077,flush   0 2
/dev/disk/by-partlabel/data   /data           ext4  defaults           0 2
/data/etc/livemap             /etc/livemap    none  bind,x-systemd.requires-mounts-for=/data 0 0
/data/var/lib/livemap         /var/lib/livemap none bind,x-systemd.requires-mounts-for=/data 0 0
/data/var/lib/livemap-update  /var/lib/livemap-update none bind,x-systemd.requires-mounts-for=/data 0 0
EOF
mkdir -p "$root/etc/rauc"
cp "$board/rauc/system.conf" "$root/etc/rauc/system.conf"
cp "$work/site/ca/update_ca.pem" "$root/etc/rauc/keyring.pem"
printf 'loop\ndm_mod\ndm_verity\nsquashfs\n' >"$root/etc/modules-load.d/livemap-rauc.conf"
echo "LIVEMAP_HEALTH_TIMEOUT_S=$health_timeout" >"$root/etc/default/livemap-update"
# The kernel, its modules (those the unit needs) and the initramfs, in the slot: an update
# brings its own.
mkdir -p "$root/lib/modules/$GUEST_KVER"
mapfile -t kos < <(module_closure loop dm_mod dm_verity squashfs vfat nls_cp437 nls_ascii nls_utf8 nls_iso8859_1 9p 9pnet_virtio virtio_blk ext4 crc32c_generic)
[ ${#kos[@]} -ge 10 ] || guest_die "modprobe found only ${#kos[@]} of the unit's modules in $moddir"
for ko in "${kos[@]}"; do
  rel="${ko#"$moddir"}"
  mkdir -p "$root$(dirname "$rel")" && cp "$ko" "$root$rel"
done
cp "$GUEST_MODDIR"/modules.{order,builtin}* "$root/lib/modules/$GUEST_KVER/" 2>/dev/null || true
depmod -b "$root" "$GUEST_KVER"
cp "$GUEST_KERNEL" "$root/boot/vmlinuz"
initramfs="$work/initramfs-ab"
rm -rf "$initramfs" && mkdir -p "$initramfs"/{bin,dev,proc,sys,newroot,lib/modules}
cp "$GUEST_BUSYBOX" "$initramfs/bin/busybox"
for b in sh mount insmod switch_root echo cat sleep; do ln -s busybox "$initramfs/bin/$b"; done
mknod -m 600 "$initramfs/dev/console" c 5 1
{
  echo '#!/bin/sh'
  echo 'mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev'
  guest_module_init "$initramfs"
  # root= from the kernel's command line (GRUB sets it to the slot it chose).
  echo 'root=""; for x in $(cat /proc/cmdline); do case "$x" in root=*) root="${x#root=}" ;; esac; done'
  echo 'for _ in 1 2 3 4 5 6 7 8 9 10; do [ -b "$root" ] && break; sleep 0.5; done'
  echo 'mount -t ext4 -o rw "$root" /newroot || echo "GUEST-NO-ROOT $root"'
  echo 'umount /proc /sys; mount --move /dev /newroot/dev 2>/dev/null || umount /dev'
  echo 'exec switch_root /newroot /lib/systemd/systemd'
} >"$initramfs/init"
chmod +x "$initramfs/init"
(cd "$initramfs" && find . | cpio -o -H newc --quiet) >"$root/boot/initrd.img"
# The test's probe (from the test's share, where this script puts it for each run) and the
# demo video (the edge replays it).
cat >"$root/etc/systemd/system/livemap-update-probe.service" <<'EOF'
[Unit]
Description=livemap update test probe
DefaultDependencies=no
Requires=sysinit.target
After=basic.target local-fs.target dbus.service
[Service]
Type=oneshot
ExecStartPre=/bin/mkdir -p /run/livemap-test
ExecStartPre=/bin/mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144 livemaptest /run/livemap-test
ExecStart=/bin/bash /run/livemap-test/update_probe.sh
StandardOutput=tty
StandardError=tty
TTYPath=/dev/ttyS0
TimeoutStartSec=infinity
[Install]
WantedBy=multi-user.target
EOF
ln -sf /etc/systemd/system/livemap-update-probe.service "$root/etc/systemd/system/multi-user.target.wants/livemap-update-probe.service"
mkdir -p "$root$(dirname "$video")" && cp "$video" "$root$video"
echo livemap-ab >"$root/etc/hostname"
od -An -N16 -tx1 /dev/urandom | tr -d ' \n' >"$root/etc/machine-id" && echo >>"$root/etc/machine-id"

# Three releases of that root: v1 (slot A as flashed), v2 (the update), and a release whose
# edge never becomes READY (its unit's process waits forever and sends no READY=1).
rootfs_image() {
  local out="$1" mb
  mb=$(( $(du -sm "$root" | cut -f1) * 12 / 10 + 256 ))
  rm -f "$out"
  mke2fs -q -t ext4 -L livemap-root -d "$root" "$out" "${mb}M"
}
images="$work/images"
rm -rf "$images" && mkdir -p "$images"
t0=$SECONDS
echo "livemap 1.0 (update test)" >"$root/etc/livemap-release"
rootfs_image "$images/rootfs-v1.ext4"
echo "livemap 2.0 (update test)" >"$root/etc/livemap-release"
rootfs_image "$images/rootfs-v2.ext4"
echo "livemap 2.1-broken (update test)" >"$root/etc/livemap-release"
mkdir -p "$root/etc/systemd/system/livemap-edge@.service.d"
printf '[Service]\nExecStart=\nExecStart=/bin/sleep infinity\n' >"$root/etc/systemd/system/livemap-edge@.service.d/broken-release.conf"
rootfs_image "$images/rootfs-broken.ext4"
echo "update test: root images in $((SECONDS - t0)) s ($(du -m --apparent-size "$images/rootfs-v1.ext4" | cut -f1) MB each)"

# The bundles, made as a site makes them (boards/common/update-bundle.sh), and the bad ones.
share="$work/share"
rm -rf "$share" && mkdir -p "$share"
t0=$SECONDS
"$src/boards/common/update-bundle.sh" --ca "$work/site/ca" --rootfs "$images/rootfs-v2.ext4" --version 2.0 -o "$share/v2.raucb" >"$work/bundle-v2.log" 2>&1 ||
  { cat "$work/bundle-v2.log"; guest_die "update-bundle.sh (v2) failed"; }
bundle_s=$((SECONDS - t0))
"$src/boards/common/update-bundle.sh" --ca "$work/site/ca" --rootfs "$images/rootfs-broken.ext4" --version 2.1 -o "$share/broken.raucb" >"$work/bundle-broken.log" 2>&1 ||
  { cat "$work/bundle-broken.log"; guest_die "update-bundle.sh (broken) failed"; }
# v2's content signed by another site's update key (RAUC checks the new signature against
# that site's CA, with the code-signing purpose).
printf '[system]\ncompatible=livemap-x86-generic\nbootloader=noop\n[keyring]\npath=%s\ncheck-purpose=codesign\n' "$work/site/other/update_ca.pem" >"$work/other-site.conf"
rauc --conf="$work/other-site.conf" resign --no-verify --cert "$work/site/other/update.pem" --key "$work/site/other/update.key" \
  --keyring "$work/site/other/update_ca.pem" "$share/v2.raucb" "$share/other-site.raucb" >"$work/resign.log" 2>&1 ||
  { cat "$work/resign.log"; guest_die "rauc resign failed"; }
head -c $(( $(stat -c %s "$share/v2.raucb") * 3 / 5 )) "$share/v2.raucb" >"$share/truncated.raucb"
echo "update test: bundle v2 made in ${bundle_s} s, $(( $(stat -c %s "$share/v2.raucb") / 1048576 )) MB"
else
  echo "update test: reusing the images and bundles in $work"
  bundle_s=0
  share="$work/share" images="$work/images"
fi

# The data partition: the site's hub configuration (the unit runs its own hub here), empty
# state directories. Provisioning fills /etc/livemap on the first boot.
data="$work/data"
rm -rf "$data" && mkdir -p "$data/etc/livemap" "$data/var/lib/livemap" "$data/var/lib/livemap-update"
cp -r "$src/config/sites" "$src/config/dds" "$data/etc/livemap/"
# DDS Security between the unit's edge and the hub, with identities from the site's CA: the
# camera's comes in its provisioning bundle, the hub's is put here (readable by its user).
sed 's|^  config: dds/loopback.xml$|  config: dds/loopback.xml\n  security_dir: /etc/livemap/security/hub|' "$src/config/hub.yaml" >"$data/etc/livemap/hub.yaml"
grep -q 'security_dir: /etc/livemap/security/hub' "$data/etc/livemap/hub.yaml" || guest_die "config/hub.yaml has no dds.config line to add the hub's security_dir to"
mkdir -p "$data/etc/livemap/security"
rm -rf "$work/site/id-cam"
"$build/bin/livemap-provision" identity --ca "$work/site/ca" --hub hub-demo -o "$data/etc/livemap/security/hub" >/dev/null
"$build/bin/livemap-provision" identity --ca "$work/site/ca" --camera "$cam" -o "$work/site/id-cam" >/dev/null
livemap_ids="$(awk -F: '$1 == "livemap" { print $3 ":" $4 }' "$work/root/etc/passwd")"
[ -n "$livemap_ids" ] || guest_die "the image has no livemap user"
chown -R "$livemap_ids" "$data/etc/livemap/security/hub"
# The boot partition: GRUB with the A/B chooser, its environment (A good and primary), the bundle.
esp="$work/esp"
rm -rf "$esp" && mkdir -p "$esp/EFI/BOOT"
grub-mkstandalone -O x86_64-efi -o "$esp/EFI/BOOT/BOOTX64.EFI" --modules="part_gpt fat ext2 loadenv test echo linux normal regexp" \
  "boot/grub/grub.cfg=$board/rauc/grub.cfg" >"$work/grub.log" 2>&1 || { cat "$work/grub.log"; guest_die "grub-mkstandalone failed"; }
grub-editenv "$esp/grubenv" create
grub-editenv "$esp/grubenv" set ORDER="A B" A_OK=1 A_TRY=0 B_OK=0 B_TRY=0
rm -rf "$work/bundle"
"$build/bin/livemap-provision" bundle --board "$board/profile.yaml" --camera "$src/config/cameras/$cam.yaml" --set board=x86-generic \
  --set measure.window_s=5 --hub 127.0.0.1 --interface lo --identity "$work/site/id-cam" -o "$work/bundle" --target "$esp" >"$work/provision.log" 2>&1 ||
  { cat "$work/provision.log"; guest_die "livemap-provision bundle failed"; }

# The disk: GPT, the partitions named as system.conf and fstab find them.
disk="$work/disk.img"
esp_mb=64 slot_mb=2560 data_mb=3072
rm -f "$disk" && truncate -s $(( (1 + esp_mb + 2 * slot_mb + data_mb + 1) * 1048576 )) "$disk"
sfdisk -q "$disk" <<EOF
label: gpt
start=1MiB, size=${esp_mb}MiB, type=uefi, name=boot
size=${slot_mb}MiB, type=linux, name=rootfs-a
size=${slot_mb}MiB, type=linux, name=rootfs-b
size=${data_mb}MiB, type=linux, name=data
EOF
part_start() { sfdisk -J "$disk" | python3 -c "import json,sys; p=json.load(sys.stdin)['partitiontable']['partitions'][$1-1]; print(p['start'])"; }
rm -f "$work/esp.img"
mkfs.vfat -C -n LIVEMAPBOOT "$work/esp.img" $((esp_mb * 1024)) >/dev/null
mcopy -s -i "$work/esp.img" "$esp"/* ::/
dd if="$work/esp.img" of="$disk" bs=512 seek="$(part_start 1)" conv=notrunc,sparse status=none
dd if="$images/rootfs-v1.ext4" of="$disk" bs=4M oflag=seek_bytes seek=$(( $(part_start 2) * 512 )) conv=notrunc,sparse status=none
mke2fs -q -t ext4 -L livemap-data -E offset=$(( $(part_start 4) * 512 )) -d "$data" "$disk" "${data_mb}M"
cp "$ovmf_vars" "$work/ovmf-vars.fd"

cp "$here/update_probe.sh" "$share/update_probe.sh"
rm -f "$share/step"

# boot STEP LOG [cut]: one power-on to power-off of the unit; STEP is the probe's.
boot() {
  local step="$1" log="$2" mode="${3:-}" pid t0
  echo "$step" >"$share/step"
  t0=$SECONDS
  timeout "${GUEST_TIMEOUT:-1200}" qemu-system-x86_64 -accel tcg -m 2048 -smp 2 -nographic -no-reboot -nic none \
    -drive if=pflash,format=raw,readonly=on,file="$ovmf_code" -drive if=pflash,format=raw,file="$work/ovmf-vars.fd" \
    -drive file="$disk",format=raw,if=virtio \
    -virtfs local,path="$share",mount_tag=livemaptest,security_model=none,readonly=on >"$log" 2>&1 &
  pid=$!
  if [ "$mode" = cut ]; then
    # The power goes while RAUC writes the slot: a few seconds after the copy has begun.
    local waited=0
    until grep -aq 'UPDATE-PROBE-INSTALLING' "$log" && grep -aqi 'copying\|updating slot\|installing .*rootfs' "$log"; do
      sleep 1; waited=$((waited + 1))
      [ $waited -lt 1200 ] && kill -0 $pid 2>/dev/null || break
    done
    sleep 8
    if grep -aq 'UPDATE-PROBE {' "$log"; then echo "update test: the install finished before the power cut"; fi
    CUT_AT=$((SECONDS - t0))
    # QEMU is timeout's child: SIGKILL to it (timeout then exits too).
    pkill -KILL -P $pid 2>/dev/null || true
  fi
  wait $pid 2>/dev/null || true
  BOOT_SECONDS=$((SECONDS - t0))
}
probe() { guest_result "$1" UPDATE-PROBE; }

declare -a results=()
run_boot() {
  local n="$1" step="$2" mode="${3:-}" log="$work/console-$1.log"
  boot "$step" "$log" "$mode"
  echo "update test: boot $n ($step) ran $BOOT_SECONDS s"
  grep -a 'livemap boot: slot\|livemap-update-health:\|livemap-rauc-post-install:\|update probe:' "$log" | tr -d '\r' | sed 's/^/    /' | cut -c1-300
}
run_boot 1 "install v2.raucb"; results[1]="$(probe "$work/console-1.log")"; boot1_s=$BOOT_SECONDS
run_boot 2 "report"; results[2]="$(probe "$work/console-2.log")"; boot2_s=$BOOT_SECONDS
run_boot 3 "refuse other-site.raucb truncated.raucb"; results[3]="$(probe "$work/console-3.log")"
run_boot 4 "cut v2.raucb" cut; cut_at=$CUT_AT
# The cut came while RAUC copied the image: it had begun and not finished.
grep -aq 'Copying image to rootfs' "$work/console-4.log" || guest_die "boot 4: the power was cut before RAUC wrote the slot"
if grep -aq 'Copying image to rootfs.* done' "$work/console-4.log"; then guest_die "boot 4: the power was cut after RAUC wrote the slot"; fi
run_boot 5 "install broken.raucb"; results[5]="$(probe "$work/console-5.log")"
run_boot 6 "report"; boot6_s=$BOOT_SECONDS
run_boot 7 "report"; results[7]="$(probe "$work/console-7.log")"; boot7_s=$BOOT_SECONDS
grep -a 'livemap-update-health:' "$work/console-6.log" | tr -d '\r' >"$work/health-6.txt" || true

python3 - "$work" "$cut_at" "$boot1_s" "$boot2_s" "$boot6_s" "$boot7_s" "$((SECONDS - started_all))" "$bundle_s" \
  "${results[1]}" "${results[2]}" "${results[3]}" "${results[5]}" "${results[7]}" <<'PY'
import json, sys
work, cut_at, boot1_s, boot2_s, boot6_s, boot7_s, total_s, bundle_s = sys.argv[1], *map(int, sys.argv[2:9])
r = {n: json.loads(a) for n, a in zip((1, 2, 3, 5, 7), sys.argv[9:])}
health6 = open(f"{work}/health-6.txt").read()
problems = []
def want(ok, what):
    if not ok: problems.append(what)
def slot_state(res, name):
    for s in (res["rauc"] or {}).get("slots", []):
        for k, v in s.items():
            if v.get("bootname") == name: return v
    return {}
def bundle_version(res, name):
    return ((slot_state(res, name).get("slot_status") or {}).get("bundle") or {}).get("version")
# 1. First boot on A: provisioned, healthy, v2 installed into B.
want(r[1]["slot"] == "A" and "1.0" in r[1]["release"], f"boot 1: slot {r[1]['slot']} {r[1]['release']}")
want(r[1]["health_state"] == "active", f"boot 1: health {r[1]['health_state']}: {r[1]['health_log']}")
want(r[1]["action_rc"] == 0, f"boot 1: rauc install v2 failed: {r[1]['action_out']}")
want(bundle_version(r[1], "B") == "2.0", f"boot 1: slot B holds {bundle_version(r[1], 'B')}")
want("ORDER=B A" in r[1]["grubenv"], f"boot 1: B is not primary: {r[1]['grubenv']}")
# 2. B on trial, marked good.
want(r[2]["slot"] == "B" and "2.0" in r[2]["release"], f"boot 2: slot {r[2]['slot']} {r[2]['release']}")
want(r[2]["health_state"] == "active" and "slot B good" in r[2]["health_log"], f"boot 2: {r[2]['health_log']}")
want("on trial: yes" in r[2]["health_log"], f"boot 2 was not a trial: {r[2]['health_log']}")
# 3. The update survives a reboot; bad bundles refused, nothing changed.
want(r[3]["slot"] == "B" and "2.0" in r[3]["release"], f"boot 3: slot {r[3]['slot']} {r[3]['release']}")
want(r[3]["action_rc"] == 0, f"boot 3: a bad bundle was installed: {r[3]['action_out']}")
want("other-site.raucb: rc=1" in r[3]["action_out"] and "truncated.raucb: rc=1" in r[3]["action_out"], f"boot 3: {r[3]['action_out']}")
want("ORDER=B A" in r[3]["grubenv"], f"boot 3: grubenv changed: {r[3]['grubenv']}")
want(bundle_version(r[3], "A") == bundle_version(r[2], "A"), "boot 3: slot A's status changed")
# 4-5. The power cut during the install into A leaves B booting.
want(r[5]["slot"] == "B" and "2.0" in r[5]["release"], f"boot 5 (after the power cut): slot {r[5]['slot']} {r[5]['release']}")
want(r[5]["health_state"] == "active", f"boot 5: {r[5]['health_log']}")
want("A_OK=0" in r[5]["grubenv_before"] and "ORDER=B A" in r[5]["grubenv_before"], f"boot 5: the half-written slot A may boot: {r[5]['grubenv_before']}")
want("ORDER=A B" in r[5]["grubenv"] and "A_OK=1" in r[5]["grubenv"], f"boot 5: the broken release is not primary: {r[5]['grubenv']}")
want(r[5]["action_rc"] == 0, f"boot 5: installing the broken release failed: {r[5]['action_out']}")
# 6. A on trial never healthy: marked bad, reboot.
want("slot A marked bad" in health6, f"boot 6: {health6!r}")
# 7. Back on B by itself.
want(r[7]["slot"] == "B" and "2.0" in r[7]["release"], f"boot 7: slot {r[7]['slot']} {r[7]['release']}")
want(r[7]["health_state"] == "active", f"boot 7: {r[7]['health_log']}")
want(slot_state(r[7], "A").get("boot_status") == "bad", f"boot 7: slot A is {slot_state(r[7], 'A').get('boot_status')}")
# The unit's own data through every update.
for n in (2, 3, 5, 7):
    want(r[n]["outbox_first_seq"] == r[1]["outbox_first_seq"] and r[1]["outbox_first_seq"] > 0, f"boot {n}: the outbox started again")
    want(r[n]["camera_config"] == r[1]["camera_config"] and r[n]["camera_config"], f"boot {n}: the camera's config changed")
    want(r[n]["machine_id"] == r[1]["machine_id"], f"boot {n}: the machine id changed")
prev = 0
for n in (1, 2, 3, 5, 7):
    x = r[n]
    want(x["outbox_last_seq"] > prev, f"boot {n}: the outbox's last seq {x['outbox_last_seq']} did not grow past {prev}")
    prev = x["outbox_last_seq"]
    want(x["hub_acked_seq"] >= x["outbox_last_seq"], f"boot {n}: the hub acknowledged {x['hub_acked_seq']} of {x['outbox_last_seq']}")
    expect = x["hub_acked_seq"] - x["outbox_first_seq"] + 1 - x["hub_lost_at_edge"]
    want(x["hub_stored_seqs"] == expect, f"boot {n}: the hub stores {x['hub_stored_seqs']} seqs of {expect}")
    want(x["hub_lost_at_edge"] == 0, f"boot {n}: {x['hub_lost_at_edge']} lost at the edge")
summary = {
    "boot_to_ready_s": r[1]["edge_ready_s"], "boot_to_good_s": r[1]["health_done_s"],
    "update_install_s": r[1]["action_s"], "update_boot_to_good_s": r[2]["health_done_s"],
    "update_total_s": round(r[1]["action_s"] + r[2]["health_done_s"], 1),
    "power_cut_after_s": cut_at, "rollback_boot_s": boot6_s, "rollback_to_good_s": r[7]["health_done_s"],
    "rollback_total_s": boot6_s + r[7]["health_done_s"], "health_timeout_s": 90,
    "records": r[7]["hub_acked_seq"] - r[1]["outbox_first_seq"] + 1, "bundle_make_s": bundle_s, "test_s": total_s,
}
print("update test: " + json.dumps(summary))
if problems:
    print("update test FAILED:\n  " + "\n  ".join(problems))
    sys.exit(1)
print("update test: passed")
PY
