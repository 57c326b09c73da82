/*
 * dynem/render.h — the OpenGL ES 3.0 renderer: an object lit by SH lighting through its
 * baked per-vertex transfer, tinted by the inverse colour correction, with a soft shadow
 * plane, composited over the camera image (paper §7).
 *
 * USE (the host's GL context current on the calling thread for every step)
 *   1. dynem_renderer_create(ctx, &(dynem_renderer_desc){.get_proc_address = loader},
 *      &renderer);
 *   2. dynem_render_asset_load(renderer, &(dynem_render_asset_desc){.path =
 *      "model.baked.glb"}, &asset);              (a file made by dynem bake, bake.h)
 *   3. per frame: fill a dynem_render_frame_desc (the colour frame's dynem_camera or the
 *      engine's view and projection matrices, optional background image, SH radiance from
 *      sh.h, the acquirer's dynem_colour_correction, model matrix) and call
 *      dynem_render_asset_draw(renderer, asset, &frame) — or let the session fill the
 *      lighting: dynem_session_draw (session.h);
 *   4. dynem_render_asset_destroy(asset); dynem_renderer_destroy(renderer);
 * Meshes and planes can also be made from arrays (dynem_render_mesh_create,
 * dynem_render_plane_create) and drawn with dynem_render_frame. How the pieces fit and
 * how they are tested: docs/RENDERER.md.
 *
 * CONTRACT
 * - GL: OpenGL ES 3.0 core, no extension (desktop GL ≥ 4.3 core also works: the shaders
 *   are `#version 300 es`). The library links no GL library: it resolves every GL entry
 *   point through the host's `get_proc_address` (eglGetProcAddress, OSMesaGetProcAddress,
 *   the engine's loader). Every renderer call needs the host's GL context current on the
 *   calling thread — the one the renderer was created with (objects are not shared).
 *   With no current context the calls fail with DYNEM_ERROR_GL and touch nothing.
 * - GL state: each call saves the state it touches and restores it before returning
 *   (program, VAO, array buffer, active texture and the 2D texture and sampler bindings
 *   of units 0-1, pixel-unpack state and buffer, viewport, scissor box, clear
 *   colour/depth, depth func/mask, colour mask, blend funcs/equations, cull face and
 *   front face, and the enables DEPTH_TEST, BLEND, CULL_FACE, SCISSOR_TEST, STENCIL_TEST,
 *   POLYGON_OFFSET_FILL, SAMPLE_ALPHA_TO_COVERAGE, SAMPLE_COVERAGE, RASTERIZER_DISCARD,
 *   DITHER; on desktop GL also FRAMEBUFFER_SRGB, PRIMITIVE_RESTART and the polygon mode).
 *   Frames draw with all those enables off except what they set themselves (depth test;
 *   blending for the plane), with glCullFace(GL_BACK) and glFrontFace(GL_CCW): no culling,
 *   whatever the host left (an engine may leave GL_CULL_FACE on with GL_FRONT or GL_CW).
 *   Draws go to the framebuffer bound by the host. GL error flags raised before the call
 *   are consumed (glGetError) and logged at DEBUG level.
 * - Shading (linear, reference colour space): outgoing radiance
 *   = albedo · Σ_lm T_lm L'_lm, T = the mesh's per-vertex transfer (object space, index
 *   l(l+1)+m, normalised as the baker writes it: an unoccluded vertex under constant
 *   radiance 1 gives albedo), L' = the world-space SH lighting rotated into the object's
 *   frame by the transpose of the model matrix's rotation (dynem_sh_rotate, sh.h: exact
 *   Ivanic–Ruedenberg recurrence in double, every band count up to 16). Then the inverse of
 *   the colour correction (correction.inverse, as the acquirer computed it), so the object
 *   matches the live camera's exposure and white balance, then sRGB encoding (the shader
 *   writes encoded values; do not enable an sRGB framebuffer).
 * - Shadow plane: colour `shadow_color` (sRGB-encoded when written) with alpha =
 *   opacity · fade · (1 − E_with / E_without), E = Rec.709 luminance of Σ T L, fade = the
 *   per-vertex border fade (dynem_render_plane_desc.edge_fade), blended
 *   (SRC_ALPHA, ONE_MINUS_SRC_ALPHA) over what is below, destination alpha kept.
 * - Band variants: the object is shaded with min(lighting bands, mesh bands, shade_bands)
 *   bands, each count with its own shader variant that reads only the attributes it needs.
 * - Camera (OpenCV pinhole): a camera-space point (x right, y down, z forward, metres)
 *   lands at pixel u = fx·x/z + cx, v = fy·y/z + cy, pixel centres at integer u, v, (0, 0)
 *   the centre of the top-left pixel. dynem_render_projection() gives the GL matrix;
 *   the image appears upright in the viewport (top row at the top of the viewport).
 *   Engine cameras pass their own view and projection matrices instead (frame desc).
 *
 * LIMITS: meshes at most 2^26 vertices and 2^28 indices (DYNEM_ERROR_OVERFLOW before any
 * GL buffer is made); assets through dynem_render_asset_load: dynem/asset.h's LIMITS; mesh
 * transfer ≤ DYNEM_RENDER_MAX_MESH_BANDS bands, plane ≤ DYNEM_RENDER_MAX_PLANE_BANDS.
 */
