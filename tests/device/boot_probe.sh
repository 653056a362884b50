#!/bin/bash
# Runs inside the guest that run_boot_test.sh boots (Debian 12, systemd as PID 1), as
# livemap-boot-probe.service once multi-user.target is reached, its output on the serial
# console. Checks what systemd did with the livemap units on this first boot and prints one
# line "BOOT-PROBE {json}", then powers the guest off.
#   boot_probe.sh CAMERA_ID
set -u
cam="$1"
unit="livemap-edge@$cam.service"
show() { systemctl show -p "$2" --value "$1"; }
uptime_s() { cut -d' ' -f1 /proc/uptime; }
# A JSON string of $1 (the guest has no python): backslashes and quotes escaped, lines joined.
json_str() { printf '"%s"' "$(printf '%s' "$1" | tr '\n\t' '  ' | sed 's/\\/\\\\/g; s/"/\\"/g')"; }

echo "boot probe: multi-user.target reached at $(uptime_s) s"
# 1. First boot: the bundle installed, the camera's unit enabled.
fb_state="$(show livemap-firstboot.service ActiveState)"
fb_result="$(show livemap-firstboot.service Result)"
enabled="$(systemctl is-enabled "$unit" 2>/dev/null || true)"
installed=false; [ -e /boot/livemap-bundle.installed ] && installed=true
config=false; [ -f "/etc/livemap/cameras/$cam.yaml" ] && config=true

# 2. READY: Type=notify, so "active" means the edge sent READY=1.
ready=false
for _ in $(seq 1 600); do
  [ "$(show "$unit" ActiveState)" = active ] && { ready=true; break; }
  sleep 1
done
start_us="$(show "$unit" ExecMainStartTimestampMonotonic)"
active_us="$(show "$unit" ActiveEnterTimestampMonotonic)"
ready_s="$(awk -v a="$active_us" -v s="$start_us" 'BEGIN { printf "%.2f", (a - s) / 1e6 }')"
status_text="$(show "$unit" StatusText)"
pid="$(show "$unit" MainPID)"
echo "boot probe: $unit ready=$ready after ${ready_s} s (pid $pid): $status_text"

# 3. The hardening in force, as systemd applies it.
hardening=""
for p in User ProtectSystem ProtectHome PrivateTmp NoNewPrivileges DevicePolicy CapabilityBoundingSet \
         RestrictAddressFamilies MemoryDenyWriteExecute WatchdogUSec Restart RestartUSec CPUQuotaPerSecUSec MemoryMax; do
  v="$(show "$unit" "$p")"
  hardening="$hardening$([ -n "$hardening" ] && echo ,)\"$p\":$(json_str "$v")"
done
# A write in the unit's own mount namespace: refused outside /var/lib/livemap, allowed inside.
write_etc="$(nsenter -t "$pid" -m -- /bin/sh -c 'echo x > /etc/livemap/probe' 2>&1 && echo allowed)"
write_usr="$(nsenter -t "$pid" -m -- /bin/sh -c 'echo x > /usr/probe' 2>&1 && echo allowed)"
write_state="$(nsenter -t "$pid" -m -- /bin/sh -c 'echo x > /var/lib/livemap/probe && rm /var/lib/livemap/probe' 2>&1 && echo allowed)"
echo "boot probe: write /etc/livemap: $write_etc; /usr: $write_usr; /var/lib/livemap: $write_state"

# 4. The watchdog: a stopped edge sends no WATCHDOG=1; systemd must kill it after WatchdogSec
# and restart it (Restart=always, RestartSec=10s), and the new process must become READY.
restarts_before="$(show "$unit" NRestarts)"
stop_at="$(uptime_s)"
kill -STOP "$pid"
echo "boot probe: SIGSTOP to $pid at $stop_at s"
killed_at="" back_at="" new_pid=""
for _ in $(seq 1 300); do
  cur="$(show "$unit" MainPID)"
  if [ -z "$killed_at" ] && [ "$cur" != "$pid" ]; then killed_at="$(uptime_s)"; fi
  if [ -n "$killed_at" ] && [ "$cur" != 0 ] && [ "$cur" != "$pid" ] && [ "$(show "$unit" ActiveState)" = active ]; then
    back_at="$(uptime_s)"; new_pid="$cur"; break
  fi
  sleep 1
done
restarts_after="$(show "$unit" NRestarts)"
watchdog_logged="$(journalctl -b -u "$unit" --no-pager | grep -c 'Watchdog timeout' || true)"
echo "boot probe: killed at ${killed_at:-never} s, READY again at ${back_at:-never} s (pid ${new_pid:-none}), restarts $restarts_before -> $restarts_after"

echo "boot probe: the journal of the livemap units"
journalctl -b --no-pager -o short-monotonic -u livemap-firstboot.service -u "$unit" | tail -n 80

printf 'BOOT-PROBE {"firstboot_state":"%s","firstboot_result":"%s","bundle_installed":%s,"camera_config":%s,"enabled":"%s","ready":%s,"ready_s":%s,"status_text":%s,"hardening":{%s},"write_etc":%s,"write_usr":%s,"write_state":%s,"stopped_at_s":%s,"killed_at_s":%s,"ready_again_at_s":%s,"restarts_before":%s,"restarts_after":%s,"watchdog_timeouts_logged":%s,"uptime_s":%s}\n' \
  "$fb_state" "$fb_result" "$installed" "$config" "$enabled" "$ready" "$ready_s" "$(json_str "$status_text")" "$hardening" \
  "$(json_str "$write_etc")" "$(json_str "$write_usr")" "$(json_str "$write_state")" \
  "$stop_at" "${killed_at:-null}" "${back_at:-null}" "${restarts_before:-0}" "${restarts_after:-0}" "${watchdog_logged:-0}" "$(uptime_s)"
systemctl --no-block poweroff
