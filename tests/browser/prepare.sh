# Sourced first by the browser tests, with $bin, $src and $work set: checks for Debian's
# Chromium, installs playwright-core into $work (once) and picks a free port and DDS domain.
[[ -x /usr/bin/chromium ]] || { echo "chromium is not installed (LIVEMAP_WITH_BROWSER=1 boards/common/install-deps.sh)"; exit 1; }
mkdir -p "$work"
if [[ ! -d "$work/node_modules/playwright-core" ]]; then
  (cd "$work" && cp "$src/tests/browser/package.json" "$src/tests/browser/package-lock.json" . && npm ci --no-audit --no-fund)
fi
tmp=$(mktemp -d)
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
# Claim a DDS domain the way the C++ tests do (tests/support: an flock on its lock file, held
# by this shell until it exits), so no concurrently running test shares it.
for _ in $(seq 300); do
  domain=$(( 10 + RANDOM % 220 ))
  exec {domain_lock}>"/tmp/livemap-dds-domain-$domain.lock"
  flock -n "$domain_lock" && break
  exec {domain_lock}>&-
done
