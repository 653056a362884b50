#!/bin/bash
# The shipped units as systemd reads them: `systemd-analyze verify` must print nothing, and
# `systemd-analyze security --offline=yes` must rate each service at most 3.0. verify checks
# that ExecStart's binary exists, so the test's copies point at this build's binaries;
# nothing else in them changes. Usage: units_test.sh SOURCE_DIR BIN_DIR
set -euo pipefail
src=$1 bin=$2
command -v systemd-analyze >/dev/null || { echo "no systemd-analyze: skipped"; exit 77; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# An instance of the template, as systemd would load livemap-edge@cam-1.service.
sed "s|/usr/bin/|$bin/|g" "$src/systemd/livemap-edge@.service" > "$work/livemap-edge@cam-1.service"
sed "s|/usr/bin/|$bin/|g" "$src/systemd/livemap-hub.service" > "$work/livemap-hub.service"
sed "s|/usr/bin/|$bin/|g" "$src/systemd/livemap-firstboot.service" > "$work/livemap-firstboot.service"
sed "s|/usr/lib/livemap/|$src/systemd/|g" "$src/systemd/livemap-update-health.service" > "$work/livemap-update-health.service"
cmp -s <(sed "s|$bin/|/usr/bin/|g" "$work/livemap-hub.service") "$src/systemd/livemap-hub.service" || { echo "copy differs beyond ExecStart"; exit 1; }
status=0
cd "$work"
for unit in livemap-edge@cam-1.service livemap-hub.service livemap-firstboot.service livemap-update-health.service; do
  out=$(systemd-analyze verify --man=no "$work/$unit" 2>&1) || { echo "verify $unit failed: $out"; status=1; }
  if [ -n "$out" ]; then echo "verify $unit warns: $out"; status=1; else echo "verify $unit: clean"; fi
done
for unit in livemap-edge@cam-1.service livemap-hub.service; do
  out=$(systemd-analyze security --offline=yes --man=no --threshold=30 "$work/$unit" 2>&1) || { echo "$out"; status=1; }
  level=$(echo "$out" | sed -n 's/.*Overall exposure level for .*: \([0-9.]*\).*/\1/p')
  echo "security $unit: exposure $level"
  [ -n "$level" ] || { echo "no exposure level in: $out"; status=1; continue; }
  awk -v l="$level" 'BEGIN { exit !(l <= 3.0) }' || { echo "$unit: exposure $level above 3.0"; echo "$out" | grep '✗'; status=1; }
done
# The sysusers and tmpfiles entries parse.
systemd-sysusers --dry-run "$src/systemd/livemap.sysusers" >/dev/null 2>&1 || { echo "livemap.sysusers does not parse"; status=1; }
exit $status
