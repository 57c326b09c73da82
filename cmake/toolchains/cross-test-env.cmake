# The test environment of a cross build whose tests run under an emulator
# (CMAKE_CROSSCOMPILING_EMULATOR, e.g. qemu-aarch64 from aarch64-linux-gnu-*.cmake);
# included by CMakeLists.txt, which defines DYNEM_TEST_ENV first.
# - ctest runs the test executables through the emulator by itself.
# - The shell tests run the CLI as $DYNEM_BIN/dynem: with no binfmt_misc (containers, CI)
#   the host cannot exec an arm64 program, so DYNEM_BIN names a folder of wrappers that
#   run bin/'s programs through the emulator. (The CLI's own exec of dynem-osmesa for
#   `--gl osmesa` has no such wrapper: under qemu-user that exec fails, docs/ARM64.md.)
# - DYNEM_EMULATOR tells a test that it runs emulated: the tests that must run host tools
#   on target binaries (compilers, readelf on the wrappers) skip with a message.
set(DYNEM_EMULATED_BIN ${CMAKE_BINARY_DIR}/emulated-bin)
list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " DYNEM_EMULATOR_COMMAND)
foreach(program dynem dynem-osmesa)
  file(WRITE ${DYNEM_EMULATED_BIN}/${program}
    "#!/bin/sh\nexec ${DYNEM_EMULATOR_COMMAND} \"${CMAKE_BINARY_DIR}/bin/${program}\" \"$@\"\n")
  file(CHMOD ${DYNEM_EMULATED_BIN}/${program} PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE
    GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
endforeach()
list(FILTER DYNEM_TEST_ENV EXCLUDE REGEX "^DYNEM_BIN=")
list(APPEND DYNEM_TEST_ENV "DYNEM_BIN=${DYNEM_EMULATED_BIN}" "DYNEM_EMULATOR=${DYNEM_EMULATOR_COMMAND}")
