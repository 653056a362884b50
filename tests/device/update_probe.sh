#!/bin/bash
# Runs inside the A/B guest of run_update_test.sh (systemd as PID 1), as
# livemap-update-probe.service once basic.target is reached (which mounts the test's
# share on /run/livemap-test and runs this from there), output on the serial console. Reads
# this boot's step from the share (/run/livemap-test/step), waits for
# the update health check to finish, reports the unit's state as one "UPDATE-PROBE {json}"
# line, does the step, and powers off (a reboot is a power-off too: QEMU runs -no-reboot and
# the test boots the disk again).
#   step: report | install BUNDLE | refuse BUNDLE... | cut BUNDLE (install; the test cuts
#   the power while RAUC writes)
set -u
# Every line to the console, opened afresh for each: the serial getty, which may start after
# this, hangs up the descriptors that are open on the tty.
exec > >(while IFS= read -r line; do printf '%s\n' "$line" >/dev/console; done) 2>&1
cam=pets-view001
share=/run/livemap-test
uptime_s() { cut -d' ' -f1 /proc/uptime; }
show() { systemctl show -p "$2" --value "$1"; }
json_str() { printf '"%s"' "$(printf '%s' "$1" | tr '\n\t\r' '   ' | sed 's/\\/\\\\/g; s/"/\\"/g')"; }
read -r step arg <"$share/step" || true
echo "update probe: step '$step ${arg:-}' at $(uptime_s) s"

# The health check's verdict (it runs once per boot; a failing trial reboots from there).
for _ in $(seq 1 900); do
  s="$(show livemap-update-health.service ActiveState)"
  [ "$s" = active ] || [ "$s" = failed ] && break
  sleep 1
done
health_state="$(show livemap-update-health.service ActiveState)"
health_at_us="$(show livemap-update-health.service ExecMainExitTimestampMonotonic)"
health_log="$(journalctl -b -u livemap-update-health.service -o cat --no-pager | grep 'livemap-update-health:' | tail -n 4)"
unit="livemap-edge@$cam.service"
ready_us="$(show "$unit" ActiveEnterTimestampMonotonic)"

# The records: the outbox (its first seq, the last it assigned, what the hub acknowledged) and
# the hub's store (every seq stored once, or refused for its content and settled), once the
# hub has caught up with what the outbox held when asked.
outbox=/var/lib/livemap/outbox/$cam.sqlite3
hubdb=/var/lib/livemap/hub.sqlite3
meta() { sqlite3 -readonly "$outbox" "SELECT COALESCE((SELECT value FROM outbox_meta WHERE key='$1'), 0)" 2>/dev/null || echo 0; }
# The last seq assigned, as the outbox itself works it out: its record, or a record still held
# past it (edge/outbox/outbox.cpp, load_state).
last_seq() { sqlite3 -readonly "$outbox" "SELECT MAX(COALESCE((SELECT value FROM outbox_meta WHERE key='last_seq'), 0), COALESCE((SELECT MAX(seq) FROM outbox), 0))" 2>/dev/null || echo 0; }
# Each boot's own records: the edge must have assigned seqs past the last this probe saw in
# an earlier boot (kept on the data partition), and the hub must have acknowledged them.
seen_before="$(cat /data/update-probe-last-seq 2>/dev/null || echo 0)"
for _ in $(seq 1 90); do
  last="$(last_seq)"
  [ "$last" -gt "$seen_before" ] && break
  sleep 1
done
hub_acked=0
for _ in $(seq 1 90); do
  hub_acked="$(sqlite3 -readonly "$hubdb" "SELECT COALESCE((SELECT acked_seq FROM camera_ack WHERE camera_id='$cam'), 0)" 2>/dev/null || echo 0)"
  [ "$hub_acked" -ge "$last" ] && break
  sleep 1
