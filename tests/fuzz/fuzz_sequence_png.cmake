# The tools' PNG readers (libpng) and their error helper.
target_sources(fuzz_sequence_png PRIVATE ${CMAKE_SOURCE_DIR}/tools/png_io.c ${CMAKE_SOURCE_DIR}/tools/frame_io.c)
target_include_directories(fuzz_sequence_png PRIVATE ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(fuzz_sequence_png PRIVATE PkgConfig::PNG)
