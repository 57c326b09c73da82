/* session.c — the pipeline object (include/dynem/session.h): a queue of copied frames and
 * commands, a worker that feeds them to the acquirer and keeps the incremental SH
 * projector in step, and a mutex-protected lighting snapshot.
 *
 * Locks: `lock` guards the queue, the free list and the counters; `snap_lock` guards
 * the published snapshot. The acquirer, the projector and `next` belong to whoever
 * processes (the worker thread, or the producer in synchronous mode). Neither lock is
 * held while frames are copied or processed, nor while draw renders (it copies the
 * snapshot first). How it fits together: docs/SESSION.md. */
#include "acquire_internal.h"
#include "dynem/scene.h"
#include "em_state.h"
#include "dynem/session.h"

#include <math.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef enum item_kind { ITEM_COLOUR, ITEM_DEPTH, ITEM_SET_ORIGIN, ITEM_RESET, ITEM_SET_OBJECT } item_kind;

typedef struct item {
    struct item* next;
    item_kind kind;
    int is_image;  /* ITEM_DEPTH: a depth image (image) rather than points (depth) */
    dynem_colour_frame colour;
    dynem_depth_frame depth;
    dynem_depth_image image;
    float origin[3];
    int move;      /* ITEM_SET_OBJECT: dynem_object_move, or −1 = end the temporary translation */
    uint8_t* data; /* owned copy of the points, image rows or planes */
    size_t capacity;
} item;

struct dynem_session {
    dynem_context* ctx;
    dynem_session_desc d;
    int colour_buffer; /* the acquirer's pairing ring size */
    /* desc.up: world → gravity-aligned (row-major); everything entering in world
     * coordinates is turned by it, everything reported back by its transpose. Identity
     * (rotated = 0) leaves every value untouched, bit for bit. */
    float rot[9];
    int rotated;

    /* owned by the processing thread */
    dynem_acquirer* acq;
    dynem_sh_projector* projector;
    float (*coeffs)[3];
    int needs_full_projection;
    int have_sh;
    dynem_session_lighting next;
    /* temporary translation (set_object_position): the translated copy, its SH */
    int translated;
    float object_pos[3];
    dynem_em_buffers tem;            /* allocated at first use (also permanent's scratch) */
    dynem_sh_projector* tproj;       /* non-incremental: a translation moves every texel */
    float (*tcoeffs)[3];
    int have_tsh;
    double tstamp;                   /* depth timestamp of the copy */

    /* lock: queue, free list, counters, worker state */
    pthread_mutex_t lock;
    pthread_cond_t work, idle;
    item *head, *tail, *free_items;
    uint32_t queued_depth;
    int busy, stop, has_thread;
    pthread_t thread;
    dynem_session_stats stats;

