target_sources(test_frame_io PRIVATE ${CMAKE_SOURCE_DIR}/tools/frame_io.c ${CMAKE_SOURCE_DIR}/tools/png_io.c)
target_include_directories(test_frame_io PRIVATE ${CMAKE_SOURCE_DIR}/tools)
# libpng: the PNG readers and writers under test are the tools' (the library links none).
target_link_libraries(test_frame_io PRIVATE PkgConfig::PNG)
