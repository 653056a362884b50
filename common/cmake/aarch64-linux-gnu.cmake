# CMake toolchain for arm64 (Raspberry Pi 4/5, Jetson Orin Nano): Debian 12's cross compiler
# (crossbuild-essential-arm64) against the sysroot boards/common/arm64-sysroot.sh unpacks from
# Debian's arm64 packages. boards/common/build-arm64.sh passes both:
#
#   cmake -DCMAKE_TOOLCHAIN_FILE=common/cmake/aarch64-linux-gnu.cmake -DLIVEMAP_SYSROOT=DIR ...
#
# Programs that run on the build machine (idlc, npm) are the machine's own; target programs that
# the build or the tests run (the cloud classifier's training, gtest binaries) run under
# qemu-aarch64 with the sysroot as its library prefix.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)

if(NOT LIVEMAP_SYSROOT AND DEFINED ENV{LIVEMAP_SYSROOT})
  set(LIVEMAP_SYSROOT "$ENV{LIVEMAP_SYSROOT}")
endif()
if(NOT LIVEMAP_SYSROOT OR NOT EXISTS "${LIVEMAP_SYSROOT}/usr/include/stdio.h")
  message(FATAL_ERROR "LIVEMAP_SYSROOT must name an arm64 sysroot (boards/common/arm64-sysroot.sh), not '${LIVEMAP_SYSROOT}'")
endif()
# try_compile projects read this file again; they get the sysroot through the environment.
set(ENV{LIVEMAP_SYSROOT} "${LIVEMAP_SYSROOT}")

set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_SYSROOT "${LIVEMAP_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH "${LIVEMAP_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64 -L "${LIVEMAP_SYSROOT}")

# pkg-config reads the sysroot's .pc files and prefixes their paths with it.
set(ENV{PKG_CONFIG_DIR} "")
set(ENV{PKG_CONFIG_LIBDIR} "${LIVEMAP_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${LIVEMAP_SYSROOT}/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${LIVEMAP_SYSROOT}")
