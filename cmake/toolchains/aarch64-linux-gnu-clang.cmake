# Cross build for 64-bit ARM with Debian's clang-14 (the compiler family of the Android
# NDK and Xcode): `make build-arm64-clang`, or
#   cmake -S . -B build-arm64-clang -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/aarch64-linux-gnu-clang.cmake
# clang --target=aarch64-linux-gnu finds the GNU cross toolchain by itself: the C/C++
# runtime, libstdc++ headers and crt files of gcc-aarch64-linux-gnu / g++-aarch64-linux-gnu
# (/usr/lib/gcc-cross/aarch64-linux-gnu, sysroot /usr/aarch64-linux-gnu) and its linker
# aarch64-linux-gnu-ld. Packages: scripts/install-deps --arm64.
include(${CMAKE_CURRENT_LIST_DIR}/aarch64-linux-gnu-common.cmake)
set(CMAKE_C_COMPILER clang-14)
set(CMAKE_CXX_COMPILER clang++-14)
set(CMAKE_C_COMPILER_TARGET aarch64-linux-gnu)
set(CMAKE_CXX_COMPILER_TARGET aarch64-linux-gnu)
