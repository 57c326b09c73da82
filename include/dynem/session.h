/*
 * dynem/session.h — the whole lighting pipeline as one object: a session owns an
 * acquirer (dynem/acquire.h), the incremental SH projector (dynem/sh.h) and the
 * published lighting. The host pushes colour and depth frames; the session runs stages
 * 1–6 and the SH update per depth frame, on a worker thread it owns (or on the caller's
 * thread), and publishes a lighting snapshot that any thread may read at any time.
 *
 * Use:
 *   1. dynem_session_desc d = {.struct_size = sizeof d, .acquirer = {...}, .bands = 3};
 *      dynem_session_create(ctx, &d, &s);
 *   2. per camera frame: dynem_session_push_colour(s, &colour);
 *      per depth frame:  dynem_session_push_depth(s, &depth);   (both copy and return)
 *                    or  dynem_session_push_depth_image(s, &image); (ARCore / ARKit depth)
 *   3. whenever lighting is needed (e.g. each rendered frame, any thread):
 *      dynem_session_lighting l = {.struct_size = sizeof l};
 *      if (dynem_session_lighting_get(s, &l) == DYNEM_OK) ... l.sh, l.correction.inverse ...
 *   4. on the render thread: dynem_session_draw(s, renderer, asset, &frame) draws a baked
 *      asset (render.h) with the latest lighting, through the colour frame's camera or the
 *      engine's view and projection matrices;
 *   5. dynem_session_flush(s) to wait for the queued frames (tests, end of a recording);
 *      dynem_session_destroy(s).
 *
 * CONTRACT (see also dynem/dynem.h and dynem/acquire.h; how it works: docs/SESSION.md)
 * - Work per depth frame, in push order (the same as `dynem replay`): the colour frames
 *   pushed before it are given to the acquirer first (pairing by timestamp as
 *   dynem_acquirer_submit_colour/_depth do), then the depth frame. After an accepted
 *   frame the SH coefficients are updated: a full projection the first time (and after
 *   set_origin/reset), then dynem_sh_projector_update() with that frame's changed texels
 *   — every accepted frame is updated, so no change is lost. A rejected frame (any
 *   outcome but DYNEM_FRAME_ACCEPTED) keeps the previous coefficients and correction;
 *   its stats and stage times are still published (version increments, frame_index
 *   does not change).
 * - Threads: push_colour, push_depth(_image), set_origin, reset and flush are producer
 *   calls: from one thread at a time (any thread; the host serialises them). lighting_get
 *   and stats are callable from any thread at any time, concurrently with the producer and
 *   the worker; draw from the thread whose GL context the renderer uses, concurrently
 *   with all of these. create/destroy: from one thread, destroy after every other call has
 *   returned. The context's log callback may be called from the worker thread.
 * - Worker mode (synchronous = 0): push copies the frame tightly (points: 16 bytes each;
 *   NV21 and YUV420: 1.5 bytes/pixel, YUV420 copied as NV21; RGBA: 4; a depth image: all
 *   its depth rows, 2 or 4 bytes/pixel, and confidence rows, 1) into a queue and
 *   returns; the caller never waits for the work. The queue holds at most queue_depth
 *   depth frames (points or images; 0 = 4, at most 256): pushing
 *   one more drops the OLDEST queued depth frame (stats.depth_dropped). Queued colour
 *   frames are kept as long as the acquirer's pairing ring (acquirer.colour_buffer) could
 *   still use one: a colour frame followed by colour_buffer newer ones with no depth
 *   frame between them is dropped (stats.colour_dropped; the result is the same as
 *   applying it). Queue memory: at most queue_depth depth frames and
 *   (queue_depth + 1) · colour_buffer colour frames (buffers are reused).
 * - Synchronous mode (synchronous = 1): push_colour / push_depth(_image) do the work
 *   before returning, on the caller's thread, without a copy; flush returns at once. Both
 *   modes publish bit-identical lighting for the same frames (when nothing is dropped).
 * - Bad input: push_* check at push time what the copy needs and what the acquirer
 *   would refuse about the frame as a whole (NULL, struct_size, pixel format, sizes,
 *   strides, planes, chroma pixel stride, point_count, pose, intrinsics, timestamp; for a
 *   depth image also its depth and confidence formats, units_per_metre, the k-times
 *   size rule and a pinhole camera) and return DYNEM_ERROR_INVALID_ARGUMENT with a
 *   message; nothing is queued. Per-point / per-pixel values (NaN/Inf coordinates,
 *   confidence outside [0, 1], confidence levels > 2) are checked by the acquirer when
 *   the frame is processed: in synchronous mode the push returns that error; in
 *   worker mode the frame is counted in stats.failed and its message is kept in
 *   stats.last_failure_message. A failed push or frame changes nothing else: the next
 *   push works as usual.
 * - set_origin / reset are queued in order with the frames (worker mode) or applied at
 *   once (synchronous). set_origin clears the EM (dynem_acquirer_set_origin) and keeps
 *   the published lighting until the next accepted frame, which re-projects fully.
 *   reset (dynem_acquirer_reset) also withdraws the lighting: lighting_get returns
 *   DYNEM_ERROR_NO_DATA until the next accepted frame.
 * - destroy while the worker is busy: the frame in progress is finished, queued frames
 *   are dropped, the thread is joined.
 *
 * LIMITS: the acquirer's (dynem/acquire.h) for frames, the EM and origins; bands ≤
 *   DYNEM_SH_MAX_BANDS; queue_depth ≤ DYNEM_SESSION_MAX_QUEUE; positions ≤ DYNEM_MAX_ORIGIN.
 *   Worker-mode copies are allocated per push, sized to the frame (a 16384² RGBA frame is
 *   1 GiB), and reused: a push that cannot get its copy fails with
 *   DYNEM_ERROR_OUT_OF_MEMORY and queues nothing. In synchronous mode an out-of-memory in
 *   the SH stage (after the acquirer took the frame) returns DYNEM_ERROR_OUT_OF_MEMORY with
 *   the frame in the EM: the SH are re-projected in full at the next accepted frame; do not
 *   push that frame again.
 */
