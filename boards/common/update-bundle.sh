#!/usr/bin/env bash
# Makes a signed RAUC update bundle of a livemap root file system image, on the provisioning
# machine (where the site's CA and its update key live; never on a unit).
#
#   update-bundle.sh --ca CA --rootfs ROOTFS.ext4 --version VERSION [--compatible NAME] -o OUT.raucb
#
# CA is the directory of `livemap-provision ca init` (or `ca update-key` for an older CA): the
# bundle is signed with update.pem/update.key and checked against update_ca.pem before this
# returns. The bundle is RAUC's verity format (the payload is checked block by block by
# dm-verity as it is installed; its size and root hash are signed), with one image for the
# "rootfs" slot class. NAME must equal the compatible= of the units' /etc/rauc/system.conf
# (default livemap-x86-generic; boards/<board>/rauc/system.conf gives each board's).
set -euo pipefail
ca="" rootfs="" version="" compatible=livemap-x86-generic out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --ca) ca="$2"; shift 2 ;;
    --rootfs) rootfs="$2"; shift 2 ;;
    --version) version="$2"; shift 2 ;;
    --compatible) compatible="$2"; shift 2 ;;
    -o) out="$2"; shift 2 ;;
    *) echo "update-bundle: unknown argument $1" >&2; exit 2 ;;
  esac
done
die() { echo "update-bundle: $*" >&2; exit 1; }
[ -n "$ca" ] && [ -n "$rootfs" ] && [ -n "$version" ] && [ -n "$out" ] || die "usage: update-bundle.sh --ca CA --rootfs ROOTFS.ext4 --version VERSION [--compatible NAME] -o OUT.raucb"
command -v rauc >/dev/null || die "rauc is missing (apt-get install rauc squashfs-tools)"
command -v mksquashfs >/dev/null || die "mksquashfs is missing (apt-get install squashfs-tools)"
for f in update.pem update.key update_ca.pem; do
  [ -f "$ca/$f" ] || die "$ca/$f is missing: the CA has no update key (livemap-provision ca update-key --dir $ca)"
done
[ -f "$rootfs" ] || die "no root file system image $rootfs"
[ "$(blkid -o value -s TYPE "$rootfs" 2>/dev/null || true)" = ext4 ] || die "$rootfs is not an ext4 image"
[ ! -e "$out" ] || die "$out exists"
case "$version" in *[!A-Za-z0-9.+~_-]*|"") die "version \"$version\": letters, digits and . + ~ _ - only" ;; esac

content="$(mktemp -d "${TMPDIR:-/tmp}/livemap-bundle.XXXXXX")"
trap 'rm -rf "$content" "$content.conf"' EXIT
# A hard link where the file system allows, so a large image is not copied.
ln "$rootfs" "$content/rootfs.ext4" 2>/dev/null || cp "$rootfs" "$content/rootfs.ext4"
cat >"$content/manifest.raucm" <<MANIFEST
[update]
compatible=$compatible
version=$version
description=livemap root file system $version
build=$(date -u +%Y%m%dT%H%M%SZ)

[bundle]
format=verity

[image.rootfs]
filename=rootfs.ext4
MANIFEST
# Checked after signing as a unit checks it: the update CA as keyring, the code-signing purpose.
printf '[system]\ncompatible=%s\nbootloader=noop\n[keyring]\npath=%s\ncheck-purpose=codesign\n' "$compatible" "$(readlink -f "$ca/update_ca.pem")" >"$content.conf"
rauc --conf="$content.conf" bundle --cert "$ca/update.pem" --key "$ca/update.key" "$content" "$out" >"$content.log" 2>&1 ||
  { cat "$content.log" >&2; rm -f "$content.log" "$out"; die "rauc bundle failed"; }
rm -f "$content.log"
echo "update-bundle: $out ($(stat -c %s "$out") bytes), version $version for $compatible, signed by $(openssl x509 -noout -subject -in "$ca/update.pem" | sed 's/^subject=//')"