done
first="$(meta first_seq)"
last_now="$(last_seq)"
acked="$(meta acked_seq)"
lost="$(sqlite3 -readonly "$hubdb" "SELECT COALESCE((SELECT lost_at_edge FROM camera_ack WHERE camera_id='$cam'), 0)" 2>/dev/null || echo 0)"
stored="$(sqlite3 -readonly "$hubdb" "SELECT COUNT(DISTINCT seq) FROM (SELECT seq FROM segment_observation WHERE camera_id='$cam' UNION ALL SELECT seq FROM movable_event WHERE camera_id='$cam' UNION ALL SELECT seq FROM sky_observation WHERE camera_id='$cam' UNION ALL SELECT seq FROM rejected_record WHERE camera_id='$cam') WHERE seq >= $first AND seq <= $hub_acked" 2>/dev/null || echo -1)"
identity="$(cat /etc/livemap/cameras/$cam.yaml /etc/livemap/security/$cam/cert.pem /etc/livemap/security/$cam/key.pem 2>/dev/null | sha256sum | cut -c1-16)"
[ -f "/etc/livemap/security/$cam/key.pem" ] || identity=""
machine_id="$(cat /etc/machine-id)"
rauc_json="$(rauc status --detailed --output-format=json 2>/dev/null || echo null)"
booted="$(sed -n 's/.*rauc\.slot=\([A-Za-z0-9]*\).*/\1/p' /proc/cmdline)"
echo "update probe: slot $booted, $(cat /etc/livemap-release), health $health_state; outbox first $first last $last_now acked $acked; hub acked $hub_acked, stored $stored, lost $lost"
printf '%s\n' "$health_log" | sed 's/^/update probe: /'

grubenv_before="$(grub-editenv /boot/firmware/grubenv list 2>/dev/null | tr '\n' ' ')"
action="" action_rc=0 action_s=0 action_out=""
case "$step" in
  install|cut)
    mkdir -p /data/update && rm -f /data/update/*.raucb
    t0="$(uptime_s)"
    cp "$share/$arg" /data/update/ && sync
    t1="$(uptime_s)"
    echo "update probe: $arg copied to /data/update in $(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}') s"
    [ "$step" = cut ] && echo "UPDATE-PROBE-INSTALLING"
    action_out="$(rauc install "/data/update/$arg" 2>&1 | tee /dev/stderr)"
    action_rc=${PIPESTATUS[0]}
    t2="$(uptime_s)"
    action_s="$(awk -v a="$t1" -v b="$t2" 'BEGIN{printf "%.1f", b-a}')"
    action="install $arg"
    rauc_json="$(rauc status --detailed --output-format=json 2>/dev/null || echo null)"
    ;;
  refuse)
    action="refuse $arg"
    for b in $arg; do
      out="$(cp "$share/$b" /data/update/ 2>&1 && rauc install "/data/update/$b" 2>&1)"
      rc=$?
      rm -f "/data/update/$b"
      echo "update probe: rauc install $b: rc $rc: $(printf '%s' "$out" | tail -n 2 | tr '\n' ' ')"
      action_out="$action_out$b: rc=$rc $(printf '%s' "$out" | tail -n 3) | "
      [ $rc -ne 0 ] || action_rc=1
    done
    rauc_json="$(rauc status --detailed --output-format=json 2>/dev/null || echo null)"
    ;;
esac
grubenv="$(grub-editenv /boot/firmware/grubenv list 2>/dev/null | tr '\n' ' ')"
printf 'UPDATE-PROBE {"step":%s,"slot":"%s","release":%s,"uptime_s":%s,"health_state":"%s","health_done_s":%s,"edge_ready_s":%s,"health_log":%s,"outbox_first_seq":%s,"outbox_last_seq":%s,"outbox_acked_seq":%s,"hub_acked_seq":%s,"hub_stored_seqs":%s,"hub_lost_at_edge":%s,"camera_config":"%s","machine_id":"%s","action":%s,"action_rc":%s,"action_s":%s,"action_out":%s,"grubenv_before":%s,"grubenv":%s,"rauc":%s}\n' \
  "$(json_str "$step ${arg:-}")" "$booted" "$(json_str "$(cat /etc/livemap-release)")" "$(uptime_s)" "$health_state" \
  "$(awk -v u="$health_at_us" 'BEGIN{printf "%.2f", u/1e6}')" "$(awk -v u="$ready_us" 'BEGIN{printf "%.2f", u/1e6}')" \
  "$(json_str "$health_log")" "$first" "$last_now" "$acked" "$hub_acked" "$stored" "$lost" "$identity" "$machine_id" \
  "$(json_str "$action")" "$action_rc" "$action_s" "$(json_str "$action_out")" "$(json_str "$grubenv_before")" "$(json_str "$grubenv")" "$rauc_json"
echo "$last_now" >/data/update-probe-last-seq
sync
sleep 1  # the console writer drains
systemctl --no-block poweroff
