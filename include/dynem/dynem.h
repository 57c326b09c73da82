/*
 * dynem.h — the core of the dynem C ABI: context, status codes, logging, version.
 *
 * dynem builds an RGB-D environment map (EM) from depth + colour frames and device
 * poses, computes spherical-harmonic (SH) lighting from it, and renders virtual objects
 * lit by it (Monroy, Hudon & Smolic, VMV 2018). This header is the root; each stage
 * has its own header beside it (dynem/sh.h, dynem/acquire.h, ...) that includes this one.
 *
 * USE
 *   1. dynem_context_create(&(dynem_context_desc){.logger = {my_log, my_data}}, &ctx);
 *      (desc may be NULL: no logging)
 *   2. create the stage objects from it: dynem_acquirer_create (acquire.h),
 *      dynem_renderer_create (render.h), ...; check every dynem_status, and on failure
 *      read dynem_last_error() (or the log callback);
 *   3. destroy the stage objects, then dynem_context_destroy(ctx).
 * The stages: acquire.h (frames → EM), sh.h (EM → SH lighting), image.h (HDR files),
 * asset.h + bake.h (offline glTF transfer bake), render.h (GLES renderer), session.h (the
 * pipeline as one object), engine.h (engine and AR SDK conventions), unity.h (Unity
 * native rendering plugin). How each works:
 * docs/ACQUISITION.md, docs/SH.md, docs/BAKE.md, docs/RENDERER.md.
 *
 * CONTRACT
 * - Every struct passed in is a "desc": zero-initialise it ({0}); a zero field means the
 *   documented default (the paper's value). Structs that may grow start with a
 *   `uint32_t struct_size` field; set it to sizeof(the struct) or leave it 0 (= the size
 *   this header declares). A size larger than the library knows is rejected; a smaller
 *   one (an older header's struct) is read only up to that size, and the fields past it
 *   take their defaults.
 * - Every fallible call returns dynem_status. On failure the library's state is
 *   unchanged, a message is available from dynem_last_error() (per thread) and is
 *   sent to the context's log callback (level DYNEM_LOG_ERROR).
 * - Lifetimes are explicit: what dynem_X_create() makes, dynem_X_destroy() frees.
 *   destroy(NULL) is a no-op. Objects created from a context must be destroyed before it.
 * - Threads: a context and the objects made from it may be used from any thread, but by
 *   one thread at a time (the host serialises calls). Distinct contexts are fully
 *   independent. Functions without a context argument (maths, file readers) are
 *   reentrant. The log callback runs on the thread that made the failing call and must
 *   not call back into the same context. Exceptions document their own threads:
 *   dynem_session (dynem/session.h) owns a worker thread and publishes lighting that any
 *   thread may read; dynem_bake starts and joins its own workers.
 * - Conventions (units, frames, matrix layout, equirect mapping, SH ordering) are in
 *   docs/ARCHITECTURE.md: metres, right-handed world with +Y up, column-major 4x4
 *   float matrices, poses map sensor to world.
 */
#ifndef DYNEM_DYNEM_H
#define DYNEM_DYNEM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(_WIN32)
#  define DYNEM_API __declspec(dllexport)
#else
#  define DYNEM_API __attribute__((visibility("default")))
#endif

#define DYNEM_VERSION_MAJOR 0
#define DYNEM_VERSION_MINOR 1
#define DYNEM_VERSION_PATCH 0
/* Packed as (major << 16) | (minor << 8) | patch. */
#define DYNEM_VERSION ((DYNEM_VERSION_MAJOR << 16) | (DYNEM_VERSION_MINOR << 8) | DYNEM_VERSION_PATCH)

typedef enum dynem_status {
    DYNEM_OK = 0,
    DYNEM_ERROR_INVALID_ARGUMENT,  /* NULL, NaN/Inf, out-of-range or inconsistent input */
    DYNEM_ERROR_OUT_OF_MEMORY,
    DYNEM_ERROR_IO,                /* file could not be opened, read or written */
    DYNEM_ERROR_FORMAT,            /* corrupt or malformed file or buffer */
    DYNEM_ERROR_UNSUPPORTED,       /* valid input this build cannot handle */
    DYNEM_ERROR_STATE,             /* API called in the wrong order */
    DYNEM_ERROR_NO_DATA,           /* nothing to work on yet (e.g. empty EM) */
    DYNEM_ERROR_OVERFLOW,          /* sizes or counts that would overflow */
    DYNEM_ERROR_GL,                /* GL context, shader or draw failure */
    DYNEM_ERROR_INTERNAL,
    DYNEM_STATUS_COUNT
} dynem_status;

typedef enum dynem_log_level {
    DYNEM_LOG_DEBUG = 0,
    DYNEM_LOG_INFO,
    DYNEM_LOG_WARN,
    DYNEM_LOG_ERROR
} dynem_log_level;

