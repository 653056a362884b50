#!/usr/bin/env bash
# Builds livemap for arm64 (Raspberry Pi 4/5, Jetson Orin Nano) and its three Debian packages into
# build-arm64/ (or BUILD_DIR), on an amd64 Debian 12 machine, as root:
#
#   bash boards/common/build-arm64.sh          cross toolchain and sysroot, build, the three .debs
#   bash boards/common/build-arm64.sh --test   the same, then the unit tests under qemu-aarch64
#
# Debian's cross compiler builds against a sysroot unpacked from Debian's arm64 packages
# (boards/common/arm64-sysroot.sh); the build machine's dpkg stays amd64 only. The packages'
# Depends come from the sysroot's shlibs (boards/common/arm64-depends.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${BUILD_DIR:-$root/build-arm64}"
run_tests=0
case "${1:-}" in
  "") ;;
  --test) run_tests=1 ;;
  *) echo "usage: $0 [--test]" >&2; exit 2 ;;
esac

LIVEMAP_WITH_CROSS=1 bash "$root/boards/common/install-deps.sh"
bash "$root/boards/common/arm64-sysroot.sh" "$out"
cmake -S "$root" -B "$out" -G Ninja -DCMAKE_TOOLCHAIN_FILE="$root/common/cmake/aarch64-linux-gnu.cmake" \
      -DLIVEMAP_SYSROOT="$out/sysroot" >/dev/null
cmake --build "$out" --parallel "$(nproc)"

rm -f "$out"/livemap-*_arm64.deb
(cd "$out" && cpack -G DEB >/dev/null)
mapfile -t debs < <(ls "$out"/livemap-{common,edge,hub}_*_arm64.deb)
[[ ${#debs[@]} -eq 3 ]] || { echo "livemap: cpack did not build the three arm64 packages" >&2; exit 1; }
bash "$root/boards/common/arm64-depends.sh" "$out/sysroot" "${debs[@]}"
for deb in "${debs[@]}"; do
  arch="$(dpkg-deb -f "$deb" Architecture)"
  [[ "$arch" == arm64 ]] || { echo "livemap: $deb is for $arch" >&2; exit 1; }
done
file "$out"/bin/livemap-{edge,hub,config,calib,provision}

if [[ $run_tests == 1 ]]; then
  export CYCLONEDDS_URI="file://$root/config/dds/loopback.xml"
  cd "$out"
  ctest --output-on-failure --parallel "$(nproc)" -L arm64
fi
printf '%s\n' "${debs[@]}"
