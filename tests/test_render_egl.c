/* test_render_egl.c — the renderer's tests on EGL surfaceless + GLES 3 (llvmpipe). */
#include "render_cases.h"