typedef void (*dynem_log_fn)(dynem_log_level level, const char* message, void* user_data);

typedef struct dynem_logger {
    dynem_log_fn func;          /* NULL: no logging */
    void* user_data;
    dynem_log_level min_level;  /* messages below this level are dropped; 0 = DEBUG */
} dynem_logger;

typedef struct dynem_context_desc {
    uint32_t struct_size;       /* 0 or sizeof(dynem_context_desc) */
    dynem_logger logger;
} dynem_context_desc;

typedef struct dynem_context dynem_context;

/* ---- types shared by the stages ---------------------------------------------------- */

/* Pinhole + Brown distortion, as Tango / ARCore / OpenCV report it. For a point (X,Y,Z)
 * in the camera frame: x = X/Z, y = Y/Z, r² = x²+y², radial = 1 + k1 r² + k2 r⁴ + k3 r⁶;
 * 3 coefficients = (k1, k2, k3); 5 coefficients = (k1, k2, p1, p2, k3) with OpenCV's
 * tangential terms; 0 = no distortion. Pixel = (fx·x_d + cx, fy·y_d + cy), pixel centres
 * at integer coordinates, (0, 0) the centre of the top-left pixel. */
typedef struct dynem_intrinsics {
    float fx, fy, cx, cy;
    int distortion_count;       /* 0, 3 or 5 */
    float distortion[5];
} dynem_intrinsics;

/* A camera as every stage sees it: the acquirer's colour and depth frames carry one, the
 * renderer draws through one. OpenCV axes: x right, y down, z forward, metres. */
typedef struct dynem_camera {
    int width, height;          /* image size in pixels */
    dynem_intrinsics intrinsics;
    float pose[16];             /* camera → world, column-major 4×4, rigid */
} dynem_camera;

/* A colour correction between the live camera's colour space and the reference frame's
 * (linear RGB): c_ref = M c_cur + b. 3×4 column-major [M | b]: elements 0–8 are M
 * (column-major 3×3), 9–11 are b. The acquirer computes both directions once
 * (dynem_acquirer_correction); every consumer takes this value as is. All zero (both
 * members) means identity. */
typedef struct dynem_colour_correction {
    float matrix[12];           /* current camera → reference */
    float inverse[12];          /* reference → current camera */
} dynem_colour_correction;

/* A read-only view of an environment map (EM): colour W·H·3 floats (linear, reference
 * colour space, row-major, row 0 = top), depth W·H floats (range from the origin,
 * metres; 0 = unknown; may be NULL where only colour is needed), known W·H bytes (1 =
 * texel has data). Equirectangular, row 0 = up, column 0 at +Z (dynem/acquire.h). */
typedef struct dynem_em_view {
    int width, height;
    const float* colour;
    const float* depth;
    const uint8_t* known;
    float origin[3];
    uint32_t known_count;
} dynem_em_view;

/* Limits of every EM (acquirer, SH projector, translation, EM files): at most
 * DYNEM_EM_MAX_SIDE texels per side and DYNEM_EM_MAX_TEXELS in all (2^28: an acquirer of
 * that size holds about 5 GB). Larger sizes are refused with DYNEM_ERROR_INVALID_ARGUMENT
 * (DYNEM_ERROR_FORMAT for a file's header) before anything is allocated or read. */
#define DYNEM_EM_MAX_SIDE 65536
#define DYNEM_EM_MAX_TEXELS (1u << 28)
/* Largest |component| of an EM origin or object position, metres (float keeps ~6 cm at
 * 1e6 m); beyond it, or not finite: DYNEM_ERROR_INVALID_ARGUMENT. */
#define DYNEM_MAX_ORIGIN 1e6f

/* Library version, DYNEM_VERSION packing; and as "major.minor.patch". */
DYNEM_API uint32_t dynem_version(void);
DYNEM_API const char* dynem_version_string(void);

/* Static English text for a status; "unknown status" for values out of range. */
DYNEM_API const char* dynem_status_string(dynem_status status);

/* The message of the last failure on the calling thread ("" if none). The pointer
 * stays valid until the next failing dynem call on this thread. */
DYNEM_API const char* dynem_last_error(void);

/* desc may be NULL (all defaults). */
DYNEM_API dynem_status dynem_context_create(const dynem_context_desc* desc, dynem_context** out_ctx);
DYNEM_API void dynem_context_destroy(dynem_context* ctx);

/* Sends a message through the context's logger (NULL ctx: dropped). For hosts and
 * tools that want one log stream. */
DYNEM_API void dynem_log(dynem_context* ctx, dynem_log_level level, const char* message);

#ifdef __cplusplus
}
#endif

#endif /* DYNEM_DYNEM_H */
