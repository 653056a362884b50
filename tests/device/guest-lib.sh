# Sourced by the device tests (run_*_test.sh): a QEMU guest on Debian's own kernel, with the
# drivers a test needs and this machine's root file system shared read-only over virtio-9p,
# so the guest runs the build tree's binaries and Debian's libraries (libcamera and its IPA
# modules, libgpiod, gpiod's tools) as they are installed here, with nothing copied.
#
#   guest_kernel WORK              sets GUEST_KERNEL, GUEST_MODDIR, GUEST_KVER
#   guest_oot_module NAME WORK     builds vimc, gpio-sim or this tree's refuse_bias test module
#                                  (tests/device/kmod) out of tree (cached); prints the .ko
#   guest_result LOG TAG           prints the JSON of the probe's last "TAG {json}" line, or
#                                  fails showing the end of the console
#   guest_amd64_base BASE WORK MIRROR "EXTRA PACKAGES" DEB...
#       a Debian 12 root for a systemd guest (debootstrap minbase with systemd, then the
#       DEBs' dependencies and the extra packages with apt), made again when those change
#   guest_in_root DIR COMMAND...   runs COMMAND chrooted in DIR with /proc mounted
#   guest_boot WORK SCRIPT LOG MODULE[=PARAMS]...
#       boots with the modules loaded in order (dependencies first), runs SCRIPT (a file on
#       this machine) with /bin/sh inside the shared root, and powers off. MODULE is a module
#       name of the kernel, or the path of a .ko built here.
#
# The kernel: the running system's when its /lib/modules has the drivers, else the package
# that linux-image-amd64 depends on, fetched with apt-get download and unpacked (never
# installed). Out-of-tree modules are built from linux-source-6.1 against
# linux-headers-<version>, which must be the same kernel release as that image: the build
# checks and refuses otherwise (LIVEMAP_WITH_DEVICE_TESTS=1 boards/common/install-deps.sh
# installs all three at matching versions).

GUEST_LIB_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
guest_die() { echo "device test: $*" >&2; exit 1; }

guest_tools() {
  local tool
  for tool in qemu-system-x86_64 cpio strings; do
    command -v "$tool" >/dev/null || guest_die "$tool is missing (LIVEMAP_WITH_DEVICE_TESTS=1 boards/common/install-deps.sh)"
  done
  GUEST_BUSYBOX=/bin/busybox
  { [ -x "$GUEST_BUSYBOX" ] && file -L "$GUEST_BUSYBOX" 2>/dev/null | grep -q static; } || GUEST_BUSYBOX=/usr/bin/busybox
  [ -x "$GUEST_BUSYBOX" ] || guest_die "busybox-static is missing"
}

guest_kernel() {
  local work="$1" k v dep deb
  GUEST_KERNEL="" GUEST_MODDIR="" GUEST_KVER=""
  for k in /boot/vmlinuz-*; do
    [ -e "$k" ] || continue
    v="${k#/boot/vmlinuz-}"
    if [ -f "/lib/modules/$v/kernel/drivers/media/test-drivers/vivid/vivid.ko" ] && [ -f "/lib/modules/$v/kernel/fs/9p/9p.ko" ]; then
      GUEST_KERNEL="$k" GUEST_MODDIR="/lib/modules/$v" GUEST_KVER="$v"
    fi
  done
  if [ -z "$GUEST_KERNEL" ]; then
    dep="$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-6/{print $2; exit}')"
    [ -n "$dep" ] || guest_die "apt-cache does not know linux-image-amd64"
    deb="$(ls "$work"/pkg/"$dep"_*.deb 2>/dev/null | head -n 1 || true)"
    if [ -z "$deb" ]; then
      mkdir -p "$work/pkg"
      (cd "$work/pkg" && apt-get download "$dep" >/dev/null 2>&1) || guest_die "cannot download $dep"
      deb="$(ls "$work"/pkg/"$dep"_*.deb | head -n 1)"
    fi
    if [ ! -d "$work/kernel/${dep#linux-image-}" ]; then
      rm -rf "$work/kernel" && mkdir -p "$work/kernel/${dep#linux-image-}"
      dpkg-deb -x "$deb" "$work/kernel/${dep#linux-image-}"
    fi
    GUEST_KVER="${dep#linux-image-}"
    GUEST_KERNEL="$work/kernel/$GUEST_KVER/boot/vmlinuz-$GUEST_KVER"
    GUEST_MODDIR="$work/kernel/$GUEST_KVER/lib/modules/$GUEST_KVER"
    GUEST_IMAGE_VERSION="$(dpkg-deb -f "$deb" Version)"
  else
    GUEST_IMAGE_VERSION="$(dpkg-query -W -f '${Version}' "linux-image-$GUEST_KVER" 2>/dev/null || true)"
  fi
  [ -f "$GUEST_KERNEL" ] || guest_die "no kernel at $GUEST_KERNEL"
}

