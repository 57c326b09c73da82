# The hot loops' compile options under clang (plugin/fastpath.h says how a hot loop asks
# for its code). GCC gets O3 and contraction from per-function optimize attributes; clang
# has none, so:
# - the files holding hot loops are built at -O3 (after the build type's -O2, so it wins);
# - every C source is built -ffp-contract=off, ISO C's contraction as GCC applies it in
#   -std=c11 mode (clang's default "on" fuses within an expression in the FMA clones and
#   rounds differently from GCC); the acquisition files' -ffp-contract=fast
#   (acquire.cmake, a source property, comes later on the command line and wins), and
#   DYNEM__CONTRACT_FAST_HERE turns it on per function;
if(CMAKE_C_COMPILER_ID MATCHES "Clang")
  target_compile_options(dynem_objects PRIVATE $<$<COMPILE_LANGUAGE:C>:-ffp-contract=off>)
  # and every C target defined after this (test support, tests, CLI): the synthetic
  # scenes and the tests' plain references must round as under GCC, or on aarch64 (FMA
  # in the baseline) they fuse where the library does not (test_holes' walks, the
  # cross-architecture test's synthetic frames)
  add_compile_options($<$<COMPILE_LANGUAGE:C>:-ffp-contract=off>)
  set(DYNEM_HOT_LOOP_SOURCES acquire.c camera.c colour.c em_file.c envmap.c frame.c holes.c reliability.c
    sh_fill.c sh_project.c sh_unseen.c sh_update.c transfer.c translate.c)
  foreach(src ${DYNEM_HOT_LOOP_SOURCES})
    set_property(SOURCE ${CMAKE_SOURCE_DIR}/plugin/${src} APPEND PROPERTY COMPILE_OPTIONS -O3)
  endforeach()
  # reliability.c's 3×3 stencils: GVN's load PRE turns the neighbours' loads into
  # second-order recurrences, which LLVM 14's loop vectoriser refuses ("value that could
  # not be identified as reduction is used outside the loop"); without it flat_row
  # vectorises in every clone.
  set_property(SOURCE ${CMAKE_SOURCE_DIR}/plugin/reliability.c APPEND PROPERTY COMPILE_OPTIONS
    -mllvm -enable-load-pre=false)
endif()

# holes.c, every compiler and architecture: its sweeps must not fuse (the walks are
# compared bit for bit with a scalar reference). acquire.cmake's -ffp-contract=fast
# would fuse them where FMA is in the baseline (aarch64), and under clang a command
# line's -ffp-contract=fast fuses in the backend whatever a pragma says.
set_property(SOURCE ${CMAKE_SOURCE_DIR}/plugin/holes.c APPEND PROPERTY COMPILE_OPTIONS -ffp-contract=off)

# Sanitizer tree of the fast paths (make test-asan-fast): with DYNEM_SANITIZE, keeps the
# target_clones that plugin/fastpath.h otherwise drops under ASan, so ASan+UBSan check the
# clone this CPU's resolver picks (ifunc resolvers run at relocation, before the sanitizer
# runtime's init, but they are not instrumented: checked with GCC 12 and clang 14).
option(DYNEM_SANITIZE_FAST "With DYNEM_SANITIZE: keep the hot loops' x86-64 clones" OFF)
if(DYNEM_SANITIZE_FAST)
  if(NOT DYNEM_SANITIZE)
    message(FATAL_ERROR "DYNEM_SANITIZE_FAST=ON needs DYNEM_SANITIZE=ON")
  endif()
  target_compile_definitions(dynem_objects PRIVATE DYNEM_SANITIZE_CLONES=1)
endif()
