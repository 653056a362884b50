#!/bin/bash
# The Debian packages on this machine: builds livemap-common, livemap-edge and livemap-hub
# with CPack, installs them with dpkg, checks their files, the livemap user and groups, the
# state directory, --version, that nothing was enabled, the installed units (verify and
# security), an installed provisioning bundle run by the installed edge as the livemap
# user, then purges them again. Needs root (dpkg); skipped otherwise.
# Usage: package_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
src=$1 build=$2
[ "$(id -u)" = 0 ] || { echo "not root: skipped"; exit 77; }
command -v dpkg >/dev/null && command -v cpack >/dev/null || { echo "no dpkg or cpack: skipped"; exit 77; }
if dpkg-query -W -f='${Status}' livemap-edge 2>/dev/null | grep -q "ok installed"; then
  echo "livemap packages are already installed here: skipped, not touching them"; exit 77
fi
work=$(mktemp -d)
purge() { dpkg --purge livemap-edge livemap-hub livemap-common >/dev/null 2>&1 || true; rm -rf "$work" /etc/livemap/cameras/pkg-test-cam.yaml /etc/livemap/dds/pkg-test-cam.xml /etc/systemd/system/livemap-edge@pkg-test-cam.service.d /var/lib/livemap/outbox/pkg-test-cam.sqlite3 /var/lib/livemap/provisioned.json; }
trap purge EXIT
fail() { echo "FAIL: $*"; exit 1; }

(cd "$build" && cpack -G DEB -B "$work/pkg" >"$work/cpack.log" 2>&1) || { cat "$work/cpack.log"; fail "cpack"; }
version=$(sed -n 's/^project(livemap VERSION \([0-9.]*\).*/\1/p' "$src/CMakeLists.txt")
for p in common edge hub; do
  deb="$work/pkg/livemap-${p}_${version}_$(dpkg --print-architecture).deb"
  [ -f "$deb" ] || fail "no $deb"
done
dpkg-deb -f "$work/pkg/livemap-edge_"*.deb Depends | grep -q "livemap-common (= $version)" || fail "livemap-edge does not depend on livemap-common"
dpkg-deb -f "$work/pkg/livemap-edge_"*.deb Depends | grep -q "libopencv-core" || fail "shlibdeps missing from livemap-edge"

dpkg -i "$work"/pkg/livemap-common_*.deb "$work"/pkg/livemap-edge_*.deb "$work"/pkg/livemap-hub_*.deb >"$work/dpkg.log" 2>&1 || { cat "$work/dpkg.log"; fail "dpkg -i"; }
for f in /usr/bin/livemap-edge /usr/bin/livemap-hub /usr/bin/livemap-provision /usr/bin/livemap-config /usr/bin/livemap-calib \
         /usr/lib/systemd/system/livemap-edge@.service /usr/lib/systemd/system/livemap-hub.service \
         /usr/lib/systemd/system/livemap-firstboot.service /usr/lib/systemd/system/livemap-update-health.service \
         /usr/lib/livemap/livemap-update-health /usr/lib/livemap/livemap-rauc-post-install \
         /usr/share/livemap/boards/x86-generic/rauc/system.conf /usr/lib/sysusers.d/livemap.conf /usr/lib/tmpfiles.d/livemap.conf \
         /usr/lib/udev/rules.d/60-livemap-gpio.rules /usr/share/livemap/boards/rpi4/profile.yaml /usr/share/livemap/web/index.html \
         /usr/share/livemap/examples/hub.yaml; do
  [ -e "$f" ] || fail "$f not installed"
done
echo "files: installed"
id livemap >/dev/null || fail "no livemap user"
groups=$(id -nG livemap)
for g in livemap video gpio; do [[ " $groups " == *" $g "* ]] || fail "livemap is not in group $g ($groups)"; done
[ "$(stat -c %U:%a /var/lib/livemap)" = "livemap:750" ] || fail "/var/lib/livemap is $(stat -c %U:%a /var/lib/livemap)"
[ -d /var/lib/livemap/outbox ] && [ -d /etc/livemap/cameras ] || fail "tmpfiles directories missing"
echo "user: livemap ($groups), state directory livemap:750"
for b in livemap-edge livemap-hub livemap-provision; do
  v=$(/usr/bin/$b --version 2>&1 | head -1)
  [[ "$v" == *"$version"* ]] || fail "$b --version: $v"
  echo "$b --version: $v"