# The kernel's own sources of a driver Debian configures off, built against the kernel's
# headers. vimc is built as it is in the tree. gpio-sim needs the kernel's interrupt
# simulator (kernel/irq/irq_sim.c), which is built in only when another driver selects it
# and Debian's config selects none: it is linked into the module, with its one call of the
# unexported irq_to_desc() replaced by generic_handle_irq(), which does the same through an
# exported symbol.
guest_oot_module() {
  local name="$1" work="$2" headers="/usr/src/linux-headers-$GUEST_KVER" tarball=/usr/src/linux-source-6.1.tar.xz
  local src_version upstream dir ko
  [ -d "$headers" ] || guest_die "building $name needs linux-headers-$GUEST_KVER (apt-get install linux-headers-$GUEST_KVER)"
  [ -f "$tarball" ] || guest_die "building $name needs linux-source-6.1 (apt-get install linux-source-6.1)"
  src_version="$(dpkg-query -W -f '${Version}' linux-source-6.1 2>/dev/null || true)"
  upstream="${GUEST_IMAGE_VERSION%%-*}"
  [ -n "$upstream" ] && [ "${src_version%%-*}" = "$upstream" ] ||
    guest_die "linux-source-6.1 is ${src_version:-not installed}, the kernel $GUEST_KVER is ${GUEST_IMAGE_VERSION:-unknown}: $name must be built from the same release (apt-get install linux-source-6.1=$GUEST_IMAGE_VERSION)"
  dir="$work/kmod/$GUEST_KVER-$src_version/$name"
  ko="$dir/$name.ko"
  if [ -f "$ko" ] && { [ "$name" != refuse_bias ] || [ "$ko" -nt "$GUEST_LIB_DIR/kmod/refuse_bias.c" ]; }; then echo "$ko"; return; fi
  rm -rf "$dir" && mkdir -p "$dir"
  case "$name" in
    vimc)
      tar -xJf "$tarball" -C "$dir" --strip-components=5 --wildcards 'linux-source-6.1/drivers/media/test-drivers/vimc/*'
      make -s -C "$headers" M="$dir" CONFIG_VIDEO_VIMC=m modules >"$dir/build.log" 2>&1 || { cat "$dir/build.log" >&2; guest_die "vimc does not build"; }
      ;;
    gpio-sim)
      tar -xJf "$tarball" -C "$dir" --strip-components=3 linux-source-6.1/drivers/gpio/gpio-sim.c linux-source-6.1/drivers/gpio/gpiolib.h linux-source-6.1/kernel/irq/irq_sim.c
      mv "$dir/gpio-sim.c" "$dir/gpio-sim-main.c"
      grep -q 'handle_simple_irq(irq_to_desc(irqnum));' "$dir/irq_sim.c" || guest_die "irq_sim.c of $src_version is not the one this build adapts"
      sed -i 's/handle_simple_irq(irq_to_desc(irqnum));/generic_handle_irq(irqnum);/' "$dir/irq_sim.c"
      printf 'obj-m += gpio-sim.o\ngpio-sim-y := gpio-sim-main.o irq_sim.o\n' >"$dir/Kbuild"
      make -s -C "$headers" M="$dir" modules >"$dir/build.log" 2>&1 || { cat "$dir/build.log" >&2; guest_die "gpio-sim does not build"; }
      ;;
    refuse_bias)
      # This tree's own test module (tests/device/kmod).
      cp "$GUEST_LIB_DIR/kmod/refuse_bias.c" "$GUEST_LIB_DIR/kmod/Kbuild" "$dir/"
      make -s -C "$headers" M="$dir" modules >"$dir/build.log" 2>&1 || { cat "$dir/build.log" >&2; guest_die "refuse_bias does not build"; }
      ;;
    *) guest_die "no out-of-tree build for $name" ;;
  esac
  [ -f "$ko" ] || guest_die "$name built no $name.ko"
  echo "$ko"
}

