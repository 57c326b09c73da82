target_sources(test_frame_io PRIVATE ${CMAKE_SOURCE_DIR}/tools/frame_io.c ${CMAKE_SOURCE_DIR}/tools/png_io.c)
target_include_directories(test_frame_io PRIVATE ${CMAKE_SOURCE_DIR}/tools)
