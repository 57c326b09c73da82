# OSMesa harness (links libOSMesa only: never together with libGLESv2/libEGL).
target_sources(test_render_osmesa PRIVATE ${CMAKE_SOURCE_DIR}/tools/osmesa_headless.c
  ${CMAKE_SOURCE_DIR}/tools/headless_common.c ${CMAKE_SOURCE_DIR}/tools/render_scene.c)
target_include_directories(test_render_osmesa PRIVATE ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(test_render_osmesa PRIVATE PkgConfig::OSMESA)
set_tests_properties(test_render_osmesa PROPERTIES SKIP_RETURN_CODE 77)