#ifndef DYNEM_SESSION_H
#define DYNEM_SESSION_H

#include "dynem/acquire.h"
#include "dynem/engine.h"
#include "dynem/render.h"
#include "dynem/sh.h"
#include "dynem/translate.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct dynem_session dynem_session;

#define DYNEM_SESSION_MAX_QUEUE 256

typedef struct dynem_session_desc {
    uint32_t struct_size;            /* 0 or sizeof(dynem_session_desc) */
    dynem_acquirer_desc acquirer;    /* as for dynem_acquirer_create */
    int bands;                       /* SH bands computed, 1 … DYNEM_SH_MAX_BANDS; 0 = 5 */
    double band_tolerance;           /* > 0 (and < 1): lighting.shade_bands = the smallest band
                                        count within this irradiance error bound
                                        (dynem_sh_bands_for_tolerance); 0 = off (= bands) */
    dynem_sh_window_kind window;     /* deringing window applied to the published coefficients
                                        (not to the projector's state); 0 = none */
    double window_width;             /* LANCZOS / HANN width; 0 = bands */
    int synchronous;                 /* 1 = the work runs inside push_*, on the caller's thread;
                                        0 = on a worker thread the session owns */
    int queue_depth;                 /* worker mode: depth frames queued at most; 0 = 4 */
    int sh_level;                    /* the SH projector's level (dynem_sh_projector_desc.level,
                                        sh.h): 0 = DYNEM_SH_LEVEL_DEFAULT (1: the exact
                                        full-resolution projection); DYNEM_SH_LEVEL_FAST (4) or
                                        2^k: cells of 2^k × 2^k texels, less state at a larger
                                        error (docs/SH.md); outside [0, 4096]: INVALID_ARGUMENT */
    dynem_translate_operator translate_operator; /* how set_object_position translates the EM
                                        (dynem/translate.h): 0 = depth reprojection, or
                                        Gardner et al.'s operator (the baseline) */
    double translate_period;         /* temporary translation: the translated copy is made anew
                                        after an accepted frame at least this many seconds (of
                                        depth timestamps) after the last one; 0 = 0.5 s; < 0 or
                                        NaN: INVALID_ARGUMENT */
    float up[3];                     /* the world's up direction in the poses' frame (any length
                                        > 0; 0,0,0 = +Y; not finite or shorter than 1e-30:
                                        INVALID_ARGUMENT). The EM and SH are built in the
                                        gravity-aligned frame: the world turned by R =
                                        dynem_up_rotation(up) (dynem/scene.h; the smallest
                                        rotation taking up to +Y, −Y: 180° about X). R turns every
                                        pose pushed, acquirer.origin, set_origin and
                                        set_object_position; the snapshot's origins come back in
                                        the world, draw lights in the world. dynem_estimate_up
                                        (scene.h) finds up when the convention is unknown. */
    dynem_sh_unseen unseen;          /* what lights directions never observed
                                        (dynem_sh_projector_desc.unseen); 0 = default */
} dynem_session_desc;

