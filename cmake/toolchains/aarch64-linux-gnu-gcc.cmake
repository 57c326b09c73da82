# Cross build for 64-bit ARM with Debian's GNU cross compiler (gcc-aarch64-linux-gnu,
# g++-aarch64-linux-gnu): `make test-arm64`, or
#   cmake -S . -B build-arm64 -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/aarch64-linux-gnu-gcc.cmake
# Packages: scripts/install-deps --arm64. docs/ARM64.md says what runs under qemu.
include(${CMAKE_CURRENT_LIST_DIR}/aarch64-linux-gnu-common.cmake)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
# GCC 12.2 (Debian 12's cross compiler) crashes vectorising a short fixed-length fmax
# reduction of float − double differences, the tests' "largest error over 4 values"
# (internal compiler error in vect_transform_reduction, tree-vect-loop.cc:7457). The test
# programs are built without the loop vectoriser; the library is not: its hot functions'
# optimize("O3") attributes would not override a command-line -fno-tree-loop-vectorize.
if(NOT DEFINED DYNEM_TEST_COMPILE_OPTIONS)
  set(DYNEM_TEST_COMPILE_OPTIONS -fno-tree-loop-vectorize)
endif()