done
for u in livemap-hub.service livemap-firstboot.service; do
  state=$(systemctl is-enabled "$u" 2>/dev/null || true)
  [ "$state" = "disabled" ] || fail "$u is '$state' after install: packages enable nothing"
done
echo "units: none enabled"
# The installed units, now that their binaries exist at /usr/bin.
cp /usr/lib/systemd/system/livemap-edge@.service "$work/livemap-edge@pkg-test-cam.service"
for u in "$work/livemap-edge@pkg-test-cam.service" /usr/lib/systemd/system/livemap-hub.service; do
  out=$(cd "$work" && systemd-analyze verify --man=no "$u" 2>&1) || fail "verify $u: $out"
  [ -z "$out" ] || fail "verify $u warns: $out"
  systemd-analyze security --offline=yes --man=no --threshold=30 "$u" | tail -1
done

# Provision a camera with the installed tools and run the installed edge on it as the
# service's user, the way the unit would (a short video for a source).
video="$src/../shared/data/video/pets2009-s2l1/vtest.avi"
models="$(cd "$src/../shared/data/models/yolo-fastest" 2>/dev/null && pwd || true)"   # the example's detector, bundled by provision
if [ -f "$video" ] && [ -n "$models" ]; then
  install -m 0644 "$video" "$work/vtest.avi"; chmod 755 "$work"
  sed 's/^id: pets-view001/id: pkg-test-cam/' /usr/share/livemap/examples/cameras/pets-view001.yaml > "$work/cam.yaml"
  cp -r /usr/share/livemap/examples/sites /usr/share/livemap/examples/dds "$work/"
  mkdir -p "$work/cameras" && mv "$work/cam.yaml" "$work/cameras/cam.yaml"
  /usr/bin/livemap-provision bundle --board /usr/share/livemap/boards/x86-generic/profile.yaml --camera "$work/cameras/cam.yaml" \
    --hub 127.0.0.1 --interface lo --dds-identity pkg-test --insecure -o "$work/livemap-bundle" --set "source.uri=$work/vtest.avi" \
    --set dds.domain_id=7 --set "detector.model=$models/yolo-fastest-1.1_body.weights" \
    --set "detector.model_config=$models/yolo-fastest-1.1_body.cfg" --set "detector.class_names=$models/body.names" \
    > "$work/provision.log" 2>&1 || { cat "$work/provision.log"; fail "provision bundle"; }
  /usr/bin/livemap-provision install --from "$work/livemap-bundle" --no-enable >> "$work/provision.log" 2>&1 || { cat "$work/provision.log"; fail "provision install"; }
  [ "$(stat -c %U /var/lib/livemap/outbox/pkg-test-cam.sqlite3)" = livemap ] || fail "outbox not owned by livemap"
  timeout -s TERM 8 runuser -u livemap -- /usr/bin/livemap-edge --config /etc/livemap/cameras/pkg-test-cam.yaml > "$work/edge.log" 2>&1 || true
  grep -q "from cache\|loaded from cache" "$work/edge.log" || { cat "$work/edge.log"; fail "the installed edge did not load the provisioned georeferencing table"; }
  grep -q "ready: frames are flowing" "$work/edge.log" || { cat "$work/edge.log"; fail "the installed edge did not capture"; }
  grep -q "/etc/livemap/board.yaml: status LED none" "$work/edge.log" || { cat "$work/edge.log"; fail "the installed edge did not read its board profile"; }
  echo "provisioned camera: installed, run by the livemap user from the cached table"
fi

dpkg --purge livemap-edge livemap-hub livemap-common >"$work/purge.log" 2>&1 || { cat "$work/purge.log"; fail "purge"; }
[ ! -e /usr/bin/livemap-edge ] || fail "/usr/bin/livemap-edge left after purge"
echo "purged"