    /* snap_lock: the published snapshot */
    pthread_mutex_t snap_lock;
    dynem_session_lighting published;
    int have_published;
};

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* FNV-1a 64 over the snapshot's bytes before its checksum field. */
static uint64_t snapshot_checksum(const dynem_session_lighting* l)
{
    const uint8_t* p = (const uint8_t*)l;
    uint64_t h = 14695981039346656037ull;
    for (size_t i = 0; i < offsetof(dynem_session_lighting, checksum); ++i) h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

const char* dynem_session_stage_name(int stage)
{
    if (stage >= 0 && stage < DYNEM_ACQUIRE_STAGE_COUNT) return dynem_acquire_stage_name(stage);
    return stage == DYNEM_SESSION_STAGE_SH ? "sh" : NULL;
}

/* ---------------------------------------------------------------- processing */

static void record_failure(dynem_session* s, dynem_status st)
{
    pthread_mutex_lock(&s->lock);
    s->stats.failed++;
    s->stats.last_failure = st;
    snprintf(s->stats.last_failure_message, sizeof s->stats.last_failure_message, "%s", dynem_last_error());
    pthread_mutex_unlock(&s->lock);
}

static void publish(dynem_session* s)
{
    s->next.version++;
    s->next.checksum = snapshot_checksum(&s->next);
    pthread_mutex_lock(&s->snap_lock);
    s->published = s->next;
    s->have_published = s->have_sh; /* withdrawn by reset */
    pthread_mutex_unlock(&s->snap_lock);
}

/* SH of the EM after an accepted frame: a full projection when the projector is new or
 * stale, else the incremental update with this frame's changed texels. */
static dynem_status update_sh(dynem_session* s, int* updated)
{
    dynem_em_view em;
    dynem_status st = dynem_acquirer_em(s->acq, &em);
    *updated = 0;
    if (st != DYNEM_OK || em.known_count == 0) return st;
    if (!s->projector) {
        dynem_sh_projector_desc pd = {.struct_size = sizeof pd, .width = em.width, .height = em.height,
                                      .bands = s->d.bands, .incremental = 1, .level = s->d.sh_level,
                                      .unseen = s->d.unseen};
        if ((st = dynem_sh_projector_create(&pd, &s->projector)) != DYNEM_OK) return st;
        s->needs_full_projection = 1;
    }
    if (s->needs_full_projection) {
        st = dynem_sh_projector_project(s->projector, &em, s->coeffs);
    } else {
        const uint32_t* changed = NULL;
        uint32_t n = 0;
        if ((st = dynem_acquirer_changed_texels(s->acq, &changed, &n)) == DYNEM_OK)
            st = dynem_sh_projector_update(s->projector, &em, changed, n, s->coeffs);
    }
    /* a failed call leaves the projector's state unusable for update(): start over */
    s->needs_full_projection = st != DYNEM_OK;
    *updated = st == DYNEM_OK;
    s->have_sh |= *updated;
    return st;
}

/* An aligned-frame point (or direction) in the caller's world: rotᵀ p, in double. */
static void to_world(const dynem_session* s, const float p[3], float out[3])
{
    float q[3];
    for (int k = 0; k < 3; ++k)
        q[k] = s->rotated ? (float)((double)s->rot[k] * p[0] + (double)s->rot[3 + k] * p[1] + (double)s->rot[6 + k] * p[2])
                          : p[k];
    memcpy(out, q, sizeof q);
}

/* A world point (or direction) in the aligned frame: rot p, in double. */
static void to_aligned(const dynem_session* s, const float p[3], float out[3])
{
    float q[3];
    for (int k = 0; k < 3; ++k)
        q[k] = s->rotated ? (float)((double)s->rot[3 * k] * p[0] + (double)s->rot[3 * k + 1] * p[1] +
                                    (double)s->rot[3 * k + 2] * p[2])
                          : p[k];
    memcpy(out, q, sizeof q);
}

/* A camera → world pose (column-major) turned into the aligned frame: rot · pose. */
static void align_pose(const dynem_session* s, float pose[16])
{
    if (!s->rotated) return;
    for (int c = 0; c < 4; ++c) to_aligned(s, pose + 4 * c, pose + 4 * c);
}

/* The engine-facing fields of `next` from the current coefficients. */
static void derive_lighting(dynem_session* s, const dynem_frame_stats* fs)
{
    dynem_session_lighting* l = &s->next;
    int b = s->d.bands;
    int tr = s->translated && s->have_tsh;
    memcpy(l->sh, tr ? s->tcoeffs : s->coeffs, (size_t)b * b * sizeof *s->coeffs);
    if (s->d.window != DYNEM_SH_WINDOW_NONE) dynem_sh_window(b, l->sh, s->d.window, s->d.window_width, NULL);
    l->frame_index = fs->index;
    l->timestamp = fs->timestamp;
    l->shade_bands = b;
    if (s->d.band_tolerance > 0)
        dynem_sh_bands_for_tolerance(b, (const float(*)[3])l->sh, s->d.band_tolerance, &l->shade_bands, NULL);
    dynem_acquirer_correction(s->acq, &l->correction);
    dynem_sh_stats ps;
    if (dynem_sh_projector_stats(tr ? s->tproj : s->projector, &ps) == DYNEM_OK)
        l->covered_solid_angle = ps.covered_solid_angle, l->unseen = ps.unseen;
    l->coverage = l->covered_solid_angle / (4.0 * M_PI);
    memcpy(l->world_to_lighting, s->rot, sizeof s->rot);
    dynem_engine_lighting_from_sh(b, (const float(*)[3])l->sh, &l->correction, &l->engine);
    dynem_em_view em;
    dynem_acquirer_em(s->acq, &em);
    to_world(s, em.origin, l->em_origin);
    to_world(s, tr ? s->object_pos : em.origin, l->lighting_origin);
    l->translated = tr;
}

/* The translated-copy buffers (at the EM's size), allocated once. */
static dynem_status ensure_translation_buffers(dynem_session* s, const dynem_em_view* em)
{
    if (s->tem.colour) return DYNEM_OK;
    size_t n = (size_t)em->width * em->height;
    s->tem = (dynem_em_buffers){.width = em->width, .height = em->height, .colour = malloc(n * 3 * sizeof(float)),
                                .depth = malloc(n * sizeof(float)), .known = malloc(n)};
    if (!s->tcoeffs) s->tcoeffs = calloc((size_t)s->d.bands * s->d.bands, sizeof *s->tcoeffs);
    if (s->tem.colour && s->tem.depth && s->tem.known && s->tcoeffs) return DYNEM_OK;
    free(s->tem.colour), free(s->tem.depth), free(s->tem.known);
    s->tem = (dynem_em_buffers){0};
    return dynem__fail(s->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_session_set_object_position: out of memory");
}

/* The acquirer's EM translated to p into s->tem. */
static dynem_status translate_em(dynem_session* s, const float p[3])
{
    dynem_em_view em;
    dynem_status st = dynem_acquirer_em(s->acq, &em);
    if (st == DYNEM_OK) st = ensure_translation_buffers(s, &em);
    if (st != DYNEM_OK) return st;
    dynem_translate_desc td = {.struct_size = sizeof td, .op = s->d.translate_operator};
    return dynem_em_translate(&td, &em, p, &s->tem, NULL);
}

static dynem_em_view translated_view(const dynem_session* s)
{
    dynem_em_view v = {.width = s->tem.width, .height = s->tem.height, .colour = s->tem.colour,
                       .depth = s->tem.depth, .known = s->tem.known, .known_count = s->tem.known_count};
    memcpy(v.origin, s->tem.origin, sizeof v.origin);
    return v;
}

/* The temporary translation's copy and SH made anew (timestamp ts). */
static dynem_status refresh_translation(dynem_session* s, double ts)
{
    dynem_status st = translate_em(s, s->object_pos);
    if (st != DYNEM_OK) return st;
    if (!s->tproj) {
        dynem_sh_projector_desc pd = {.struct_size = sizeof pd, .width = s->tem.width, .height = s->tem.height,
                                      .bands = s->d.bands, .level = 1, .unseen = s->d.unseen};
        if ((st = dynem_sh_projector_create(&pd, &s->tproj)) != DYNEM_OK) return st;
    }
    dynem_em_view v = translated_view(s);
    s->have_tsh = 0;
    if (v.known_count == 0) return DYNEM_OK; /* nothing to light with yet */
    if ((st = dynem_sh_projector_project(s->tproj, &v, s->tcoeffs)) != DYNEM_OK) return st;
    s->have_tsh = 1, s->tstamp = ts;
    return DYNEM_OK;
}

/* After the acquirer processed a depth frame: SH, snapshot, counters. */
static dynem_status after_depth(dynem_session* s)
{
    dynem_status st = DYNEM_OK;
    dynem_frame_stats fs = {.struct_size = sizeof fs};
    dynem_acquirer_last_stats(s->acq, &fs);
    double sh_ms = 0;
    if (fs.accepted) {
        double t0 = now_ms();
        int updated;
        st = update_sh(s, &updated);
        double period = s->d.translate_period > 0 ? s->d.translate_period : 0.5;
        if (st == DYNEM_OK && s->translated && (!s->have_tsh || fs.timestamp - s->tstamp >= period)) {
            st = refresh_translation(s, fs.timestamp);
            updated = 1;
        }
        sh_ms = now_ms() - t0;
        if (updated && (s->have_sh || s->have_tsh)) derive_lighting(s, &fs);
    }
    s->next.stats = fs;
    memcpy(s->next.stage_ms, fs.stage_ms, sizeof fs.stage_ms);
    s->next.stage_ms[DYNEM_SESSION_STAGE_SH] = sh_ms;
    publish(s);
    pthread_mutex_lock(&s->lock);
    s->stats.depth_processed++;
    s->stats.depth_accepted += fs.accepted != 0;
    pthread_mutex_unlock(&s->lock);
    return st;
}

static dynem_status process_depth(dynem_session* s, const dynem_depth_frame* f)
{
    dynem_status st = dynem_acquirer_submit_depth(s->acq, f);
    return st == DYNEM_OK ? after_depth(s) : st;
}

static dynem_status process_depth_image(dynem_session* s, const dynem_depth_image* image)
{
    dynem_status st = dynem_acquirer_submit_depth_image(s->acq, image);
    return st == DYNEM_OK ? after_depth(s) : st;
}

static dynem_status apply_set_origin(dynem_session* s, const float origin[3])
{
    dynem_status st = dynem_acquirer_set_origin(s->acq, origin);
    if (st == DYNEM_OK) s->needs_full_projection = 1;
    return st;
}

static void apply_reset(dynem_session* s)
{
    dynem_acquirer_reset(s->acq);
    s->needs_full_projection = 1;
    s->have_sh = 0;
    s->translated = 0, s->have_tsh = 0;
    publish(s);
}

/* Publishes the lighting for the current mode now, if there is any (the stats and stage
 * times stay the last frame's). */
static void republish(dynem_session* s)
{
    if (!s->have_sh && !(s->translated && s->have_tsh)) return;
    dynem_frame_stats fs = s->next.stats;
    derive_lighting(s, &fs);
    publish(s);
}

static dynem_status apply_set_object(dynem_session* s, const float p[3], int move)
{
    dynem_status st = DYNEM_OK;
    if (move < 0) { /* back to the EM's own lighting */
        s->translated = 0, s->have_tsh = 0;
        republish(s);
        return DYNEM_OK;
    }
    dynem_em_view em;
    dynem_acquirer_em(s->acq, &em);
    if (move == DYNEM_MOVE_PERMANENT) {
        s->translated = 0, s->have_tsh = 0;
        if (em.known_count == 0) return apply_set_origin(s, p); /* nothing to carry over */
        if ((st = translate_em(s, p)) != DYNEM_OK) return st;
        dynem_em_view v = translated_view(s);
        if ((st = dynem_acquirer_set_em(s->acq, &v)) != DYNEM_OK) return st;
        s->needs_full_projection = 1;
        int updated = 0;
        s->have_sh = 0;
        if ((st = update_sh(s, &updated)) != DYNEM_OK) return st;
        republish(s);
        return DYNEM_OK;
    }
    memcpy(s->object_pos, p, sizeof s->object_pos);
    s->translated = 1;
    if ((st = refresh_translation(s, s->next.stats.timestamp)) != DYNEM_OK) {
        s->translated = 0, s->have_tsh = 0;
        return st;
    }
    republish(s);
    return DYNEM_OK;
}

static dynem_status process_item(dynem_session* s, const item* it)
{
    switch (it->kind) {
    case ITEM_COLOUR: return dynem_acquirer_submit_colour(s->acq, &it->colour);
    case ITEM_DEPTH: return it->is_image ? process_depth_image(s, &it->image) : process_depth(s, &it->depth);
    case ITEM_SET_ORIGIN: return apply_set_origin(s, it->origin);
    case ITEM_RESET: apply_reset(s); return DYNEM_OK;
    case ITEM_SET_OBJECT: return apply_set_object(s, it->origin, it->move);
    }
    return DYNEM_ERROR_INTERNAL;
}

/* ---------------------------------------------------------------- queue */

static void free_item_list(item* it)
{
    while (it) {
        item* n = it->next;
        free(it->data);
        free(it);
        it = n;
    }
}

/* caller holds lock */
static void recycle(dynem_session* s, item* it)
{
    it->next = s->free_items;
    s->free_items = it;
}

/* An item whose buffer holds at least `bytes`, from the free list or new. */
static item* take_item(dynem_session* s, item_kind kind, size_t bytes)
{
    pthread_mutex_lock(&s->lock);
    item* it = s->free_items;
    if (it) s->free_items = it->next;
    pthread_mutex_unlock(&s->lock);
    if (!it && !(it = calloc(1, sizeof *it))) return NULL;
    if (bytes > it->capacity) {
        uint8_t* p = malloc(bytes);
        if (!p) {
            pthread_mutex_lock(&s->lock);
            recycle(s, it);
            pthread_mutex_unlock(&s->lock);
            return NULL;
        }
        free(it->data);
        it->data = p;
        it->capacity = bytes;
    }
    it->kind = kind;
    it->is_image = 0;
    it->next = NULL;
    return it;
}

/* caller holds lock: unlinks the oldest queued depth frame. */
static void drop_oldest_depth(dynem_session* s)
{
    for (item **link = &s->head, *prev = NULL; *link; prev = *link, link = &(*link)->next) {
        if ((*link)->kind != ITEM_DEPTH) continue;
        item* it = *link;
        *link = it->next;
        if (s->tail == it) s->tail = prev;
        recycle(s, it);
        s->queued_depth--;
        s->stats.depth_dropped++;
        return;
    }
}

/* caller holds lock: a queued colour frame followed by colour_buffer newer colour frames,
 * with no other item between them, would be evicted from the pairing ring before any
 * depth frame could use it: drop it. Runs grow at a colour push, and merge when a depth
 * frame between them is dropped. */
static void trim_colour_runs(dynem_session* s)
{
    item* prev = NULL;
    for (item** link = &s->head; *link;) {
        item* it = *link;
        int newer = 0;
        for (item* n = it->next; n && n->kind == ITEM_COLOUR && newer < s->colour_buffer; n = n->next) newer++;
        if (it->kind == ITEM_COLOUR && newer >= s->colour_buffer) {
            *link = it->next;
            if (s->tail == it) s->tail = prev;
            recycle(s, it);
            s->stats.colour_dropped++;
            continue;
        }
        prev = it;
        link = &it->next;
    }
}

static void enqueue(dynem_session* s, item* it)
{
    pthread_mutex_lock(&s->lock);
    if (it->kind == ITEM_DEPTH && s->queued_depth >= (uint32_t)s->d.queue_depth) drop_oldest_depth(s);
    if (s->tail) s->tail->next = it;
    else s->head = it;
    s->tail = it;
    if (it->kind == ITEM_DEPTH) s->queued_depth++, s->stats.depth_pushed++;
    if (it->kind == ITEM_COLOUR) s->stats.colour_pushed++;
    trim_colour_runs(s);
    pthread_cond_signal(&s->work);
    pthread_mutex_unlock(&s->lock);
}

static void* worker_main(void* arg)
{
    dynem_session* s = arg;
    pthread_mutex_lock(&s->lock);
    while (!s->stop) {
        item* it = s->head;
        if (!it) {
            pthread_cond_broadcast(&s->idle);
            pthread_cond_wait(&s->work, &s->lock);
            continue;
        }
        s->head = it->next;
        if (!s->head) s->tail = NULL;
        if (it->kind == ITEM_DEPTH) s->queued_depth--;
        s->busy = 1;
        pthread_mutex_unlock(&s->lock);
        dynem_status st = process_item(s, it);
        if (st != DYNEM_OK) record_failure(s, st);
        pthread_mutex_lock(&s->lock);
        recycle(s, it);
        s->busy = 0;
    }
    pthread_mutex_unlock(&s->lock);
    return NULL;
}

/* ---------------------------------------------------------------- push */

static dynem_status check_session(const dynem_session* s, const void* arg, const char* fn, const char* what)
{
    if (!s) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: session is NULL", fn);
    if (!arg) return dynem__fail(s->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s is NULL", fn, what);
    return DYNEM_OK;
}

/* The acquirer's frame-level checks, at push time. */
static dynem_status check_colour(dynem_session* s, dynem_colour_frame* c)
{
    char buf[160];
    const char* p = dynem__colour_frame_problem(c, buf, sizeof buf);
    return p ? dynem__fail(s->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_push_colour: %s", p) : DYNEM_OK;
}

static dynem_status check_depth(dynem_session* s, const dynem_depth_frame* d)
{
    char buf[128];
    const char* p = dynem__acquirer_depth_frame_problem(s->acq, d, buf, sizeof buf);
    return p ? dynem__fail(s->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_push_depth: %s", p) : DYNEM_OK;
}

/* The acquirer's whole-image checks (defaults filled in); *depth_bytes the bytes of the tight
 * copy of the depth rows and *confidence_bytes of the confidence rows (0 without). */
static dynem_status check_depth_image(dynem_session* s, dynem_depth_image* img, size_t* depth_bytes,
                                      size_t* confidence_bytes)
{
    char buf[320];
    int k;
    const char* p = dynem__acquirer_depth_image_problem(s->acq, img, &k, buf, sizeof buf);
    if (p) return dynem__fail(s->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_push_depth_image: %s", p);
    const size_t pixels = (size_t)img->camera.width * img->camera.height;
    *depth_bytes = pixels * dynem__depth_sample_bytes(img->format);
    *confidence_bytes = img->confidence ? pixels : 0;
    return DYNEM_OK;
}

/* Synchronous mode: the frame passed the push checks and is processed now. */
static void count_sync_push(dynem_session* s, int depth)
{
    pthread_mutex_lock(&s->lock);
    if (depth) s->stats.depth_pushed++;
    else s->stats.colour_pushed++;
    pthread_mutex_unlock(&s->lock);
}

/* Copies rows of `row` bytes, `stride` apart, tightly into dst. */
static void copy_rows(uint8_t* dst, const uint8_t* src, size_t row, int stride, int rows)
{
    for (int y = 0; y < rows; ++y) memcpy(dst + row * y, src + (size_t)stride * y, row);
}

/* Copies a checked image's depth and confidence rows tightly into it->data. */
static void copy_depth_image(item* it, const dynem_depth_image* img, size_t depth_bytes)
{
    const int w = img->camera.width, h = img->camera.height;
    const size_t row = depth_bytes / (size_t)h;
    it->is_image = 1;
    it->image = *img;
    copy_rows(it->data, img->depth, row, img->depth_stride, h);
    it->image.depth = it->data;
    it->image.depth_stride = (int)row;
    if (!img->confidence) return;
    copy_rows(it->data + depth_bytes, img->confidence, (size_t)w, img->confidence_stride, h);
    it->image.confidence = it->data + depth_bytes;
    it->image.confidence_stride = w;
}

dynem_status dynem_session_push_colour(dynem_session* s, const dynem_colour_frame* frame)
{
    dynem_status st = check_session(s, frame, "dynem_session_push_colour", "frame");
    if (st != DYNEM_OK) return st;
    dynem_colour_frame c;
    if ((st = dynem__read_desc(s->ctx, &c, sizeof c, frame, "dynem_colour_frame")) != DYNEM_OK ||
        (st = check_colour(s, &c)) != DYNEM_OK)
        return st;
    align_pose(s, c.camera.pose);
    if (s->d.synchronous) {
        count_sync_push(s, 0);
        if ((st = dynem_acquirer_submit_colour(s->acq, &c)) != DYNEM_OK) record_failure(s, st);
        return st;
    }
    item* it = take_item(s, ITEM_COLOUR, dynem__colour_copy_bytes(&c));
    if (!it) return dynem__fail(s->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_session_push_colour: out of memory");
    dynem__colour_copy(&c, it->data, &it->colour); /* YUV420 as NV21: the acquirer's own copy does the same */
    enqueue(s, it);
    return DYNEM_OK;
}

dynem_status dynem_session_push_depth(dynem_session* s, const dynem_depth_frame* frame)
{
    const char* fn = "dynem_session_push_depth";
    dynem_status st = check_session(s, frame, fn, "frame");
    if (st != DYNEM_OK) return st;
    dynem_depth_frame d;
    if ((st = dynem__read_desc(s->ctx, &d, sizeof d, frame, "dynem_depth_frame")) != DYNEM_OK ||
        (st = check_depth(s, &d)) != DYNEM_OK)
        return st;
    align_pose(s, d.camera.pose);
    if (s->d.synchronous) {
        count_sync_push(s, 1);
        if ((st = process_depth(s, &d)) != DYNEM_OK) record_failure(s, st);
        return st;
    }
    size_t bytes = (size_t)d.point_count * 4 * sizeof(float);
    item* it = take_item(s, ITEM_DEPTH, bytes);
    if (!it) return dynem__fail(s->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    it->depth = d;
    if (bytes) memcpy(it->data, d.points, bytes);
    it->depth.points = (const float*)(void*)it->data;
    enqueue(s, it);
    return DYNEM_OK;
}

dynem_status dynem_session_push_depth_image(dynem_session* s, const dynem_depth_image* image)
{
    const char* fn = "dynem_session_push_depth_image";
    dynem_status st = check_session(s, image, fn, "image");
    if (st != DYNEM_OK) return st;
    dynem_depth_image img;
    size_t depth_bytes = 0, confidence_bytes = 0;
    if ((st = dynem__read_desc(s->ctx, &img, sizeof img, image, "dynem_depth_image")) != DYNEM_OK ||
        (st = check_depth_image(s, &img, &depth_bytes, &confidence_bytes)) != DYNEM_OK)
        return st;
    align_pose(s, img.camera.pose);
    if (s->d.synchronous) {
        count_sync_push(s, 1);
        if ((st = process_depth_image(s, &img)) != DYNEM_OK) record_failure(s, st);
        return st;
    }
    item* it = take_item(s, ITEM_DEPTH, depth_bytes + confidence_bytes);
    if (!it) return dynem__fail(s->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    copy_depth_image(it, &img, depth_bytes);
    enqueue(s, it);
    return DYNEM_OK;
}

/* A world point the session accepts: finite, each |component| ≤ 1e6 m. */
static dynem_status check_point(const dynem_session* s, const float p[3], const char* fn, const char* what)
{
    for (int k = 0; k < 3; ++k)
        if (!(fabsf(p[k]) <= 1e6f))
            return dynem__fail(s->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s[%d] = %g is not finite or beyond 1e6 m", fn,
                               what, k, (double)p[k]);
    return DYNEM_OK;
}

dynem_status dynem_session_set_origin(dynem_session* s, const float origin[3])
{
    dynem_status st = check_session(s, origin, "dynem_session_set_origin", "origin");
    if (st == DYNEM_OK) st = check_point(s, origin, "dynem_session_set_origin", "origin");
    if (st != DYNEM_OK) return st;
    float o[3];
    to_aligned(s, origin, o);
    if (s->d.synchronous) return apply_set_origin(s, o);
    item* it = take_item(s, ITEM_SET_ORIGIN, 0);
    if (!it) return dynem__fail(s->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_session_set_origin: out of memory");
    memcpy(it->origin, o, sizeof it->origin);
    enqueue(s, it);
    return DYNEM_OK;
}

dynem_status dynem_session_set_object_position(dynem_session* s, const float position[3], dynem_object_move mode)
{
    const char* fn = "dynem_session_set_object_position";
    if (!s) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: session is NULL", fn);
    if (position && mode != DYNEM_MOVE_TEMPORARY && mode != DYNEM_MOVE_PERMANENT)
        return dynem__fail(s->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: mode %d is neither TEMPORARY nor PERMANENT", fn,
                           (int)mode);
    dynem_status st = position ? check_point(s, position, fn, "position") : DYNEM_OK;
    if (st != DYNEM_OK) return st;
    float p[3] = {0, 0, 0};
    if (position) to_aligned(s, position, p);
    int move = position ? (int)mode : -1;
    if (s->d.synchronous) return apply_set_object(s, p, move);
    item* it = take_item(s, ITEM_SET_OBJECT, 0);
    if (!it) return dynem__fail(s->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    memcpy(it->origin, p, sizeof it->origin);
    it->move = move;
    enqueue(s, it);
    return DYNEM_OK;
}

dynem_status dynem_session_reset(dynem_session* s)
{
    if (!s) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_reset: session is NULL");
    if (s->d.synchronous) return apply_reset(s), DYNEM_OK;
    item* it = take_item(s, ITEM_RESET, 0);
    if (!it) return dynem__fail(s->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_session_reset: out of memory");
    enqueue(s, it);
    return DYNEM_OK;
}

/* desc.up as a unit vector (0,0,0: +Y), what the state file records. */
static void unit_up(const dynem_session* s, float up[3])
{
    const float* u = s->d.up;
    double len = sqrt((double)u[0] * u[0] + (double)u[1] * u[1] + (double)u[2] * u[2]);
    for (int k = 0; k < 3; ++k) up[k] = len > 0 ? (float)(u[k] / len) : k == 1;
}

dynem_status dynem_session_save(dynem_session* s, const char* path)
{
    if (!s) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_save: session is NULL");
    dynem_session_flush(s); /* the worker is idle now: the acquirer is the caller's */
    float up[3];
    unit_up(s, up);
    return dynem__acquirer_save_up(s->acq, path, up);
}

dynem_status dynem_session_state_up(const char* path, float up[3]) { return dynem__state_file_up(NULL, path, up); }

dynem_status dynem_session_load(dynem_session* s, const char* path)
{
    if (!s) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_load: session is NULL");
    dynem_session_flush(s);
    float up[3];
    unit_up(s, up);
    dynem_status st = dynem__acquirer_load_up(s->acq, path, up);
    if (st != DYNEM_OK) return st;
    s->translated = 0, s->have_tsh = 0;
    s->needs_full_projection = 1;
    s->have_sh = 0;
    int updated = 0;
    st = update_sh(s, &updated);
    if (updated) republish(s);
    else publish(s); /* an empty EM: no lighting (as after reset) */
    return st;
}

dynem_status dynem_session_flush(dynem_session* s)
{
    if (!s) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_flush: session is NULL");
    pthread_mutex_lock(&s->lock);
    while (s->has_thread && (s->head || s->busy)) pthread_cond_wait(&s->idle, &s->lock);
    pthread_mutex_unlock(&s->lock);
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- readers */

/* Copies the first n bytes of the published snapshot under snap_lock (never torn); 0
 * when there is none (before the first accepted frame, after reset). */
static int copy_snapshot(const dynem_session* s, dynem_session_lighting* out, size_t n)
{
    dynem_session* m = (dynem_session*)s; /* the lock is not part of the logical state */
    pthread_mutex_lock(&m->snap_lock);
    int have = m->have_published;
    if (have) memcpy(out, &m->published, n);
    pthread_mutex_unlock(&m->snap_lock);
    return have;
}

dynem_status dynem_session_lighting_get(const dynem_session* s, dynem_session_lighting* out)
{
    dynem_status st = check_session(s, out, "dynem_session_lighting_get", "out");
    if (st != DYNEM_OK) return st;
    size_t n;
    if ((st = dynem__caller_struct_size(s->ctx, out, sizeof *out, "dynem_session_lighting", &n)) != DYNEM_OK) return st;
    int have = copy_snapshot(s, out, n);
    out->struct_size = (uint32_t)n;
    if (!have) return dynem__fail(s->ctx, DYNEM_ERROR_NO_DATA, "dynem_session_lighting_get: no accepted frame yet");
    return DYNEM_OK;
}

dynem_status dynem_session_stats_get(const dynem_session* s, dynem_session_stats* out)
{
    dynem_status st = check_session(s, out, "dynem_session_stats_get", "out");
    if (st != DYNEM_OK) return st;
    size_t n;
    if ((st = dynem__caller_struct_size(s->ctx, out, sizeof *out, "dynem_session_stats", &n)) != DYNEM_OK) return st;
    dynem_session* m = (dynem_session*)s;
    pthread_mutex_lock(&m->lock);
    m->stats.queued_depth = m->queued_depth;
    memcpy(out, &m->stats, n);
    pthread_mutex_unlock(&m->lock);
    out->struct_size = (uint32_t)n;
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- drawing */

dynem_status dynem_session_draw(const dynem_session* s, dynem_renderer* renderer, const dynem_render_asset* asset,
                                const dynem_render_frame_desc* frame)
{
    const char* fn = "dynem_session_draw";
    dynem_status st = check_session(s, renderer, fn, "renderer");
    if (st == DYNEM_OK) st = check_session(s, asset, fn, "asset");
    if (st == DYNEM_OK) st = check_session(s, frame, fn, "frame");
    if (st != DYNEM_OK) return st;
    dynem_render_frame_desc d;
    if ((st = dynem__read_desc(s->ctx, &d, sizeof d, frame, "dynem_render_frame_desc")) != DYNEM_OK) return st;
    dynem_session_lighting l; /* a local copy: the worker may publish while the renderer draws */
    if (!copy_snapshot(s, &l, sizeof l))
        return dynem__fail(s->ctx, DYNEM_ERROR_NO_DATA, "%s: no accepted frame yet, nothing drawn", fn);
    /* the renderer takes the SH in the caller's world (it turns them into the object's
     * frame by the model matrix) */
    float world_sh[DYNEM_SH_MAX_COEFFS][3];
    if (s->rotated && (st = dynem_session_lighting_world_sh(&l, world_sh)) != DYNEM_OK) return st;
    d.sh_bands = l.bands;
    d.sh = (const float(*)[3])(s->rotated ? world_sh : l.sh);
    d.shade_bands = l.shade_bands;
    d.correction = l.correction;
    return dynem_render_asset_draw(renderer, asset, &d);
}

dynem_status dynem_session_lighting_world_sh(const dynem_session_lighting* l, float (*world_sh)[3])
{
    if (!l || !world_sh)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_lighting_world_sh: NULL argument");
    if (l->bands < 1 || l->bands > DYNEM_SH_MAX_BANDS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_lighting_world_sh: bands %d outside [1, %d]",
                           l->bands, DYNEM_SH_MAX_BANDS);
    static const float identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    if (!memcmp(l->world_to_lighting, identity, sizeof identity)) /* +Y: the coefficients, bit for bit */
        return memcpy(world_sh, l->sh, sizeof(float[3]) * l->bands * l->bands), DYNEM_OK;
    /* the snapshot's SH are in the gravity-aligned frame: L_world(d) = L_aligned(R d), i.e.
     * dynem_sh_rotate by Rᵀ, whose column-major array is R's row-major one */
    return dynem_sh_rotate(l->bands, l->world_to_lighting, (const float(*)[3])l->sh, world_sh);
}

/* ---------------------------------------------------------------- lifetime */

static dynem_status resolve_desc(dynem_context* ctx, const dynem_session_desc* in, dynem_session_desc* d)
{
    dynem_status st = dynem__read_desc(ctx, d, sizeof *d, in, "dynem_session_desc");
    if (st != DYNEM_OK) return st;
    const char* fn = "dynem_session_create";
    if (d->bands == 0) d->bands = 5;
    if (d->queue_depth == 0) d->queue_depth = 4;
    if (d->bands < 1 || d->bands > DYNEM_SH_MAX_BANDS)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.bands %d outside [1, %d]", fn, d->bands,
                           DYNEM_SH_MAX_BANDS);
    if (!(d->band_tolerance >= 0 && d->band_tolerance < 1))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.band_tolerance %g outside [0, 1)", fn,
                           d->band_tolerance);
    if ((unsigned)d->window > DYNEM_SH_WINDOW_AUTO || !(d->window_width >= 0 && d->window_width < 1e6))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.window %d / window_width %g invalid", fn,
                           (int)d->window, d->window_width);
    if (d->synchronous != 0 && d->synchronous != 1)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.synchronous %d is not 0 or 1", fn,
                           d->synchronous);
    if (d->sh_level < 0 || d->sh_level > 4096)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.sh_level %d outside [0, 4096]", fn,
                           d->sh_level);
    if ((unsigned)d->unseen > DYNEM_SH_UNSEEN_LATITUDE)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.unseen %d is not a dynem_sh_unseen", fn,
                           (int)d->unseen);
    if ((unsigned)d->translate_operator > DYNEM_TRANSLATE_GARDNER || !(d->translate_period >= 0 && d->translate_period < 1e9))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.translate_operator %d / translate_period %g invalid",
                           fn, (int)d->translate_operator, d->translate_period);
    float rot[9];
    if (dynem_up_rotation(d->up, rot) != DYNEM_OK)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.up (%g, %g, %g) is not finite or too short (all "
                           "zero = +Y)", fn, (double)d->up[0], (double)d->up[1], (double)d->up[2]);
    if (d->queue_depth < 1 || d->queue_depth > DYNEM_SESSION_MAX_QUEUE)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.queue_depth %d outside [1, %d]", fn,
                           d->queue_depth, DYNEM_SESSION_MAX_QUEUE);
    return DYNEM_OK;
}

dynem_status dynem_session_create(dynem_context* ctx, const dynem_session_desc* desc, dynem_session** out)
{
    if (!out) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_create: out is NULL");
    *out = NULL;
    if (!ctx) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_session_create: ctx is NULL");
    dynem_session_desc d;
    dynem_status st = resolve_desc(ctx, desc, &d);
    if (st != DYNEM_OK) return st;
    dynem_session* s = calloc(1, sizeof *s);
    if (!s) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_session_create: out of memory");
    s->ctx = ctx;
    s->d = d;
    dynem_up_rotation(d.up, s->rot); /* checked by resolve_desc */
    static const float identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    s->rotated = memcmp(s->rot, identity, sizeof identity) != 0;
    to_aligned(s, d.acquirer.origin, s->d.acquirer.origin);
    s->colour_buffer = d.acquirer.colour_buffer ? d.acquirer.colour_buffer : DYNEM_DEFAULT_COLOUR_BUFFER;
    s->needs_full_projection = 1;
    s->next.struct_size = sizeof s->next;
    s->next.bands = d.bands;
    pthread_mutex_init(&s->lock, NULL);
    pthread_mutex_init(&s->snap_lock, NULL);
    pthread_cond_init(&s->work, NULL);
    pthread_cond_init(&s->idle, NULL);
    s->stats.struct_size = sizeof s->stats;
    if ((st = dynem_acquirer_create(ctx, &s->d.acquirer, &s->acq)) != DYNEM_OK) {
        dynem_session_destroy(s);
        return st;
    }
    if (!(s->coeffs = calloc((size_t)d.bands * d.bands, sizeof *s->coeffs))) {
        dynem_session_destroy(s);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_session_create: out of memory");
    }
    if (!d.synchronous) {
        if (pthread_create(&s->thread, NULL, worker_main, s) != 0) {
            dynem_session_destroy(s);
            return dynem__fail(ctx, DYNEM_ERROR_INTERNAL, "dynem_session_create: cannot start the worker thread");
        }
        s->has_thread = 1;
    }
    *out = s;
    return DYNEM_OK;
}

void dynem_session_destroy(dynem_session* s)
{
    if (!s) return;
    if (s->has_thread) {
        pthread_mutex_lock(&s->lock);
        s->stop = 1;
        pthread_cond_signal(&s->work);
        pthread_mutex_unlock(&s->lock);
        pthread_join(s->thread, NULL);
    }
    free_item_list(s->head);
    free_item_list(s->free_items);
    dynem_sh_projector_destroy(s->projector);
    dynem_sh_projector_destroy(s->tproj);
    dynem_acquirer_destroy(s->acq);
    free(s->coeffs), free(s->tcoeffs);
    free(s->tem.colour), free(s->tem.depth), free(s->tem.known);
    pthread_cond_destroy(&s->idle);
    pthread_cond_destroy(&s->work);
    pthread_mutex_destroy(&s->snap_lock);
    pthread_mutex_destroy(&s->lock);
    free(s);
}

const dynem_acquirer* dynem_session_acquirer(const dynem_session* s) { return s ? s->acq : NULL; }
