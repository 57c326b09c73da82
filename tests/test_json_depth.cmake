# test_json_depth.c tests a tools/ helper (the CLI's JSON nesting bound).
target_sources(test_json_depth PRIVATE ${CMAKE_SOURCE_DIR}/tools/json_depth.c)
target_include_directories(test_json_depth PRIVATE ${CMAKE_SOURCE_DIR}/tools)