#ifndef DYNEM_RENDER_H
#define DYNEM_RENDER_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Largest band counts a mesh can carry within 16 vertex attributes: the object uses
 * position, texcoord and ceil(B²/4) vec4s (B ≤ 7); the plane uses position and two sets
 * of ceil(B²/4) vec4s (B ≤ 5). */
#define DYNEM_RENDER_MAX_MESH_BANDS 7
#define DYNEM_RENDER_MAX_PLANE_BANDS 5

typedef void (*dynem_gl_proc)(void);
/* Returns the GL entry point `name` ("glCreateShader", ...), NULL if absent. */
typedef dynem_gl_proc (*dynem_gl_loader_fn)(const char* name, void* user_data);
/* Optional shader source override (hot reload, tests): returns the text of shaders/NAME
 * or NULL to keep the embedded one. */
typedef const char* (*dynem_shader_source_fn)(const char* name, void* user_data);

typedef struct dynem_renderer_desc {
    uint32_t struct_size;               /* 0 or sizeof(dynem_renderer_desc) */
    dynem_gl_loader_fn get_proc_address; /* required */
    void* loader_user_data;
    dynem_shader_source_fn shader_source; /* NULL: embedded shaders */
    void* shader_user_data;
} dynem_renderer_desc;

typedef struct dynem_renderer dynem_renderer;
typedef struct dynem_render_mesh dynem_render_mesh;
typedef struct dynem_render_plane dynem_render_plane;

/* Needs the GL context current; compiles the background and shadow-plane programs
 * (object variants are compiled on first use; shader errors carry the GLSL log). */
DYNEM_API dynem_status dynem_renderer_create(dynem_context* ctx, const dynem_renderer_desc* desc,
                                             dynem_renderer** out_renderer);
/* Needs the same GL context current. Destroy meshes and planes first. */
DYNEM_API void dynem_renderer_destroy(dynem_renderer* renderer);
/* GL_RENDERER / GL_VERSION strings seen at creation (static storage of the renderer). */
DYNEM_API const char* dynem_renderer_gl_info(const dynem_renderer* renderer);

