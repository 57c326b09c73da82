target_sources(test_tum_assoc PRIVATE ${CMAKE_SOURCE_DIR}/tools/tum_assoc.c)
target_include_directories(test_tum_assoc PRIVATE ${CMAKE_SOURCE_DIR}/tools)
