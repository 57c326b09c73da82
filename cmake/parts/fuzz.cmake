# Fuzz targets: tests/fuzz/fuzz_NAME.c|cpp, each one LLVMFuzzerTestOneInput (no main).
#   tests/fuzz/fuzz_NAME.cmake  optional: extra sources/libraries for that target
#   tests/fuzz/corpus/NAME/     seed inputs (tests/fuzz/make_corpus.sh), committed
#   tests/fuzz/regress/NAME/    every crash/leak/timeout input ever found, kept forever
#   tests/fuzz/NAME.dict        optional libFuzzer dictionary
#   tests/fuzz/NAME.options     optional extra libFuzzer flags for `make fuzz` (-max_len=...)
# A normal tree (GCC or clang, release or ASan+UBSan) links each target with
# tests/fuzz/replay_main.c and registers ctest fuzz_replay_NAME over its corpus and its
# regressions. -DDYNEM_FUZZ=ON (clang only; CMakeLists.txt instruments the library)
# links libFuzzer instead; `make fuzz` runs them (tests/fuzz/run_fuzz.sh).
file(GLOB DYNEM_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/fuzz/fuzz_*.c
  ${CMAKE_SOURCE_DIR}/tests/fuzz/fuzz_*.cpp)
# The tests' environment is set after the parts are included: the entries the replays need.
set(DYNEM_FUZZ_TEST_ENV
  "DYNEM_SOURCE_DIR=${CMAKE_SOURCE_DIR}"
  "LSAN_OPTIONS=suppressions=${CMAKE_SOURCE_DIR}/tests/lsan.supp:print_suppressions=0"
  "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
set(DYNEM_FUZZ_TARGETS)
enable_testing()
foreach(src ${DYNEM_FUZZ_SOURCES})
  get_filename_component(target ${src} NAME_WE)
  string(REGEX REPLACE "^fuzz_" "" fuzz_name ${target})
  set(fuzz_dir ${CMAKE_SOURCE_DIR}/tests/fuzz)
  set(replay_dirs ${fuzz_dir}/corpus/${fuzz_name})
  if(EXISTS ${fuzz_dir}/regress/${fuzz_name})
    list(APPEND replay_dirs ${fuzz_dir}/regress/${fuzz_name})
  endif()
  if(DYNEM_FUZZ)
    add_executable(${target} ${src})
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    add_test(NAME fuzz_replay_${fuzz_name} COMMAND ${target} -runs=0 ${replay_dirs}) # corpus only
  else()
    add_executable(${target} ${src} ${fuzz_dir}/replay_main.c)
    add_test(NAME fuzz_replay_${fuzz_name} COMMAND ${target} ${replay_dirs})
  endif()
  set_tests_properties(fuzz_replay_${fuzz_name} PROPERTIES ENVIRONMENT "${DYNEM_FUZZ_TEST_ENV}" TIMEOUT 300)
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin/fuzz)
  target_include_directories(${target} PRIVATE ${CMAKE_SOURCE_DIR}/plugin ${CMAKE_SOURCE_DIR}/tests
    ${fuzz_dir})
  target_link_libraries(${target} PRIVATE dynem_testsupport dynem_static)
  target_compile_definitions(${target} PRIVATE DYNEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  if(EXISTS ${fuzz_dir}/${target}.cmake)
    include(${fuzz_dir}/${target}.cmake) # extra sources / libraries for this target
  endif()
  list(APPEND DYNEM_FUZZ_TARGETS ${target})
endforeach()
# `cmake --build DIR --target fuzz_targets` builds every target and nothing else.
add_custom_target(fuzz_targets)
if(DYNEM_FUZZ_TARGETS)
  add_dependencies(fuzz_targets ${DYNEM_FUZZ_TARGETS})
endif()
