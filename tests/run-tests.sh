#!/usr/bin/env bash
# The test command: installs what is missing, builds, and runs the whole default suite.
#   bash tests/run-tests.sh                 default suite (unit + integration)
#   bash tests/run-tests.sh -L slow         only the opt-in slow tests (any ctest arguments pass through)
#   LIVEMAP_SANITIZE=asan bash tests/run-tests.sh    the same under ASan/UBSan (or tsan)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/boards/common/install-deps.sh"
build="$(bash "$root/boards/common/build.sh" | tail -n 1)"

# Every test keeps Cyclone DDS on loopback (the tests set it too).
export CYCLONEDDS_URI="file://$root/config/dds/loopback.xml"
if [[ ! -d "$root/../shared/data" ]]; then
  echo "livemap: ../shared/data is not beside the checkout; tests that read real data will fail" >&2
fi
cd "$build"
if [[ $# -gt 0 ]]; then
  exec ctest --output-on-failure --parallel 2 "$@"
fi
exec ctest --output-on-failure --parallel 2 --label-exclude 'slow|device'
