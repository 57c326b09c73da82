# tools/placement.c (the maths under test) and tools/render_scene.c (analytic transfer
# for the reference shading).
target_sources(test_placement PRIVATE ${CMAKE_SOURCE_DIR}/tools/placement.c ${CMAKE_SOURCE_DIR}/tools/render_scene.c)
target_include_directories(test_placement PRIVATE ${CMAKE_SOURCE_DIR}/tools)
