/* meshgen.c — procedural test meshes (see meshgen.h). Public API only: it links against
 * libdynem.so as any host does. */
#include "meshgen.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static _Thread_local char last_error[256];

const char* dynem__meshgen_last_error(void) { return last_error; }

/* meshgen's own refusal ("meshgen: KIND: WHAT"): the message for
 * dynem__meshgen_last_error and ctx's logger. */
static dynem_status refuse(dynem_context* ctx, dynem_status status, const char* kind, const char* what)
{
    snprintf(last_error, sizeof last_error, "meshgen: %s%s%s", kind ? kind : "", kind ? ": " : "", what);
    dynem_log(ctx, DYNEM_LOG_ERROR, last_error);
    return status;
}

typedef struct mesh_buf {
    float* p;
    uint32_t* t;
    uint32_t np, nt, cap_p, cap_t; /* nt counts indices */
    int oom;
} mesh_buf;

static uint32_t add_vertex(mesh_buf* m, float x, float y, float z)
{
    if (m->np == m->cap_p) {
        uint32_t cap = m->cap_p ? 2 * m->cap_p : 64;
        float* p = realloc(m->p, sizeof(float) * 3 * cap);
        if (!p) { m->oom = 1; return 0; }
        m->p = p, m->cap_p = cap;
    }
    m->p[3 * m->np] = x, m->p[3 * m->np + 1] = y, m->p[3 * m->np + 2] = z;
    return m->np++;
}

static void add_tri(mesh_buf* m, uint32_t a, uint32_t b, uint32_t c)
{
    if (m->nt + 3 > m->cap_t) {
        uint32_t cap = m->cap_t ? 2 * m->cap_t : 192;
        uint32_t* t = realloc(m->t, sizeof(uint32_t) * cap);
        if (!t) { m->oom = 1; return; }
        m->t = t, m->cap_t = cap;
    }
    m->t[m->nt++] = a, m->t[m->nt++] = b, m->t[m->nt++] = c;
}

/* midpoint cache for icosphere subdivision: key (min,max) -> new vertex */
static uint32_t midpoint(mesh_buf* m, uint64_t* keys, uint32_t* vals, uint32_t cap, uint32_t a, uint32_t b)
{
    uint64_t key = a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
    uint32_t h = (uint32_t)((key * 0x9E3779B97F4A7C15ull) >> 40) & (cap - 1);
    while (keys[h] != UINT64_MAX && keys[h] != key) h = (h + 1) & (cap - 1);
    if (keys[h] == key) return vals[h];
    float x = m->p[3 * a] + m->p[3 * b], y = m->p[3 * a + 1] + m->p[3 * b + 1], z = m->p[3 * a + 2] + m->p[3 * b + 2];
    float len = sqrtf(x * x + y * y + z * z);
    keys[h] = key;
    vals[h] = add_vertex(m, x / len, y / len, z / len);
    return vals[h];
}

static void icosphere(mesh_buf* m, int detail)
{
    const float t = 1.6180339887f;
    static const int f[20][3] = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8},
                                 {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
    float v[12][3] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                      {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    for (int i = 0; i < 12; ++i) {
        float l = sqrtf(v[i][0] * v[i][0] + v[i][1] * v[i][1] + v[i][2] * v[i][2]);
        add_vertex(m, v[i][0] / l, v[i][1] / l, v[i][2] / l);
    }
    for (int i = 0; i < 20; ++i) add_tri(m, f[i][0], f[i][1], f[i][2]);
    for (int s = 0; s < detail && !m->oom; ++s) {
        uint32_t cap = 16;
        while (cap < 4 * m->nt) cap *= 2;
        uint64_t* keys = malloc(sizeof(uint64_t) * cap);
        uint32_t* vals = malloc(sizeof(uint32_t) * cap);
        uint32_t* old = malloc(sizeof(uint32_t) * m->nt);
        if (!keys || !vals || !old) { free(keys), free(vals), free(old); m->oom = 1; return; }
        memset(keys, 0xFF, sizeof(uint64_t) * cap);
        uint32_t n = m->nt;
        memcpy(old, m->t, sizeof(uint32_t) * n);
        m->nt = 0;
        for (uint32_t i = 0; i < n; i += 3) {
            uint32_t a = old[i], b = old[i + 1], c = old[i + 2];
            uint32_t ab = midpoint(m, keys, vals, cap, a, b), bc = midpoint(m, keys, vals, cap, b, c),
                     ca = midpoint(m, keys, vals, cap, c, a);
            add_tri(m, a, ab, ca), add_tri(m, b, bc, ab), add_tri(m, c, ca, bc), add_tri(m, ab, bc, ca);
        }
        free(keys), free(vals), free(old);
    }
}

static void box(mesh_buf* m)
{
    for (int i = 0; i < 8; ++i) add_vertex(m, (i & 1) ? 1.f : -1.f, (i & 2) ? 2.f : 0.f, (i & 4) ? 1.f : -1.f);
    static const int q[6][4] = {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 5, 7, 3}};
    for (int i = 0; i < 6; ++i) add_tri(m, q[i][0], q[i][1], q[i][2]), add_tri(m, q[i][0], q[i][2], q[i][3]);
    /* the floor triangle, upward, at the centre of the floor */
    uint32_t a = add_vertex(m, -0.1f, 0, -0.1f), b = add_vertex(m, 0, 0, 0.1f), c = add_vertex(m, 0.1f, 0, -0.1f);
    add_tri(m, a, b, c);
}

