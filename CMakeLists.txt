cmake_minimum_required(VERSION 3.25)
project(dynem VERSION 0.1.0 LANGUAGES C CXX)

# ---------------------------------------------------------------------------
# Build layout: build/bin (CLI, tests), build/lib (libdynem.so).
# Sources are globbed by convention so each pipeline stage is one file:
#   plugin/*.c, plugin/*.cpp   -> libdynem (C11; C++17 only for the glTF import shim)
#   shaders/*.glsl             -> embedded into the library (generated dynem_shaders.c)
#   tools/*.c, bench/*.c       -> the `dynem` CLI (commands and benchmarks register
#                                 themselves, see tools/cli.h and bench/bench.h)
#   tests/test_*.c|cpp         -> one cmocka executable each, registered with ctest
#   tests/test_*.sh            -> shell tests, registered with ctest
# ---------------------------------------------------------------------------
set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_C_VISIBILITY_PRESET hidden)
set(CMAKE_CXX_VISIBILITY_PRESET hidden)
set(CMAKE_VISIBILITY_INLINES_HIDDEN ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(DYNEM_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
add_compile_options(-Wall -Wextra -D_GNU_SOURCE)
if(DYNEM_SANITIZE)
  # float-cast-overflow is not part of GCC's "undefined" group: float → int casts of
  # out-of-range values (pixel coordinates from wild points) must be caught too.
  add_compile_options(-fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined,float-cast-overflow)
endif()
option(DYNEM_TSAN "Build with ThreadSanitizer (the threaded tests: make test-tsan)" OFF)
if(DYNEM_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
# libFuzzer tree (make fuzz, clang only): everything instrumented for coverage, ASan and
# UBSan; the fuzz targets of cmake/parts/fuzz.cmake then link libFuzzer's main.
option(DYNEM_FUZZ "Build the fuzz targets with libFuzzer + ASan + UBSan (clang)" OFF)
if(DYNEM_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DYNEM_FUZZ=ON needs clang (CC=clang-14 CXX=clang++-14)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined,float-cast-overflow
                      -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined,float-cast-overflow)
endif()
# OFF = the runtime library an app ships: acquisition, SH, renderer, glTF import (Draco
# decode) and session, without Embree, the glTF writer or the Draco encoder; the bake
# entry points of dynem/bake.h return DYNEM_ERROR_UNSUPPORTED (plugin/bake_stubs.c).
# Only the library, its install rules and the test-support library are defined then:
# the CLI, the bench and the tests need the baker (make test-runtime checks this build).
# Platform defaults (cmake/platform.cmake, docs/PLATFORMS.md): bake OFF on Android and iOS,
# static on iOS (Unity's DllImport("__Internal")).
include(${CMAKE_SOURCE_DIR}/cmake/platform.cmake)
dynem_platform_defaults()
option(DYNEM_WITH_BAKE "Build the offline baker (Embree transfer, glTF writer, Draco encoder)" ${DYNEM_DEFAULT_WITH_BAKE})
# OFF = libdynem.a with the same public ABI (tests/test_static_build.sh, make test-static).
option(BUILD_SHARED_LIBS "Build libdynem as a shared library (OFF: a static libdynem.a)" ${DYNEM_DEFAULT_SHARED_LIBS})

include(GNUInstallDirs)
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(CGLM REQUIRED IMPORTED_TARGET cglm)
find_package(OpenEXR 3 REQUIRED CONFIG)
if(DYNEM_WITH_BAKE)
  find_package(embree 3 REQUIRED CONFIG)
endif()
find_package(draco REQUIRED CONFIG)
find_package(nlohmann_json 3 REQUIRED CONFIG)
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)
find_path(STB_INCLUDE_DIR stb_image.h PATH_SUFFIXES stb REQUIRED)

set(DYNEM_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Third-party test data (read-only)")

# --- shaders embedded at build time ----------------------------------------
file(GLOB DYNEM_SHADERS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/shaders/*.glsl)
set(DYNEM_SHADERS_C ${CMAKE_BINARY_DIR}/generated/dynem_shaders.c)
add_custom_command(
  OUTPUT ${DYNEM_SHADERS_C}
  COMMAND ${CMAKE_COMMAND} -DOUT=${DYNEM_SHADERS_C} "-DSHADERS=${DYNEM_SHADERS}"
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_shaders.cmake
  DEPENDS ${DYNEM_SHADERS} ${CMAKE_SOURCE_DIR}/cmake/embed_shaders.cmake
  COMMENT "Embedding GLSL ES shaders" VERBATIM)

# --- the library -------------------------------------------------------------
file(GLOB DYNEM_PLUGIN_SOURCES CONFIGURE_DEPENDS plugin/*.c plugin/*.cpp)
# The offline baker's files and their stand-in for a runtime build (DYNEM_WITH_BAKE).
set(DYNEM_BAKE_SOURCES ${CMAKE_SOURCE_DIR}/plugin/transfer.c ${CMAKE_SOURCE_DIR}/plugin/gltf_write.cpp
  ${CMAKE_SOURCE_DIR}/plugin/gltf_draco.cpp)
set(DYNEM_BAKE_STUB_SOURCES ${CMAKE_SOURCE_DIR}/plugin/bake_stubs.c)
if(DYNEM_WITH_BAKE)
  list(REMOVE_ITEM DYNEM_PLUGIN_SOURCES ${DYNEM_BAKE_STUB_SOURCES})
else()
  list(REMOVE_ITEM DYNEM_PLUGIN_SOURCES ${DYNEM_BAKE_SOURCES})
endif()
add_library(dynem_objects OBJECT ${DYNEM_PLUGIN_SOURCES} ${DYNEM_SHADERS_C})
target_include_directories(dynem_objects
  PUBLIC $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_SOURCE_DIR}/plugin ${TINYGLTF_INCLUDE_DIR} ${STB_INCLUDE_DIR})
# What the library's own sources use, all PRIVATE: the public headers include none of
# them. (Static consumers of dynem_static still link them: CMake keeps a static or object
# library's private dependencies on the link line.) cglm, nlohmann_json, tinygltf and
# stb are headers only; OpenEXRCore reads/writes EXR (em_file.c, image_io.c); Draco
# decodes in the importer (and encodes in the writer); Threads for the session worker
# and the bake. No libpng: the library writes no PNG (tools/png_io.c does).
# DYNEM_LINKED_LIBRARIES: those with code to link (a static libdynem.a carries them as its
# link-only interface; dynemConfig.cmake finds them, dynem.pc lists them in Libs.private).
set(DYNEM_LINKED_LIBRARIES OpenEXR::OpenEXRCore draco::draco Threads::Threads m)
if(DYNEM_WITH_BAKE)
  list(APPEND DYNEM_LINKED_LIBRARIES embree)
endif()
target_link_libraries(dynem_objects PRIVATE
  PkgConfig::CGLM nlohmann_json::nlohmann_json ${DYNEM_LINKED_LIBRARIES})
target_compile_definitions(dynem_objects PRIVATE DYNEM_BUILDING_LIBRARY=1)
# Per-stage compile options of the library's own sources (cmake/library/*.cmake), in
# every build, the runtime one included.
file(GLOB DYNEM_LIBRARY_PARTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/cmake/library/*.cmake)
foreach(part ${DYNEM_LIBRARY_PARTS})
  include(${part})
endforeach()

if(BUILD_SHARED_LIBS)
  add_library(dynem SHARED $<TARGET_OBJECTS:dynem_objects>)
  target_link_libraries(dynem PRIVATE dynem_objects)
else()
  # The same objects, Unity entry points included; no link to dynem_objects (it is not
  # installed): the dependencies go into the exported interface instead. C++ inside
  # (tinygltf, Draco): consumers link with the C++ runtime.
  add_library(dynem STATIC $<TARGET_OBJECTS:dynem_objects>)
  target_link_libraries(dynem PRIVATE ${DYNEM_LINKED_LIBRARIES})
  set_target_properties(dynem PROPERTIES LINKER_LANGUAGE CXX)
endif()
target_include_directories(dynem INTERFACE
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(dynem PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  LINK_DEPENDS ${CMAKE_SOURCE_DIR}/plugin/dynem.map)
# --as-needed: NEEDED lists only what the objects use, on any toolchain (Debian's GCC
# drops its implicit --as-needed under -fsanitize).
if(BUILD_SHARED_LIBS)
  target_link_options(dynem PRIVATE -Wl,--version-script=${CMAKE_SOURCE_DIR}/plugin/dynem.map -Wl,--no-undefined
    -Wl,--as-needed)
endif()

# Static twin: the tests link the same objects, internals included (the CLI and the
# bench link dynem: libdynem.so, or libdynem.a in a BUILD_SHARED_LIBS=OFF tree).
add_library(dynem_static STATIC $<TARGET_OBJECTS:dynem_objects>)
target_link_libraries(dynem_static PUBLIC dynem_objects)

# Test support (tests/support/): the synthetic room, procedural meshes and the
# independent camera/equirect oracle. Fixtures for tests, the bench and `dynem synth` /
# `dynem mesh`; never part of the shipped library. Public headers only (no plugin/
# include path): it calls the library as a host does, so whoever links it also links
# dynem (or dynem_static), and only one of them.
file(GLOB DYNEM_TESTSUPPORT_SOURCES CONFIGURE_DEPENDS tests/support/*.c)
add_library(dynem_testsupport STATIC ${DYNEM_TESTSUPPORT_SOURCES})
target_include_directories(dynem_testsupport PUBLIC ${CMAKE_SOURCE_DIR}/tests/support
  ${CMAKE_SOURCE_DIR}/include)
target_link_libraries(dynem_testsupport PUBLIC PkgConfig::CGLM m)
target_include_directories(dynem_testsupport PRIVATE ${STB_INCLUDE_DIR}) # scenes.c reads PNGs with stb_image

# --- install -------------------------------------------------------------------
install(TARGETS dynem EXPORT dynemTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/dynem DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT dynemTargets NAMESPACE dynem:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dynem)
include(CMakePackageConfigHelpers)
set(DYNEM_STATIC ON) # for dynemConfig.cmake: find the dependencies of libdynem.a
if(BUILD_SHARED_LIBS)
  set(DYNEM_STATIC OFF)
endif()
configure_package_config_file(cmake/dynemConfig.cmake.in ${CMAKE_BINARY_DIR}/dynemConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dynem)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/dynemConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/dynemConfig.cmake ${CMAKE_BINARY_DIR}/dynemConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dynem)
# Libs.private: what `pkg-config --static --libs dynem` adds for libdynem.a (the C++
# runtime too: tinygltf and Draco are C++).
set(DYNEM_PC_LIBS_PRIVATE "-lOpenEXRCore -ldraco")
if(DYNEM_WITH_BAKE)
  string(APPEND DYNEM_PC_LIBS_PRIVATE " -lembree3")
endif()
string(APPEND DYNEM_PC_LIBS_PRIVATE " -lstdc++ -lm -pthread")
configure_file(cmake/dynem.pc.in ${CMAKE_BINARY_DIR}/dynem.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/dynem.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

# A runtime build (DYNEM_WITH_BAKE=OFF) stops here: the CLI, the bench and the tests
# below need the baker, and their packages need not be installed.
if(NOT DYNEM_WITH_BAKE)
  return()
endif()
# What only the CLI and the tests use: GL stacks for headless rendering, PNG files,
# JSON, the test framework.
dynem_platform_gl() # dynem_platform::egl, ::gles (Linux: PkgConfig::EGL, ::GLES too)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
pkg_check_modules(CJSON REQUIRED IMPORTED_TARGET libcjson)

# --- the CLI -------------------------------------------------------------------
file(GLOB DYNEM_TOOL_SOURCES CONFIGURE_DEPENDS tools/*.c bench/*.c)
list(FILTER DYNEM_TOOL_SOURCES EXCLUDE REGEX ".*/tools/osmesa_[^/]*\\.c$")
# The CLI and the bench are clients of the shipped library: public headers only (no
# plugin/ include path), linked to libdynem.so (found through the build RPATH, which
# CMake sets to build/lib), plus the test-support fixtures (synthetic room, procedural
# meshes) and what the tools themselves call: cJSON, libpng (tools/png_io.c), cglm,
# Embree (the bare-loop baseline of bench/bench_bake.c), OpenEXRCore (the codec comparison of
# bench/bench_em_file.c) and the GL stack.
set(DYNEM_TOOL_LIBRARIES dynem_testsupport dynem PkgConfig::CJSON PkgConfig::PNG PkgConfig::CGLM embree
  OpenEXR::OpenEXRCore Threads::Threads m)
add_executable(dynem_cli ${DYNEM_TOOL_SOURCES})
set_target_properties(dynem_cli PROPERTIES OUTPUT_NAME dynem)
target_include_directories(dynem_cli PRIVATE ${CMAKE_SOURCE_DIR}/tools ${CMAKE_SOURCE_DIR}/bench)
target_link_libraries(dynem_cli PRIVATE ${DYNEM_TOOL_LIBRARIES} dynem_platform::egl dynem_platform::gles)
target_compile_definitions(dynem_cli PRIVATE DYNEM_DATA_DIR="${DYNEM_DATA_DIR}"
  DYNEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# Optional per-area CMake fragments (cmake/parts/*.cmake): extra binaries such as the
# OSMesa renderer, kept out of this file so stages can be added independently.
file(GLOB DYNEM_CMAKE_PARTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/cmake/parts/*.cmake)
foreach(part ${DYNEM_CMAKE_PARTS})
  include(${part})
endforeach()
# `cmake --install` puts the CLI (and its OSMesa twin, which `--gl osmesa` runs from the
# same directory) in bin/, finding the installed libdynem.so through $ORIGIN/../lib.
foreach(cli dynem_cli dynem_osmesa)
  if(TARGET ${cli})
    set_target_properties(${cli} PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
    install(TARGETS ${cli} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endif()
endforeach()

# --- tests ---------------------------------------------------------------------
enable_testing()
set(DYNEM_TEST_ENV
  "DYNEM_BIN=${CMAKE_BINARY_DIR}/bin"
  "DYNEM_BUILD_DIR=${CMAKE_BINARY_DIR}"
  "DYNEM_SOURCE_DIR=${CMAKE_SOURCE_DIR}"
  "DYNEM_DATA_DIR=${DYNEM_DATA_DIR}"
  "DYNEM_SANITIZE=$<BOOL:${DYNEM_SANITIZE}>"
  "LSAN_OPTIONS=suppressions=${CMAKE_SOURCE_DIR}/tests/lsan.supp:print_suppressions=0"
  "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1"
  "TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1:suppressions=${CMAKE_SOURCE_DIR}/tests/tsan.supp")
# test_cross_arch compares a cross build's EM, SH and transfer with the x86-64 GCC
# release tree's (build/, which writes the reference when it runs the same test). Not by
# default in the native trees: a build whose acquisition does not fuse multiply-adds
# (the sanitizer trees run the baseline, not the FMA clones) differs by ~1e-4 (docs/ARM64.md).
set(DYNEM_CROSS_ARCH_REF_FILE "" CACHE FILEPATH
  "test_cross_arch's reference results (empty: build/cross_arch.txt in a cross build, none otherwise)")
set(cross_arch_ref "${DYNEM_CROSS_ARCH_REF_FILE}")
if(NOT cross_arch_ref AND CMAKE_CROSSCOMPILING)
  set(cross_arch_ref "${CMAKE_SOURCE_DIR}/build/cross_arch.txt")
endif()
list(APPEND DYNEM_TEST_ENV "DYNEM_CROSS_ARCH_REF=${cross_arch_ref}")
if(CMAKE_CROSSCOMPILING AND CMAKE_CROSSCOMPILING_EMULATOR)
  include(${CMAKE_SOURCE_DIR}/cmake/toolchains/cross-test-env.cmake) # tests run emulated
endif()
file(GLOB DYNEM_C_TESTS CONFIGURE_DEPENDS tests/test_*.c tests/test_*.cpp)
foreach(src ${DYNEM_C_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/plugin ${CMAKE_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE dynem_testsupport dynem_static PkgConfig::CMOCKA PkgConfig::CJSON)
  target_compile_options(${name} PRIVATE ${DYNEM_TEST_COMPILE_OPTIONS}) # a toolchain's (cmake/toolchains/)
  target_compile_definitions(${name} PRIVATE DYNEM_DATA_DIR="${DYNEM_DATA_DIR}"
    DYNEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}" DYNEM_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  add_test(NAME ${name} COMMAND ${name})
  # exit 77 = skipped (a test whose whole subject is absent, e.g. ../shared/data)
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${DYNEM_TEST_ENV}" SKIP_RETURN_CODE 77)
  set(part_file ${CMAKE_SOURCE_DIR}/tests/${name}.cmake)
  if(EXISTS ${part_file})
    include(${part_file}) # extra libraries for this test (e.g. EGL, OSMesa)
  endif()
endforeach()
file(GLOB DYNEM_SH_TESTS CONFIGURE_DEPENDS tests/test_*.sh)
foreach(src ${DYNEM_SH_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME ${name} COMMAND bash ${src})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${DYNEM_TEST_ENV}" SKIP_RETURN_CODE 77)
endforeach()
# Their subject is libdynem.so (its exports, dlopen from Unity and Mono, the installed
# shared library): not run in a static tree, where tests/test_static_build.sh checks
# libdynem.a's exports, install and statically linked hosts instead.
if(NOT BUILD_SHARED_LIBS)
  set_tests_properties(test_exports test_install test_unity_plugin test_csharp_binding PROPERTIES DISABLED TRUE)
endif()