# Modules in load order: each after the ones its depends= field names.
guest_module_path() { find "$GUEST_MODDIR/kernel" \( -name "$1.ko" -o -name "${1//-/_}.ko" \) | head -n 1; }
guest_add_module() {
  local name="$1" params="${2:-}" path deps d
  if [[ "$name" == */*.ko ]]; then
    path="$name"
    name="$(basename "$name" .ko)"
  else
    path="$(guest_module_path "$name")"
  fi
  [ -n "${GUEST_FOUND[$name]:-}" ] && return
  [ -n "$path" ] || guest_die "module $name is not under $GUEST_MODDIR"
  GUEST_FOUND[$name]=1
  deps="$(strings -a "$path" | sed -n 's/^depends=//p' | head -n 1)"
  for d in ${deps//,/ }; do guest_add_module "$d"; done
  GUEST_ORDER+=("$path|$params")
}

# The modules of GUEST_ORDER copied into the initramfs at ROOT; prints the init's lines that
# load them in order.
guest_module_init() {
  local root="$1" m b
  mkdir -p "$root/lib/modules"
  for m in "${GUEST_ORDER[@]}"; do
    b="$(basename "${m%%|*}")"
    cp "${m%%|*}" "$root/lib/modules/$b"
    echo "insmod /lib/modules/$b ${m#*|} || echo 'GUEST-INSMOD-FAILED $b'"
  done
}

guest_boot() {
  local work="$1" script="$2" log="$3" m name params root b
  shift 3
  guest_tools
  declare -gA GUEST_FOUND=()
  GUEST_ORDER=()
  for m in 9p 9pnet_virtio virtio_pci "$@"; do
    name="${m%%=*}"
    params=""
    [[ "$m" == *=* ]] && params="${m#*=}"
    guest_add_module "$name" "$params"
  done
  root="$work/initramfs"
  rm -rf "$root" && mkdir -p "$root"/{bin,dev,proc,sys,host,lib/modules}
  cp "$GUEST_BUSYBOX" "$root/bin/busybox"
  for b in sh mount insmod sleep poweroff cat echo mkdir switch_root cp; do ln -s busybox "$root/bin/$b"; done
  cp "$script" "$root/test.sh"
  {
    echo '#!/bin/sh'
    echo 'mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev'
    guest_module_init "$root"
    # The machine's root, read-only, with the guest's own kernel file systems over it.
    echo 'mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144,cache=loose hostroot /host || echo GUEST-NO-HOST-ROOT'
    echo 'mount -t proc proc /host/proc; mount -t sysfs sys /host/sys; mount -t devtmpfs dev /host/dev'
    # /tmp stays the machine's (read-only): a build tree may live there. Scratch goes in /run.
    echo 'mount -t tmpfs run /host/run'
    echo '[ -d /host/sys/kernel/config ] && mount -t configfs configfs /host/sys/kernel/config 2>/dev/null'
    echo 'mount -t tracefs tracefs /host/sys/kernel/tracing 2>/dev/null'
    echo 'cp /test.sh /host/run/test.sh; cp /bin/busybox /host/run/busybox'
    echo 'echo GUEST-START'
    # The shared root becomes the root (not a chroot: udevd refuses to run in one), and the
    # test's shell PID 1.
    echo 'exec switch_root /host /run/busybox sh -c "/bin/sh /run/test.sh; echo GUEST-EXIT \$?; /run/busybox poweroff -f"'
  } >"$root/init"
  chmod +x "$root/init"
  (cd "$root" && find . | cpio -o -H newc --quiet) >"$work/initramfs.cpio"
  local started=$SECONDS
  timeout "${GUEST_TIMEOUT:-1200}" qemu-system-x86_64 -accel tcg -m 2048 -smp 2 -nographic -no-reboot \
    -kernel "$GUEST_KERNEL" -initrd "$work/initramfs.cpio" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
    -append "console=ttyS0 panic=-1 quiet rdinit=/init" >"$log" 2>&1 || true
  GUEST_SECONDS=$((SECONDS - started))
  grep -aq 'GUEST-INSMOD-FAILED\|GUEST-NO-HOST-ROOT' "$log" && { grep -a 'GUEST-' "$log" >&2; tail -n 30 "$log" >&2; guest_die "the guest could not load its drivers or mount the shared root"; }
  return 0
}

guest_result() {
  local log="$1" tag="$2" line
  line="$(grep -ao "$tag {.*}" "$log" | tail -n 1 || true)"
  if [ -z "$line" ]; then
    echo "device test: the probe printed no $tag line; console:" >&2
    tail -n 60 "$log" >&2
    exit 1
  fi
  echo "${line#"$tag "}"
}

guest_in_root() {
  local dir="$1" rc=0
  shift
  mount -t proc proc "$dir/proc"
  chroot "$dir" "$@" || rc=$?
  umount "$dir/proc"
  return $rc
}

guest_amd64_base() {
  local base="$1" work="$2" mirror="$3" extra="$4" key
  shift 4
  key="$( { for d in "$@"; do dpkg-deb -f "$d" Depends; done; echo "$extra"; } | sha256sum | cut -c1-16)"
  [ "$(cat "$base/.livemap-base" 2>/dev/null || true)" = "$key" ] && return 0
  echo "device test: making the base root $base (debootstrap from $mirror, then the packages' dependencies${extra:+ and $extra})"
  rm -rf "$base"
  debootstrap --variant=minbase --include=systemd,systemd-sysv,udev,util-linux bookworm "$base" "$mirror" >"$work/debootstrap.log" 2>&1 ||
    { tail -n 20 "$work/debootstrap.log"; guest_die "debootstrap failed"; }
  mkdir -p "$base/tmp/debs" && cp "$@" "$base/tmp/debs/"
  # apt resolves the libraries the packages need; the packages themselves go again (each run
  # installs them afresh).
  local names
  names="$(for d in "$@"; do dpkg-deb -f "$d" Package; done | paste -sd' ')"
  guest_in_root "$base" /bin/sh -c "apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends /tmp/debs/*.deb $extra && dpkg --purge $names && apt-get clean" \
    >"$work/base-apt.log" 2>&1 || { tail -n 30 "$work/base-apt.log"; guest_die "installing the packages' dependencies failed"; }
  rm -rf "$base/tmp/debs"
  echo "$key" >"$base/.livemap-base"
}
