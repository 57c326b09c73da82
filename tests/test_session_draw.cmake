# dynem_session_draw on EGL surfaceless + GLES 3 (tools/headless_egl.c; links libEGL only,
# GL entry points via eglGetProcAddress).
target_sources(test_session_draw PRIVATE ${CMAKE_SOURCE_DIR}/tools/headless_egl.c ${CMAKE_SOURCE_DIR}/tools/headless_common.c)
target_include_directories(test_session_draw PRIVATE ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(test_session_draw PRIVATE PkgConfig::EGL)
