#!/usr/bin/env bash
# Installs the Debian 12 packages livemap needs (boards/common/debian-packages.txt) that are
# not installed yet. Run as root; does nothing when everything is present.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
list="$here/debian-packages.txt"

mapfile -t wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$list" | grep -v '^$')
# npm builds the map page; Debian ships it apart from nodejs, while other nodejs builds
# (NodeSource's) include it: ask for Debian's only when no npm is there.
command -v npm >/dev/null 2>&1 || wanted+=(npm)
# The opt-in browser test (ctest -L browser) needs Chromium.
if [[ "${LIVEMAP_WITH_BROWSER:-0}" == 1 ]]; then
  mapfile -t -O "${#wanted[@]}" wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$here/debian-packages-browser.txt" | grep -v '^$')
fi
# The opt-in device tests (ctest -L device) need QEMU and busybox.
if [[ "${LIVEMAP_WITH_DEVICE_TESTS:-0}" == 1 ]]; then
  mapfile -t -O "${#wanted[@]}" wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$here/debian-packages-device.txt" | grep -v '^$')
fi
# The arm64 cross build (boards/common/build-arm64.sh) needs the cross toolchain and QEMU.
if [[ "${LIVEMAP_WITH_CROSS:-0}" == 1 ]]; then
  mapfile -t -O "${#wanted[@]}" wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$here/debian-packages-cross.txt" | grep -v '^$')
fi
missing=()
for pkg in "${wanted[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$pkg")
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "livemap: all ${#wanted[@]} Debian packages are installed"
  exit 0
fi
if [[ $(id -u) -ne 0 ]]; then
  echo "livemap: missing packages (run as root to install them): ${missing[*]}" >&2
  exit 1
fi
echo "livemap: installing ${#missing[@]} missing packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