/* How dynem_session_set_object_position moves the lighting (paper §6.2). */
typedef enum dynem_object_move {
    DYNEM_MOVE_TEMPORARY = 0, /* the EM keeps its origin and keeps receiving frames there; the
                                 lighting comes from a translated copy (desc.translate_period) */
    DYNEM_MOVE_PERMANENT = 1  /* the EM itself is translated to the position and acquisition
                                 goes on from there (what the new origin cannot see is lost) */
} dynem_object_move;

/* Per-stage times of the last depth frame, indices into lighting.stage_ms: the
 * acquirer's stages 1–6 (dynem/acquire.h) and the SH update. */
enum {
    DYNEM_SESSION_STAGE_RGBD = DYNEM_ACQUIRE_STAGE_RGBD,
    DYNEM_SESSION_STAGE_RELIABILITY = DYNEM_ACQUIRE_STAGE_RELIABILITY,
    DYNEM_SESSION_STAGE_HOLES = DYNEM_ACQUIRE_STAGE_HOLES,
    DYNEM_SESSION_STAGE_PAIRS = DYNEM_ACQUIRE_STAGE_PAIRS,
    DYNEM_SESSION_STAGE_COLOUR = DYNEM_ACQUIRE_STAGE_COLOUR,
    DYNEM_SESSION_STAGE_ENVMAP = DYNEM_ACQUIRE_STAGE_ENVMAP,
    DYNEM_SESSION_STAGE_SH = DYNEM_ACQUIRE_STAGE_COUNT, /* 0 on a rejected frame */
    DYNEM_SESSION_STAGE_COUNT
};

/* A published lighting snapshot. Every field comes from one publish (never torn). */
typedef struct dynem_session_lighting {
    uint32_t struct_size;            /* set by the caller: 0 or sizeof(dynem_session_lighting) */
    uint64_t version;                /* increments with every publish (every processed depth frame) */
    uint32_t frame_index;            /* stats.index of the accepted frame the SH come from */
    double timestamp;                /* that frame's depth timestamp */
    int bands;                       /* coefficients in sh: desc bands */
    int shade_bands;                 /* adaptive band count (band_tolerance), else = bands */
    float sh[DYNEM_SH_MAX_COEFFS][3];/* radiance, first bands² used (windowed as configured) */
    dynem_colour_correction correction; /* current colour correction and its inverse
                                        (dynem_acquirer_correction) */
    double covered_solid_angle;      /* sr (dynem_sh_stats) */
    dynem_engine_lighting engine;    /* dynem_engine_lighting_from_sh(bands, sh, &correction):
                                        Unity SH L2, main light, ARCore and WebXR values (dynem/engine.h) */
    dynem_frame_stats stats;         /* the last processed depth frame (may be a rejected one) */
    double stage_ms[DYNEM_SESSION_STAGE_COUNT]; /* that frame's stage times (SH includes the
                                        temporary translation when it was made anew) */
    float lighting_origin[3];        /* world point the lighting is for: the object position of
                                        a temporary translation, else em_origin */
    float em_origin[3];              /* the EM's origin (world; Rᵀ of the acquirer's aligned one) */
    int translated;                  /* 1 while a temporary translation lights the object */
    float world_to_lighting[9];      /* row-major rotation R (desc.up): a world direction → the
                                        frame of sh, engine and the EM (gravity-aligned, +Y up;
                                        identity when desc.up is +Y). A world normal n is lit by
                                        sh at R n; dynem_sh_rotate(bands, world_to_lighting, sh,
                                        out) (the array read column-major is Rᵀ) gives world-frame
                                        coefficients, as draw does */
    double coverage;                 /* covered_solid_angle / 4π */
    dynem_sh_unseen unseen;          /* the policy that lit the unseen directions */
    uint64_t checksum;               /* FNV-1a 64 of the bytes before this field, as written by
                                        the worker (lets a reader check that nothing is torn) */
} dynem_session_lighting;