typedef struct dynem_render_mesh_desc {
    uint32_t struct_size;          /* 0 or sizeof(dynem_render_mesh_desc) */
    uint32_t vertex_count;
    const float* positions;        /* 3 per vertex, object space, required */
    const float* normals;          /* 3 per vertex; needed only by cosine_fallback */
    const float* texcoords;        /* 2 per vertex (glTF: v = 0 at the image's top row); optional */
    uint32_t index_count;          /* multiple of 3; 0 = non-indexed triangles */
    const uint32_t* indices;
    int transfer_bands;            /* 1..DYNEM_RENDER_MAX_MESH_BANDS; 0 = no transfer */
    const float* transfer;         /* vertex_count × transfer_stride floats, coefficients first */
    uint32_t transfer_stride;      /* floats per vertex; 0 = bands² (the baked _DYNEM_T* VEC4s: 4·ceil(B²/4)) */
    int cosine_fallback;           /* no transfer: shade unshadowed (clamped cosine of the
                                      normal, 3 bands) instead of failing */
    float base_color_factor[4];    /* linear RGBA; all zero = (1, 1, 1, 1) */
    const uint8_t* base_color_rgba8; /* sRGB RGBA8, row 0 = v 0; optional (needs texcoords) */
    uint32_t base_color_width, base_color_height;
} dynem_render_mesh_desc;

DYNEM_API dynem_status dynem_render_mesh_create(dynem_renderer* renderer, const dynem_render_mesh_desc* desc,
                                                dynem_render_mesh** out_mesh);
DYNEM_API void dynem_render_mesh_destroy(dynem_render_mesh* mesh);
/* Bands of transfer the mesh carries (3 for the cosine fallback). */
DYNEM_API int dynem_render_mesh_bands(const dynem_render_mesh* mesh);

typedef struct dynem_render_plane_desc {
    uint32_t struct_size;          /* 0 or sizeof(dynem_render_plane_desc) */
    uint32_t vertex_count;
    const float* positions;        /* 3 per vertex, object space (same frame as the mesh) */
    uint32_t index_count;          /* multiple of 3; 0 = non-indexed */
    const uint32_t* indices;
    int transfer_bands;            /* 1..DYNEM_RENDER_MAX_PLANE_BANDS, required */
    const float* transfer_with;    /* with the object present (visibility), vertex_count × stride */
    const float* transfer_without; /* object absent (cosine only) */
    uint32_t transfer_stride;      /* floats per vertex; 0 = bands² */
    float edge_fade;               /* alpha fades to 0 towards the footprint's border over this
                                      fraction of its half-size (smoothstep), so a plane that
                                      is still slightly occluded at its edge shows no border;
                                      0 = 0.25, negative = no fade */
} dynem_render_plane_desc;

DYNEM_API dynem_status dynem_render_plane_create(dynem_renderer* renderer, const dynem_render_plane_desc* desc,
                                                 dynem_render_plane** out_plane);
DYNEM_API void dynem_render_plane_destroy(dynem_render_plane* plane);

/* The GL clip-from-camera matrix (column-major) of a pinhole camera (dynem_camera,
 * dynem/dynem.h: fx, fy, cx, cy, width W, height H; distortion is ignored) for
 * camera-space points in OpenCV axes, with near n and far f (metres, 0 < n < f; 0 = 0.05
 * and 100, as in the frame desc):
 *   clip = ( 2fx/W·x + (2(cx+½)/W − 1)·z,
 *           −2fy/H·y + (1 − 2(cy+½)/H)·z,
 *            (f+n)/(f−n)·z − 2fn/(f−n),
 *            z )
 * so NDC x = 2(u+½)/W − 1, NDC y = 1 − 2(v+½)/H, depth −1 at near, +1 at far. */
DYNEM_API dynem_status dynem_render_projection(const dynem_camera* camera, float near_plane, float far_plane,
                                               float out_clip_from_camera[16]);

