# Allocation-failure injection (tests/support/fail_alloc.h): the malloc family of this
# executable's objects, dynem_static's included, goes through __wrap_* (tests/support/
# fail_alloc.cpp, which also replaces operator new / delete). The library itself is
# never built or linked this way.
target_sources(test_api_misuse_alloc PRIVATE ${CMAKE_SOURCE_DIR}/tests/support/fail_alloc.cpp)
target_include_directories(test_api_misuse_alloc PRIVATE ${CMAKE_SOURCE_DIR}/tests/support)
target_link_options(test_api_misuse_alloc PRIVATE
  -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free,--wrap=aligned_alloc,--wrap=posix_memalign)
# Embree leaks its own objects when an allocation fails inside it: this test's own
# LeakSanitizer suppressions (tests/lsan.supp plus libembree3).
set_tests_properties(test_api_misuse_alloc PROPERTIES ENVIRONMENT
  "${DYNEM_TEST_ENV};LSAN_OPTIONS=suppressions=${CMAKE_SOURCE_DIR}/tests/test_api_misuse_alloc.supp:print_suppressions=0")
