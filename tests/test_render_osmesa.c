/* test_render_osmesa.c — the renderer's tests on OSMesa (desktop GL 4.5 core). */
#include "render_cases.h"
