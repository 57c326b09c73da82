# The 16-bit depth PNG reader under test is the tools' (tools/png_io.c, its error helper in
# frame_io.c; the library links no libpng).
target_sources(test_byte_order PRIVATE ${CMAKE_SOURCE_DIR}/tools/png_io.c ${CMAKE_SOURCE_DIR}/tools/frame_io.c)
target_include_directories(test_byte_order PRIVATE ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(test_byte_order PRIVATE PkgConfig::PNG)
