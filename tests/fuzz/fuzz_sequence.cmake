# fuzz_sequence.c includes tools/cmd_replay.c (its static readers, without the command):
# the tools' PNG, JSON-depth, TUM-association and error helpers it calls, libpng, cJSON.
target_sources(fuzz_sequence PRIVATE ${CMAKE_SOURCE_DIR}/tools/frame_io.c ${CMAKE_SOURCE_DIR}/tools/png_io.c
  ${CMAKE_SOURCE_DIR}/tools/tum_assoc.c ${CMAKE_SOURCE_DIR}/tools/json_depth.c)
target_include_directories(fuzz_sequence PRIVATE ${CMAKE_SOURCE_DIR}/tools ${CMAKE_SOURCE_DIR}/bench)
target_link_libraries(fuzz_sequence PRIVATE PkgConfig::PNG PkgConfig::CJSON)
