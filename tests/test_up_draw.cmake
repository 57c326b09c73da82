# dynem_session_draw with desc.up on EGL surfaceless + GLES 3 (as test_session_draw.cmake).
target_sources(test_up_draw PRIVATE ${CMAKE_SOURCE_DIR}/tools/headless_egl.c ${CMAKE_SOURCE_DIR}/tools/headless_common.c)
target_include_directories(test_up_draw PRIVATE ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(test_up_draw PRIVATE PkgConfig::EGL)
