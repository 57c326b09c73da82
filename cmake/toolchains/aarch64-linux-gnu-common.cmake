# Shared part of the aarch64 cross toolchains (aarch64-linux-gnu-gcc.cmake,
# aarch64-linux-gnu-clang.cmake); not a toolchain file by itself. Target: Debian arm64
# (NEON is in the baseline, no flags needed), libraries from the arm64 multiarch packages
# in /usr/lib/aarch64-linux-gnu (scripts/install-deps --arm64), tests run under qemu-user.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
# Debian multiarch: find_package / find_library look in <prefix>/lib/aarch64-linux-gnu,
# never in the host's x86_64-linux-gnu directories, so a missing arm64 package fails the
# configure instead of silently linking an amd64 library.
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
# libopenexr-dev is not Multi-Arch: same (its arm64 package would remove the amd64 one
# the native build needs): install-deps unpacks its arm64 .deb into this folder.
set(DYNEM_ARM64_SYSROOT "${CMAKE_CURRENT_LIST_DIR}/../../build-arm64-sysroot" CACHE PATH
  "Unpacked arm64 packages that cannot be installed beside their amd64 twins")
list(APPEND CMAKE_PREFIX_PATH "${DYNEM_ARM64_SYSROOT}/usr")
# pkg-config: the arm64 .pc files only (PKG_CONFIG_LIBDIR replaces the host's defaults).
set(ENV{PKG_CONFIG_LIBDIR} "/usr/lib/aarch64-linux-gnu/pkgconfig:/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_PATH} "")
# The linker resolves the NEEDED entries of the arm64 shared libraries (libembree3 →
# libtbb, Mesa's dependencies) in the multiarch directory.
add_link_options("-Wl,-rpath-link,/usr/lib/aarch64-linux-gnu")
# ctest runs every test executable through qemu-user (no binfmt_misc in containers). The
# arm64 dynamic loader and libraries come from the multiarch packages (libc6:arm64 puts
# the loader at /lib/ld-linux-aarch64.so.1), so no -L prefix is needed.
find_program(DYNEM_QEMU_AARCH64 qemu-aarch64 REQUIRED)
set(CMAKE_CROSSCOMPILING_EMULATOR "${DYNEM_QEMU_AARCH64}")