static void disc(mesh_buf* m, int segments)
{
    float h = DYNEM_MESHGEN_DISC_HEIGHT;
    uint32_t centre = add_vertex(m, 0, h, 0), first = 0;
    for (int i = 0; i < segments; ++i) {
        float a = 2.0f * 3.14159265f * i / segments;
        uint32_t v = add_vertex(m, sinf(a), h, cosf(a));
        if (i == 0) first = v;
    }
    for (int i = 0; i < segments; ++i) {
        uint32_t v0 = first + i, v1 = first + (i + 1) % segments;
        add_tri(m, centre, v1, v0); /* faces -Y: towards the floor */
    }
    /* the leg: a thin vertical triangle from the floor to the disc */
    uint32_t a = add_vertex(m, -0.01f, h, 0), b = add_vertex(m, 0.01f, h, 0), c = add_vertex(m, 0, 0, 0);
    add_tri(m, a, b, c);
}

dynem_status dynem__meshgen(dynem_context* ctx, const char* kind, int detail, dynem_asset** out)
{
    if (!kind || !out) return refuse(ctx, DYNEM_ERROR_INVALID_ARGUMENT, kind, "NULL argument");
    mesh_buf m = {0};
    float* normals = NULL;
    if (!strcmp(kind, "sphere")) {
        icosphere(&m, detail > 0 ? (detail > 7 ? 7 : detail) : 3);
        if (!m.oom) {
            normals = malloc(sizeof(float) * 3 * m.np);
            if (normals) memcpy(normals, m.p, sizeof(float) * 3 * m.np);
            for (uint32_t i = 0; i < m.np; ++i) m.p[3 * i + 1] += 1.0f;
        }
    } else if (!strcmp(kind, "cavity")) {
        icosphere(&m, detail > 0 ? (detail > 6 ? 6 : detail) : 3);
        if (!m.oom) {
            /* drop the cap above y = 0.5 (polar angle 60°), normals inward */
            uint32_t w = 0;
            for (uint32_t i = 0; i < m.nt; i += 3) {
                float cy = (m.p[3 * m.t[i] + 1] + m.p[3 * m.t[i + 1] + 1] + m.p[3 * m.t[i + 2] + 1]) / 3;
                if (cy > 0.5f) continue;
                m.t[w++] = m.t[i], m.t[w++] = m.t[i + 1], m.t[w++] = m.t[i + 2];
            }
            m.nt = w;
            normals = malloc(sizeof(float) * 3 * m.np);
            if (normals)
                for (uint32_t i = 0; i < 3 * m.np; ++i) normals[i] = -m.p[i];
        }
    } else if (!strcmp(kind, "triangle")) {
        add_vertex(&m, -1, 0, -1), add_vertex(&m, 0, 0, 1), add_vertex(&m, 1, 0, -1);
        add_tri(&m, 0, 1, 2);
    } else if (!strcmp(kind, "box")) {
        box(&m);
    } else if (!strcmp(kind, "disc")) {
        disc(&m, detail > 2 ? detail : 64);
    } else {
        return refuse(ctx, DYNEM_ERROR_INVALID_ARGUMENT, kind, "unknown mesh (sphere, cavity, triangle, box, disc)");
    }
    dynem_status st = m.oom ? refuse(ctx, DYNEM_ERROR_OUT_OF_MEMORY, kind, "out of memory")
                            : dynem_asset_from_arrays(ctx, m.p, normals, m.np, m.t, m.nt, out);
    if (st != DYNEM_OK && !m.oom) snprintf(last_error, sizeof last_error, "%s", dynem_last_error()); /* logged already */
    free(m.p), free(m.t), free(normals);
    return st;
}