typedef struct dynem_session_stats {
    uint32_t struct_size;            /* set by the caller: 0 or sizeof(dynem_session_stats) */
    uint64_t colour_pushed, depth_pushed; /* pushes that passed the push-time checks */
    uint64_t depth_processed;        /* depth frames given to the acquirer */
    uint64_t depth_accepted;
    uint64_t depth_dropped;          /* oldest queued depth frames dropped: queue full */
    uint64_t colour_dropped;         /* queued colour frames the pairing ring would not use */
    uint64_t failed;                 /* frames or commands refused while processed (per-point
                                        checks, out of memory, SH overflow), both modes */
    uint32_t queued_depth;           /* depth frames waiting now */
    dynem_status last_failure;       /* DYNEM_OK when none failed */
    char last_failure_message[256];
} dynem_session_stats;

/* Creates the session, its acquirer and (worker mode) the worker thread. The projector
 * (about 5 bytes per EM texel at the exact level, sh.h) is made at the first accepted
 * frame. */
DYNEM_API dynem_status dynem_session_create(dynem_context* ctx, const dynem_session_desc* desc,
                                            dynem_session** out);
/* Stops the worker (finishing the frame in progress), drops the queue, frees all. */
DYNEM_API void dynem_session_destroy(dynem_session* s);

/* Producer thread. Copies the frame (worker mode) and returns; see the contract. */
DYNEM_API dynem_status dynem_session_push_colour(dynem_session* s, const dynem_colour_frame* frame);
DYNEM_API dynem_status dynem_session_push_depth(dynem_session* s, const dynem_depth_frame* frame);
/* Producer thread. A depth image (dynem/acquire.h: ARCore DEPTH16, ARKit float32, with an
 * optional confidence image), handled as push_depth: checked as a whole at push time
 * (dynem_acquirer_submit_depth_image's rules), copied (worker mode: the depth and
 * confidence rows, tightly: 2 or 4, + 1 bytes per pixel) and turned into points by
 * dynem_acquirer_submit_depth_image when processed (a confidence level > 2 fails then). */
DYNEM_API dynem_status dynem_session_push_depth_image(dynem_session* s, const dynem_depth_image* image);
/* Producer thread. Queued in order with the frames (worker mode). origin: finite, each
 * |component| ≤ 1e6 m. */
DYNEM_API dynem_status dynem_session_set_origin(dynem_session* s, const float origin[3]);
DYNEM_API dynem_status dynem_session_reset(dynem_session* s);
/* Producer thread. Queued in order with the frames (worker mode). Lights the object at
 * `position` (world, finite, each |component| ≤ 1e6 m) by translating the EM there
 * (desc.translate_operator): DYNEM_MOVE_TEMPORARY keeps the EM and lights from a
 * translated copy, made now and anew at most every desc.translate_period of depth time
 * after accepted frames (a translation moves every texel, so the copy's SH is projected in
 * full each time; costs: docs/TRANSLATE.md); DYNEM_MOVE_PERMANENT
 * translates the EM itself (dynem_acquirer_set_em) and re-projects its SH. position NULL
 * ends a temporary translation (the lighting is the EM's again). The snapshot is
 * published at once when there is lighting. */
DYNEM_API dynem_status dynem_session_set_object_position(dynem_session* s, const float position[3],
                                                         dynem_object_move mode);
