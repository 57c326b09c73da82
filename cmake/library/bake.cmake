# Transfer bake (plugin/transfer.c): the ray-direction generator is one plain loop that
# GCC vectorises (directions_block); its sqrtf only vectorises without errno and its
# selects only if-convert without -ftrapping-math. Neither flag changes a result: no code
# here reads errno or uses FP traps, and contraction stays off (ISO C), so every CPU path
# gives the same rays.
set_source_files_properties(${CMAKE_SOURCE_DIR}/plugin/transfer.c
  PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
