#!/usr/bin/env bash
# Configures and builds livemap into BUILD_DIR (default: build/ in the source tree).
#   LIVEMAP_SANITIZE=asan|tsan   build with sanitizers (into build-asan/ or build-tsan/)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
sanitize="${LIVEMAP_SANITIZE:-}"
flags=()
case "$sanitize" in
  "") build="${BUILD_DIR:-$root/build}" ;;
  asan) build="${BUILD_DIR:-$root/build-asan}"; flags+=(-DLIVEMAP_ASAN=ON -DCMAKE_BUILD_TYPE=Debug) ;;
  tsan) build="${BUILD_DIR:-$root/build-tsan}"; flags+=(-DLIVEMAP_TSAN=ON -DCMAKE_BUILD_TYPE=Debug) ;;
  *) echo "LIVEMAP_SANITIZE must be asan or tsan, not '$sanitize'" >&2; exit 2 ;;
esac
cmake -S "$root" -B "$build" -G Ninja "${flags[@]}" >/dev/null
cmake --build "$build" --parallel "$(nproc)"
echo "$build"