typedef struct dynem_render_frame_desc {
    uint32_t struct_size;          /* 0 or sizeof(dynem_render_frame_desc) */
    /* Camera, one of two ways:
     * - pinhole (projection all zero): the colour frame's camera (dynem_camera; pose all
     *   zero = identity; distortion ignored: the image is drawn as is), near/far planes;
     * - engine matrices (projection not all zero): view = world → eye and projection =
     *   eye → clip, GL conventions (eye space x right, y up, looking down −z; clip z in
     *   [−w, w]), column-major, as Unity's Camera.worldToCameraMatrix / projectionMatrix
     *   give them. camera.width/height then only size the default viewport. */
    dynem_camera camera;
    float near_plane, far_plane;   /* pinhole: metres; 0 = 0.05 and 100 */
    float view[16];                /* engine: world → eye; all zero = identity */
    float projection[16];          /* engine: eye → clip; all zero = use the pinhole camera */
    int32_t viewport[4];           /* x, y, w, h in the bound framebuffer; all zero = (0, 0, W, H) */
    int clear;                     /* clear colour (to black) and depth in the viewport first */
    /* Background (optional: engines draw their own): the camera image, sRGB RGBA8, row 0 =
     * top, stretched over the viewport. NULL = none. */
    const uint8_t* background_rgba8;
    uint32_t background_width, background_height;
    /* Lighting: world frame, linear, reference colour space. */
    int sh_bands;                  /* 1..16 */
    const float (*sh)[3];          /* sh_bands² RGB triples (dynem/sh.h layout) */
    int shade_bands;               /* 0 = all the mesh and lighting allow; fewer = cheaper variant */
    dynem_colour_correction correction; /* the acquirer's (or the session's) value as is: the
                                      object is tinted by correction.inverse (reference →
                                      current camera); all zero = identity */
    /* The object and its shadow plane (either may be NULL), placed by one model matrix. */
    const dynem_render_mesh* mesh;
    const dynem_render_plane* plane;
    float model[16];               /* object-to-world, rigid (+ uniform scale); all zero = identity */
    float shadow_color[3];         /* linear; all zero = 0.05 grey */
    float shadow_opacity;          /* 0 = 1 */
} dynem_render_frame_desc;

/* ---- assets: a baked glTF as render meshes + shadow plane ---------------------------
 * dynem_render_asset_load reads a baked .glb/.gltf through the importer (dynem/asset.h):
 * one render mesh per glTF primitive (its base colour factor and PNG/JPEG base colour
 * texture), transfer from the _DYNEM_T* attributes (assets with more than 7 bands shade
 * with the first 7), the _DYNEM_PLANE shadow plane (first 5 bands). An asset without
 * transfer fails (DYNEM_ERROR_FORMAT) unless cosine_fallback. Builds without the
 * importer return DYNEM_ERROR_UNSUPPORTED. */
typedef struct dynem_render_asset dynem_render_asset;

typedef struct dynem_render_asset_desc {
    uint32_t struct_size;          /* 0 or sizeof(dynem_render_asset_desc) */
    const char* path;
    int cosine_fallback;           /* no transfer: unshadowed cosine shading instead of failing */
} dynem_render_asset_desc;

typedef struct dynem_render_asset_info {
    int mesh_count, bands, has_plane;
    uint32_t vertex_count;
    float bounds_min[3], bounds_max[3]; /* object space */
} dynem_render_asset_info;

DYNEM_API dynem_status dynem_render_asset_load(dynem_renderer* renderer, const dynem_render_asset_desc* desc,
                                               dynem_render_asset** out_asset);
/* Wraps meshes (count ≥ 1) and an optional plane made by this renderer; on success the
 * asset owns them (dynem_render_asset_destroy destroys them). */
DYNEM_API dynem_status dynem_render_asset_from_meshes(dynem_renderer* renderer, dynem_render_mesh* const* meshes,
                                                      int count, dynem_render_plane* plane,
                                                      dynem_render_asset** out_asset);
DYNEM_API dynem_status dynem_render_asset_get_info(const dynem_render_asset* asset, dynem_render_asset_info* out);
/* dynem_render_frame for every mesh of the asset (desc's mesh and plane are replaced by the
 * asset's; clear, background and plane on the first draw only). */
DYNEM_API dynem_status dynem_render_asset_draw(dynem_renderer* renderer, const dynem_render_asset* asset,
                                               const dynem_render_frame_desc* desc);
DYNEM_API void dynem_render_asset_destroy(dynem_render_asset* asset);

/* Draws one frame into the bound framebuffer: background, shadow plane, object. */
DYNEM_API dynem_status dynem_render_frame(dynem_renderer* renderer, const dynem_render_frame_desc* desc);

#ifdef __cplusplus
}
#endif

#endif
