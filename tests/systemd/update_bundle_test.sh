#!/bin/bash
# Signed update bundles as the provisioning machine makes them and RAUC checks them: the
# site CA's update key (livemap-provision ca init, or ca update-key for an older CA) signs a
# bundle of a root file system image (boards/common/update-bundle.sh); RAUC accepts it with
# the update CA as keyring and refuses it with another site's keyring, truncated, or signed
# by a unit's DDS identity (issued by the same site, but not for code signing).
# Usage: update_bundle_test.sh SOURCE_DIR BIN_DIR
set -euo pipefail
src=$1 bin=$2
for tool in rauc mksquashfs mke2fs openssl; do command -v "$tool" >/dev/null || { echo "no $tool: skipped"; exit 77; }; done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
cd "$work"
"$bin/livemap-provision" ca init --dir ca --site test >/dev/null
"$bin/livemap-provision" ca init --dir other --site other >/dev/null
for f in update_ca.pem update_ca.key update.pem update.key; do [ -f "ca/$f" ] || fail "ca init wrote no $f"; done
[ "$(stat -c %a ca/update.key)" = 600 ] || fail "update.key is not 0600"
openssl x509 -in ca/update.pem -noout -ext extendedKeyUsage | grep -q "Code Signing" || fail "update.pem is not for code signing"
openssl verify -CAfile ca/update_ca.pem ca/update.pem >/dev/null || fail "update.pem is not issued by update_ca.pem"
if openssl verify -CAfile ca/identity_ca.pem ca/update.pem >/dev/null 2>&1; then fail "the identity CA verifies the update key"; fi
# An older CA gains its update key once; a second time is refused.
rm ca/update_ca.pem ca/update_ca.key ca/update.pem ca/update.key
"$bin/livemap-provision" ca update-key --dir ca >/dev/null || fail "ca update-key"
if out=$("$bin/livemap-provision" ca update-key --dir ca 2>&1); then fail "ca update-key replaced the update key"; fi
echo "$out" | grep -q "refusing to replace" || fail "ca update-key: $out"

mkdir -p rootdir/etc && echo "livemap test root" >rootdir/etc/livemap-release
# Incompressible content: a verity bundle's payload must be larger than one block.
head -c 262144 /dev/urandom >rootdir/etc/blob
mke2fs -q -t ext4 -d rootdir rootfs.ext4 16M
bundle="$src/boards/common/update-bundle.sh"
"$bundle" --ca ca --rootfs rootfs.ext4 --version 1.2.3 -o good.raucb >bundle.log 2>&1 || { cat bundle.log; fail "update-bundle.sh"; }
# RAUC as a unit runs it: its system.conf names the keyring and asks for the code-signing purpose.
info() {
  printf '[system]\ncompatible=livemap-x86-generic\nbootloader=noop\n[keyring]\npath=%s\ncheck-purpose=codesign\n' "$work/$1" >"$work/system.conf"
  rauc --conf="$work/system.conf" info --output-format=shell "$2" 2>&1
}
out=$(info ca/update_ca.pem good.raucb) || fail "rauc refuses a good bundle: $out"
echo "$out" | grep -q "RAUC_MF_VERSION='1.2.3'" || fail "version: $out"
echo "$out" | grep -q "RAUC_MF_COMPATIBLE='livemap-x86-generic'" || fail "compatible: $out"
echo "$out" | grep -q "RAUC_IMAGE_CLASS_0='rootfs'" || fail "image class: $out"
echo "$out" | grep -q "Verified inline signature by 'O = livemap test, CN = livemap update signing'" || fail "signer: $out"
out=$(rauc --conf="$work/system.conf" info good.raucb 2>&1)
echo "$out" | grep -q "Bundle Format:.*verity" || fail "not a verity bundle: $out"
refused() {
  local what="$1" keyring="$2" file="$3" expect="$4" out
  if out=$(info "$keyring" "$file"); then fail "$what was accepted"; fi
  echo "$out" | grep -qi "$expect" || fail "$what: refused, but not for '$expect': $out"
  echo "refused as it should be: $what: $(echo "$out" | grep -i "$expect" | tail -n 1)"
}
refused "another site's keyring" other/update_ca.pem good.raucb "signature verification failed"
head -c $(( $(stat -c %s good.raucb) / 2 )) good.raucb >truncated.raucb
refused "a truncated bundle" ca/update_ca.pem truncated.raucb "size\|signature"
# A unit's identity is issued by the same site but must not sign updates, even where a
# keyring holds the identity CA too: its certificate is not for code signing.
"$bin/livemap-provision" identity --ca ca --camera cam-1 -o id >/dev/null
mkdir content && ln rootfs.ext4 content/rootfs.ext4
printf '[update]\ncompatible=livemap-x86-generic\nversion=9\n[bundle]\nformat=verity\n[image.rootfs]\nfilename=rootfs.ext4\n' >content/manifest.raucm
rauc bundle --cert id/cert.pem --key id/key.pem content unit-signed.raucb >/dev/null 2>&1 || fail "rauc bundle with a unit identity"
refused "a bundle signed by a unit's identity" ca/update_ca.pem unit-signed.raucb "signature verification failed"
cat ca/identity_ca.pem ca/update_ca.pem >both.pem
refused "a bundle signed by a unit's identity, the identity CA in the keyring" both.pem unit-signed.raucb "purpose"
out=$(info both.pem good.raucb) || fail "the good bundle against both CAs: $out"
echo "PASS"
