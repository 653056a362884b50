#!/usr/bin/env bash
# Makes the arm64 sysroot the cross build compiles and links against, from Debian 12's own arm64
# packages, without touching the build machine's dpkg (no multiarch: an arm64 -dev package beside
# its amd64 twin often conflicts).
#
#   bash boards/common/arm64-sysroot.sh DIR
#
# apt runs in DIR/apt with an empty dpkg status of its own and APT::Architecture=arm64: it
# resolves boards/common/debian-packages-arm64.txt with everything those packages depend on
# (libc6 up) and downloads the .debs. Each .deb is unpacked into DIR/sysroot; no maintainer
# script runs (nothing here executes arm64 code). As on an installed Debian 12, /bin, /lib and
# /sbin are links into /usr, and absolute links are made relative so that they resolve inside the
# sysroot, for the linker and for qemu-aarch64 -L alike.
#
# DIR/sysroot/var/lib/livemap-sysroot/ records what was unpacked: packages (name, version,
# architecture), shlibs and symbols (every package's shlibs and symbols files), from which boards/common/arm64-depends.sh
# writes the arm64 packages' Depends.
#
# A second run with the same package list does nothing; a changed list makes the sysroot anew
# (the downloaded .debs are kept).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
[[ $# -eq 1 ]] || { echo "usage: $0 DIR" >&2; exit 2; }
out="$(mkdir -p "$1" && cd "$1" && pwd)"
list="$here/debian-packages-arm64.txt"
root="$out/sysroot"
record="$root/var/lib/livemap-sysroot"
# A sysroot made before symbols files were recorded is made again.
hash="$(sha256sum "$list" | cut -c1-64)"
if [[ -f "$record/list-sha256" && "$(cat "$record/list-sha256")" == "$hash" && -f "$record/symbols" ]]; then
  echo "livemap: arm64 sysroot up to date: $root"
  exit 0
fi

mapfile -t wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$list" | grep -v '^$')
a="$out/apt"
mkdir -p "$a/etc/apt/sources.list.d" "$a/etc/apt/apt.conf.d" "$a/etc/apt/preferences.d" \
         "$a/var/lib/apt/lists/partial" "$a/var/cache/apt/archives/partial" "$a/var/lib/dpkg"
: > "$a/var/lib/dpkg/status"
# The machine's own Debian sources, for arm64 only.
found_sources=0
for src in /etc/apt/sources.list.d/*.sources; do
  [[ -f "$src" ]] || continue
  grep -q 'deb.debian.org\|debian-security\|/debian' "$src" || continue
  sed -e '/^Architectures:/d' -e 's/^Types: deb$/Types: deb\nArchitectures: arm64/' "$src" > "$a/etc/apt/sources.list.d/$(basename "$src")"
  found_sources=1
done
if [[ -f /etc/apt/sources.list ]] && grep -q '^deb ' /etc/apt/sources.list; then
  sed -n 's/^deb \(\[[^]]*\] \)\?/deb [arch=arm64] /p' /etc/apt/sources.list > "$a/etc/apt/sources.list"
  found_sources=1
fi
[[ $found_sources == 1 ]] || { echo "livemap: no Debian apt sources in /etc/apt to take arm64 packages from" >&2; exit 1; }

apt_arm64=(apt-get -q -o "Dir=$a" -o "Dir::State::status=$a/var/lib/dpkg/status"
           -o APT::Architecture=arm64 -o "APT::Architectures::=arm64" -o Debug::NoLocking=1
           -o APT::Install-Recommends=false)
echo "livemap: resolving ${#wanted[@]} arm64 packages and what they depend on"
"${apt_arm64[@]}" update >/dev/null
# The resolution: "Inst name (version suite [arch])" per package, sometimes followed by " []".
mapfile -t plan < <("${apt_arm64[@]}" -s install "${wanted[@]}" |
                    sed -n 's/^Inst \([^ ]*\) (\([^ ]*\) .*\[\([a-z0-9]*\)\]).*$/\1 \2 \3/p')
[[ ${#plan[@]} -gt 0 ]] || { echo "livemap: apt resolved no arm64 packages" >&2; exit 1; }
"${apt_arm64[@]}" install --download-only -y "${wanted[@]}" >/dev/null
echo "livemap: unpacking ${#plan[@]} arm64 packages into $root"

rm -rf "$root"
mkdir -p "$root/usr/bin" "$root/usr/sbin" "$root/usr/lib" "$record"
for d in bin sbin lib; do ln -s "usr/$d" "$root/$d"; done
control="$(mktemp -d)"
trap 'rm -rf "$control"' EXIT
: > "$record/packages"
: > "$record/shlibs"
: > "$record/symbols"
for entry in "${plan[@]}"; do
  read -r name version arch <<<"$entry"
  deb="$a/var/cache/apt/archives/${name}_${version//:/%3a}_${arch}.deb"
  [[ -f "$deb" ]] || { echo "livemap: apt did not download $deb" >&2; exit 1; }
  dpkg-deb --fsys-tarfile "$deb" | tar -x --keep-directory-symlink -C "$root"
  rm -rf "$control"/*
  dpkg-deb --control "$deb" "$control"
  [[ -f "$control/shlibs" ]] && grep -v '^[[:space:]]*\(#\|$\)' "$control/shlibs" >> "$record/shlibs" || true
  [[ -f "$control/symbols" ]] && cat "$control/symbols" >> "$record/symbols" || true
  echo "$name $version $arch" >> "$record/packages"
done
# Absolute links point into the sysroot, relative to where they are (no link is followed on the
# way: the sysroot's own /lib link does that when the path is used).
while IFS= read -r -d '' link; do
  target="$(readlink "$link")"
  ln -sfn "$(realpath -m -s --relative-to="$(dirname "$link")" "$root$target")" "$link"
done < <(find "$root" -type l -lname '/*' -print0)
# The links update-alternatives makes in a postinst that did not run: BLAS and LAPACK (OpenCV
# links them) are the only alternatives that libraries are found through.
multiarch="$root/usr/lib/aarch64-linux-gnu"
for alt in blas lapack; do
  for lib in "$multiarch/$alt"/lib"$alt".so*; do
    [[ -e "$lib" && ! -e "$multiarch/$(basename "$lib")" ]] && ln -sfn "$alt/$(basename "$lib")" "$multiarch/$(basename "$lib")"
  done
done
# A library link that leads nowhere would fail the link much later and less clearly.
mapfile -t dangling < <(find "$root/usr/lib" -xtype l -name '*.so*' | sed "s|^$root||")
if [[ ${#dangling[@]} -gt 0 ]]; then
  echo "livemap: warning: ${#dangling[@]} library links in the sysroot lead nowhere: ${dangling[*]:0:10}" >&2
fi
echo "$hash" > "$record/list-sha256"
echo "livemap: arm64 sysroot ready: $root ($(du -sh "$root" | cut -f1))"
