#!/bin/bash
# The update health check's decisions (systemd/livemap-update-health), with rauc and systemctl
# replaced by fakes that report a unit's state and record what the check asks of them: a slot
# on trial (not the last good one) is marked good only when every edge is READY with its hub
# link up and the hub is active, and otherwise marked bad with a reboot; a slot that was good
# before is marked good whatever the checks say, and never rebooted.
# Usage: update_health_test.sh SOURCE_DIR
set -euo pipefail
src=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
mkdir -p "$work/bin" "$work/state"
cat >"$work/bin/rauc" <<'FAKE'
#!/bin/sh
echo "rauc $*" >>"$FAKE_DIR/calls"
case "$1 $2" in
  "status --output-format=shell") echo "RAUC_SYSTEM_BOOTED_BOOTNAME='$FAKE_BOOTED'" ;;
esac
FAKE
cat >"$work/bin/systemctl" <<'FAKE'
#!/bin/sh
echo "systemctl $*" >>"$FAKE_DIR/calls"
case "$1" in
  list-units) for u in $FAKE_EDGES; do echo "$u loaded active running livemap edge"; done ;;
  is-enabled) [ "$FAKE_HUB" = none ] && { echo disabled; exit 1; }; echo enabled ;;
  show)
    prop="$3"; unit="$5"
    case "$prop:$unit" in
      ActiveState:livemap-hub.service) echo "$FAKE_HUB" ;;
      ActiveState:*) echo "$FAKE_EDGE_STATE" ;;
      StatusText:*) echo "$FAKE_EDGE_STATUS" ;;
    esac ;;
esac
FAKE
chmod +x "$work/bin/rauc" "$work/bin/systemctl"
export FAKE_DIR="$work" PATH="$work/bin:$PATH" LIVEMAP_UPDATE_STATE="$work/state" LIVEMAP_HEALTH_TIMEOUT_S=3
# check NAME BOOTED LAST_GOOD EDGE_STATE EDGE_STATUS HUB -> prints the rauc/reboot calls made
check() {
  local name="$1" rc=0
  export FAKE_BOOTED="$2" FAKE_EDGES="livemap-edge@cam-1.service" FAKE_EDGE_STATE="$4" FAKE_EDGE_STATUS="$5" FAKE_HUB="$6"
  if [ -n "$3" ]; then echo "$3" >"$work/state/last-good"; else rm -f "$work/state/last-good"; fi
  : >"$work/calls"
  bash "$src/systemd/livemap-update-health" >"$work/out" 2>&1 || rc=$?
  CALLS="$(grep -E '^rauc status mark|^systemctl .*reboot' "$work/calls" | tr '\n' ';')"
  LAST="$(cat "$work/state/last-good" 2>/dev/null || true)"
  RC=$rc
  echo "$name: rc $rc, calls: $CALLS last-good: $LAST; $(tail -n 1 "$work/out")"
}
up="capturing camera cam-1 from file:///v.avi; hub link up"
down="capturing camera cam-1 from file:///v.avi; hub link down"
check "first boot, healthy" A "" active "$up" active
[ "$CALLS" = "rauc status mark-good booted;" ] && [ "$LAST" = A ] && [ $RC = 0 ] || fail "first boot"
check "new slot, healthy" B A active "$up" active
[ "$CALLS" = "rauc status mark-good booted;" ] && [ "$LAST" = B ] && [ $RC = 0 ] || fail "a healthy new slot is not marked good"
check "new slot, edge never READY" B A activating "" active
[ "$CALLS" = "rauc status mark-bad booted;systemctl --no-block reboot;" ] && [ "$LAST" = A ] || fail "a new slot whose edge is never READY is not rolled back"
grep -q "never READY" "$work/out" || fail "the reason is not given: $(cat "$work/out")"
check "new slot, no hub link" B A active "$down" active
[ "$CALLS" = "rauc status mark-bad booted;systemctl --no-block reboot;" ] && [ "$LAST" = A ] || fail "a new slot without its hub link is not rolled back"
check "new slot, hub down" B A active "$up" failed
[ "$CALLS" = "rauc status mark-bad booted;systemctl --no-block reboot;" ] || fail "a new slot whose hub is down is not rolled back"
check "new slot, no hub on this unit" B A active "$up" none
[ "$CALLS" = "rauc status mark-good booted;" ] && [ "$LAST" = B ] || fail "a unit without a hub is held to one"
check "good slot, edge not READY" A A activating "" active
[ "$CALLS" = "rauc status mark-good booted;" ] && [ "$LAST" = A ] && [ $RC = 0 ] || fail "the last good slot is rolled back or not marked good"
check "first boot, not healthy" A "" activating "" active
[ "$CALLS" = "rauc status mark-good booted;" ] || fail "a first boot is rolled back (nothing to fall back to)"
echo PASS
