#!/usr/bin/env bash
# Writes the Depends of cross-built arm64 packages from the libraries their programs link, as
# dpkg-shlibdeps does natively (which cannot here: it asks the build machine's dpkg database, and
# that holds no arm64 library).
#
#   bash boards/common/arm64-depends.sh SYSROOT PACKAGE.deb ...
#
# For every ELF file in a package, each DT_NEEDED soname (libfoo.so.6, libfoo-1.2.so) is looked
# up in the shlibs files of the sysroot's packages (recorded by boards/common/arm64-sysroot.sh),
# which give the package and minimum version that provides it ("libfoo 6 libfoo6 (>= 1.4)").
# These join the package's own Depends (livemap-common, systemd); the package is rebuilt in
# place. A soname no sysroot package provides is an error that names it and the program.
set -euo pipefail
[[ $# -ge 2 ]] || { echo "usage: $0 SYSROOT PACKAGE.deb ..." >&2; exit 2; }
sysroot="$1"; shift
shlibs="$sysroot/var/lib/livemap-sysroot/shlibs"
[[ -f "$shlibs" ]] || { echo "livemap: $shlibs is missing: make the sysroot with boards/common/arm64-sysroot.sh" >&2; exit 1; }
readelf=aarch64-linux-gnu-readelf
command -v "$readelf" >/dev/null || { echo "livemap: $readelf is missing (binutils-aarch64-linux-gnu)" >&2; exit 1; }

# What package provides soname $1, from the shlibs lines "[type:] name version dependency".
provider() {
  local soname="$1" name version
  if [[ "$soname" =~ ^(.+)\.so\.([^/]+)$ ]]; then
    name="${BASH_REMATCH[1]}"; version="${BASH_REMATCH[2]}"
  elif [[ "$soname" =~ ^(.+)-([0-9][^-]*)\.so$ ]]; then
    name="${BASH_REMATCH[1]}"; version="${BASH_REMATCH[2]}"
  else
    return 1
  fi
  awk -v n="$name" -v v="$version" '$1 !~ /:$/ && $1 == n && $2 == v { $1 = ""; $2 = ""; sub(/^ +/, ""); print; exit }' "$shlibs"
}

for deb in "$@"; do
  work="$(mktemp -d)"
  dpkg-deb -R "$deb" "$work/pkg"
  needed=()
  while IFS= read -r -d '' file; do
    [[ "$(head -c 4 "$file" | od -An -c | tr -d ' ')" == '177ELF' ]] || continue
    "$readelf" -h "$file" | grep -q 'AArch64' || { echo "livemap: ${file#"$work/pkg"} in $(basename "$deb") is not an arm64 program" >&2; exit 1; }
    while IFS= read -r soname; do
      dep="$(provider "$soname" || true)"
      [[ -n "$dep" ]] || { echo "livemap: no sysroot package provides $soname, needed by ${file#"$work/pkg"} in $(basename "$deb")" >&2; exit 1; }
      needed+=("$dep")
    done < <("$readelf" -d "$file" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')
  done < <(find "$work/pkg" -path "$work/pkg/DEBIAN" -prune -o -type f -print0)
  control="$work/pkg/DEBIAN/control"
  own="$(sed -n 's/^Depends: //p' "$control")"
  all="$( { [[ -n "$own" ]] && tr ',' '\n' <<<"$own"; [[ ${#needed[@]} -gt 0 ]] && printf '%s\n' "${needed[@]}" | tr ',' '\n'; } |
          sed 's/^ *//; s/ *$//' | grep -v '^$' | sort -u | paste -sd, | sed 's/,/, /g')"
  if grep -q '^Depends:' "$control"; then
    sed -i "s/^Depends: .*/Depends: $all/" "$control"
  elif [[ -n "$all" ]]; then
    sed -i "/^Architecture:/a Depends: $all" "$control"
  fi
  dpkg-deb --root-owner-group -b "$work/pkg" "$deb" >/dev/null
  rm -rf "$work"
  echo "livemap: $(basename "$deb"): Depends: $all"
done
