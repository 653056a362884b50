#!/usr/bin/env bash
# Writes the Depends of cross-built arm64 packages from the libraries their programs link, as
# dpkg-shlibdeps does natively (which cannot here: it asks the build machine's dpkg database, and
# that holds no arm64 library).
#
#   bash boards/common/arm64-depends.sh SYSROOT PACKAGE.deb ...
#
# For every ELF file in a package, each DT_NEEDED soname (libfoo.so.6, libfoo-1.2.so) is looked
# up as dpkg-shlibdeps does, in the files of the sysroot's packages (recorded by
# boards/common/arm64-sysroot.sh): in their symbols files first, where the minimum version is
# the newest of the symbols the programs import (so it matches the native packages' Depends),
# else in their shlibs files, which give the package and a minimum version for the whole
# library ("libfoo 6 libfoo6 (>= 1.4)").
# These join the package's own Depends (livemap-common, systemd); the package is rebuilt in
# place. A soname no sysroot package provides is an error that names it and the program.
set -euo pipefail
[[ $# -ge 2 ]] || { echo "usage: $0 SYSROOT PACKAGE.deb ..." >&2; exit 2; }
sysroot="$1"; shift
shlibs="$sysroot/var/lib/livemap-sysroot/shlibs"
symbols="$sysroot/var/lib/livemap-sysroot/symbols"
[[ -f "$shlibs" && -f "$symbols" ]] || { echo "livemap: $shlibs or $symbols is missing: make the sysroot with boards/common/arm64-sysroot.sh" >&2; exit 1; }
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

# The dependency on soname $1 from the symbols files (as dpkg-shlibdeps reads them): the
# template of the soname's block with #MINVER# the highest version among the symbols the
# package's programs import ($2: one "name@version" per line), or the block's lowest version
# when they import none of its symbols. Nothing when no package has a symbols file for it.
# Symbols given as C++ patterns or regular expressions are not matched (they would need
# demangling); a library only they describe gets its block's lowest version.
symbols_dep() {
  local soname="$1" imports="$2" out tmpl v best=""
  out="$(awk -v so="$soname" -v imports="$imports" '
    BEGIN { while ((getline l < imports) > 0) used[l] = 1 }
    /^[^ \t|*#]/ { inblock = ($1 == so); if (inblock && tmpl == "") { tmpl = $0; sub(/^[^ ]+ +/, "", tmpl) } next }
    inblock && /^[ \t]/ {
      line = $0; sub(/^[ \t]+/, "", line)
      if (line ~ /^\(/) { tags = line; sub(/\).*/, "", tags); if (tags ~ /c\+\+|regex/) next; sub(/^\([^)]*\)/, "", line) }
      n = split(line, f, " "); if (n < 2) next
      if (!(f[2] in all)) { all[f[2]] = 1; print "A " f[2] }
      if ((f[1] in used) && !(f[2] in u)) { u[f[2]] = 1; print "U " f[2] }
    }
    END { if (tmpl != "") print "T " tmpl }' "$symbols")"
  tmpl="$(sed -n 's/^T //p' <<<"$out")"
  [[ -n "$tmpl" ]] || return 1
  while read -r v; do
    [[ -z "$best" ]] || dpkg --compare-versions "$v" gt "$best" && best="$v"
  done < <(sed -n 's/^U //p' <<<"$out")
  if [[ -z "$best" ]]; then
    while read -r v; do
      [[ -z "$best" ]] || dpkg --compare-versions "$v" lt "$best" && best="$v"
    done < <(sed -n 's/^A //p' <<<"$out")
  fi
  # A minimum of 0 is no minimum (dpkg-shlibdeps writes none).
  if [[ -n "$best" && "$best" != 0 ]]; then tmpl="${tmpl//#MINVER#/(>= $best)}"; else tmpl="${tmpl//#MINVER#/}"; fi
  sed 's/ *$//' <<<"$tmpl"
}

for deb in "$@"; do
  work="$(mktemp -d)"
  dpkg-deb -R "$deb" "$work/pkg"
  needed=()
  : >"$work/imports"
  sonames=()
  while IFS= read -r -d '' file; do
    [[ "$(head -c 4 "$file" | od -An -c | tr -d ' ')" == '177ELF' ]] || continue
    "$readelf" -h "$file" | grep -q 'AArch64' || { echo "livemap: ${file#"$work/pkg"} in $(basename "$deb") is not an arm64 program" >&2; exit 1; }
    while IFS= read -r soname; do
      [[ -n "$(provider "$soname" || true)" ]] || { echo "livemap: no sysroot package provides $soname, needed by ${file#"$work/pkg"} in $(basename "$deb")" >&2; exit 1; }
      sonames+=("$soname")
    done < <("$readelf" -d "$file" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')
    # The symbols it imports, as symbols files name them (unversioned ones as name@Base).
    "$readelf" --dyn-syms -W "$file" | awk '$7 == "UND" && $8 != "" { s = $8; if (s !~ /@/) s = s "@Base"; print s }' >>"$work/imports"
  done < <(find "$work/pkg" -path "$work/pkg/DEBIAN" -prune -o -type f -print0)
  sort -u -o "$work/imports" "$work/imports"
  for soname in $(printf '%s\n' "${sonames[@]}" | sort -u); do
    dep="$(symbols_dep "$soname" "$work/imports" || provider "$soname")"
    needed+=("$dep")
  done
  control="$work/pkg/DEBIAN/control"
  own="$(sed -n 's/^Depends: //p' "$control")"
  # The package's own Depends first, then the libraries', one per package with the highest of
  # the minimum versions asked for (libc6 comes from libc.so.6 and from the dynamic loader).
  declare -A newest=()
  order=()
  while IFS= read -r d; do
    if [[ "$d" =~ ^([^ |(]+)( \(>= ([^)]+)\))?$ ]]; then
      name="${BASH_REMATCH[1]}" v="${BASH_REMATCH[3]}"
      if [[ -z "${newest[$name]+set}" ]]; then order+=("$name"); newest[$name]="$v"
      elif [[ -n "$v" ]] && { [[ -z "${newest[$name]}" ]] || dpkg --compare-versions "$v" gt "${newest[$name]}"; }; then newest[$name]="$v"
      fi
    else
      order+=("$d")
    fi
  done < <( { [[ -n "$own" ]] && tr ',' '\n' <<<"$own"; [[ ${#needed[@]} -gt 0 ]] && printf '%s\n' "${needed[@]}" | tr ',' '\n' | sort -u; } |
            sed 's/^ *//; s/ *$//' | grep -v '^$')
  all="$(for d in "${order[@]}"; do
           if [[ -n "${newest[$d]+set}" ]]; then echo "$d${newest[$d]:+ (>= ${newest[$d]})}"; else echo "$d"; fi
         done | awk '!seen[$0]++' | paste -sd, | sed 's/,/, /g')"
  unset newest
  if grep -q '^Depends:' "$control"; then
    sed -i "s/^Depends: .*/Depends: $all/" "$control"
  elif [[ -n "$all" ]]; then
    sed -i "/^Architecture:/a Depends: $all" "$control"
  fi
  dpkg-deb --root-owner-group -b "$work/pkg" "$deb" >/dev/null
  rm -rf "$work"
  echo "livemap: $(basename "$deb"): Depends: $all"
done
