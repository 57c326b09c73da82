# Acquisition stages (plugin/frame.c, camera.c, envmap.c, ...): their per-pixel loops are written
# branch-free so the compiler vectorises them (functions marked DYNEM__VECTOR_LOOP, fastpath.h). sqrtf
# only vectorises without errno (-fno-math-errno; the function attribute cannot set it)
# and selects of FP results only if-convert without -ftrapping-math (no FP traps used);
# no code here reads errno after maths. -ffp-contract=fast (GCC's default outside ISO C
# mode): fused multiply-adds in the FMA clones, −0.09 ms on acquire.frame; the results
# differ from the separate rounding only in the last bits.
set_source_files_properties(
  ${CMAKE_SOURCE_DIR}/plugin/frame.c ${CMAKE_SOURCE_DIR}/plugin/camera.c ${CMAKE_SOURCE_DIR}/plugin/envmap.c
  ${CMAKE_SOURCE_DIR}/plugin/colour.c ${CMAKE_SOURCE_DIR}/plugin/reliability.c
  ${CMAKE_SOURCE_DIR}/plugin/holes.c ${CMAKE_SOURCE_DIR}/plugin/acquire.c
  PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math;-ffp-contract=fast")
