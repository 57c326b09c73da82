# EGL surfaceless harness (links libEGL only; GL entry points via eglGetProcAddress).
target_sources(test_render_egl PRIVATE ${CMAKE_SOURCE_DIR}/tools/headless_egl.c
  ${CMAKE_SOURCE_DIR}/tools/headless_common.c ${CMAKE_SOURCE_DIR}/tools/render_scene.c)
target_include_directories(test_render_egl PRIVATE ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(test_render_egl PRIVATE PkgConfig::EGL)
set_tests_properties(test_render_egl PROPERTIES SKIP_RETURN_CODE 77)
