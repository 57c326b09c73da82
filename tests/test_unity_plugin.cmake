# The Unity plugin test plays Unity against the shipped library: it links libdynem.so (not
# the static twin, so the dlopen'ed library and the session it lights are one copy) plus
# the EGL surfaceless harness (tools/headless_egl.c; GL entry points via eglGetProcAddress).
set_property(TARGET test_unity_plugin PROPERTY LINK_LIBRARIES
  dynem_testsupport dynem PkgConfig::CMOCKA PkgConfig::EGL PkgConfig::CGLM m)
target_sources(test_unity_plugin PRIVATE ${CMAKE_SOURCE_DIR}/tools/headless_egl.c ${CMAKE_SOURCE_DIR}/tools/headless_common.c)
target_include_directories(test_unity_plugin PRIVATE ${CMAKE_SOURCE_DIR}/tools)
