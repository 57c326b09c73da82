# dynem_sh_json_read lives in tools/render_tool.c (with the procedural assets of
# render_scene.c); frame_io.c has the tools' error helper, json_depth.c the nesting bound.
target_sources(fuzz_sh_json PRIVATE ${CMAKE_SOURCE_DIR}/tools/render_tool.c ${CMAKE_SOURCE_DIR}/tools/render_scene.c
  ${CMAKE_SOURCE_DIR}/tools/frame_io.c ${CMAKE_SOURCE_DIR}/tools/png_io.c ${CMAKE_SOURCE_DIR}/tools/json_depth.c)
target_include_directories(fuzz_sh_json PRIVATE ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(fuzz_sh_json PRIVATE PkgConfig::PNG PkgConfig::CJSON)
