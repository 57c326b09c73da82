# dynem-osmesa: the same CLI with the OSMesa headless backend (tools/osmesa_headless.c)
# instead of EGL (tools/headless_egl.c). `dynem CMD ... --gl osmesa` execs it. It links
# libOSMesa and no EGL/GLES library: the two GL stacks never share a process.
set(DYNEM_OSMESA_SOURCES ${DYNEM_TOOL_SOURCES})
list(FILTER DYNEM_OSMESA_SOURCES EXCLUDE REGEX ".*/tools/headless_egl\\.c$")
list(APPEND DYNEM_OSMESA_SOURCES ${CMAKE_SOURCE_DIR}/tools/osmesa_headless.c)
add_executable(dynem_osmesa ${DYNEM_OSMESA_SOURCES})
set_target_properties(dynem_osmesa PROPERTIES OUTPUT_NAME dynem-osmesa)
target_include_directories(dynem_osmesa PRIVATE ${CMAKE_SOURCE_DIR}/tools ${CMAKE_SOURCE_DIR}/bench)
target_link_libraries(dynem_osmesa PRIVATE ${DYNEM_TOOL_LIBRARIES} PkgConfig::OSMESA)
target_compile_definitions(dynem_osmesa PRIVATE DYNEM_DATA_DIR="${DYNEM_DATA_DIR}"
  DYNEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