/* Producer thread. Waits for the queued work (as flush), then saves the session's EM and
 * acquisition state (dynem_acquirer_save: atomic) or loads them (dynem_acquirer_load: the
 * file is checked in full first; on any error the session is unchanged). After a load the
 * SH are projected in full and the lighting published (a temporary translation ends), so
 * a session restarted from a file and fed the rest of a recording gives the lighting of
 * one uninterrupted run. The file holds the EM and origin in the gravity-aligned frame
 * of desc.up and records that up (unit, attribute "dynemUp"; a file without it, as
 * dynem_acquirer_save writes, counts as +Y): load refuses a file whose up differs from the
 * session's by more than 1e-6 (DYNEM_ERROR_INVALID_ARGUMENT, both ups in the message, the
 * session unchanged). */
DYNEM_API dynem_status dynem_session_save(dynem_session* s, const char* path);
DYNEM_API dynem_status dynem_session_load(dynem_session* s, const char* path);
/* Any thread. The up (unit, the caller's world) a state file written by dynem_session_save
 * records, +Y when it records none: to create the session that loads it. Reads the header
 * only; not a state file: DYNEM_ERROR_FORMAT or _IO, up untouched. */
DYNEM_API dynem_status dynem_session_state_up(const char* path, float up[3]);
/* Producer thread. Blocks until the queue is empty and the worker idle. */
DYNEM_API dynem_status dynem_session_flush(dynem_session* s);

/* Any thread. Copies the latest snapshot (out->struct_size bytes). DYNEM_ERROR_NO_DATA
 * before the first accepted frame (and after reset). */
DYNEM_API dynem_status dynem_session_lighting_get(const dynem_session* s, dynem_session_lighting* out);
/* Any thread. Counters since create. */
DYNEM_API dynem_status dynem_session_stats_get(const dynem_session* s, dynem_session_stats* out);
/* Name of a stage index ("rgbd", …, "envmap", "sh"); NULL out of range. */
DYNEM_API const char* dynem_session_stage_name(int stage);

/* Any thread. A snapshot's SH turned into the caller's world (desc.up), as
 * dynem_session_draw gives them to the renderer: world_sh(d) = sh(world_to_lighting · d),
 * l->bands bands into world_sh (DYNEM_SH_MAX_COEFFS rows suffice); a copy for +Y.
 * DYNEM_ERROR_INVALID_ARGUMENT for NULL arguments, bands out of range or a
 * world_to_lighting that is not a rotation (dynem_sh_rotate's check). */
DYNEM_API dynem_status dynem_session_lighting_world_sh(const dynem_session_lighting* l, float (*world_sh)[3]);

/* Render thread, with the renderer's GL context current (dynem/render.h). Draws the
 * asset lit by the latest published snapshot: frame's lighting fields (sh_bands, sh,
 * shade_bands, correction) are replaced by the snapshot's (its coefficients, shade_bands
 * and correction); everything else — the pinhole camera or the engine's view and
 * projection matrices, the model matrix, viewport, clear, the optional background, the
 * shadow settings — is the caller's. The snapshot is copied first, so pushes and the
 * worker go on while it draws. The snapshot's SH are turned into the caller's world first
 * (desc.up; nothing to do for +Y), so the model matrix is the world's. DYNEM_ERROR_NO_DATA (nothing drawn) before the first
 * accepted frame and after reset; DYNEM_ERROR_INVALID_ARGUMENT for a NULL s, renderer,
 * asset or frame; the rest of frame is checked by dynem_render_asset_draw. */
DYNEM_API dynem_status dynem_session_draw(const dynem_session* s, dynem_renderer* renderer,
                                          const dynem_render_asset* asset, const dynem_render_frame_desc* frame);

/* Producer thread, in synchronous mode or in worker mode after flush (no work queued):
 * the session's acquirer (working in the gravity-aligned frame of desc.up: its EM, origin
 * and poses are R times the world's), for its read-only calls (dynem_acquirer_em, _last_stats,
 * _correction; dynem/acquire.h), e.g. to save the EM (dynem_em_write_exr) or to read the
 * stats of a frame processed before the first lighting was published. Never submit to
 * it, reset or destroy it. NULL when s is NULL. */
DYNEM_API const dynem_acquirer* dynem_session_acquirer(const dynem_session* s);

#ifdef __cplusplus
}
#endif

#endif
