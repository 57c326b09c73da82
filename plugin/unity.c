/* unity.c — Unity native rendering plugin (dynem/unity.h): UnityPluginLoad/Unload, the
 * device-event handler, the render-event callbacks (CREATE / DRAW / RELEASE) over a
 * dynem_renderer + dynem_render_asset + dynem_session_draw, and the main-thread setters.
 * The draw data arrive in Unity's left-handed world and are converted to dynem's at each
 * DRAW (view · S, S · model, S = diag(1, 1, −1, 1)). */
#include "dynem/unity.h"
#include "dynem/render.h"
#include "internal.h"

#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define GL_VIEWPORT_ENUM 0x0BA2u

/* Failures logged once per kind per load (render events run every frame). */
enum {
    ONCE_LOADER = 1u << 0, ONCE_RENDERER = 1u << 1, ONCE_NO_PATH = 1u << 2, ONCE_ASSET = 1u << 3,
    ONCE_NOT_CREATED = 1u << 4, ONCE_NO_DRAW = 1u << 5, ONCE_NO_SESSION = 1u << 6, ONCE_DRAW = 1u << 7,
    ONCE_TWICE = 1u << 8, ONCE_BAD_DATA = 1u << 9
};

typedef dynem_gl_proc (*proc_address_fn)(const char* name);
typedef void* (*current_context_fn)(void);
typedef void (*get_integerv_fn)(unsigned pname, int32_t* data);

static pthread_mutex_t data_lock = PTHREAD_MUTEX_INITIALIZER;    /* setters vs events */
static pthread_mutex_t session_lock = PTHREAD_MUTEX_INITIALIZER; /* held while drawing */
static pthread_mutex_t log_lock = PTHREAD_MUTEX_INITIALIZER;

static struct {
    dynem_log_fn func;
    void* user_data;
} host_log;

static struct {
    /* under data_lock */
    int loaded, supported, event_base;
    dynem_unity_graphics* graphics;
    char* asset_path;
    dynem_unity_draw draw;
    int has_draw;
    /* under session_lock */
    dynem_session* session;
    /* load/unload (main) and render thread, never at once */
    dynem_context* ctx;   /* the plugin's log lines */
    dynem_context* quiet; /* renderer: failures are reported once by this file */
    unsigned logged;
    /* render thread */
    void* gl_library;
    proc_address_fn proc_address;
    get_integerv_fn get_integerv;
    dynem_renderer* renderer;
    dynem_render_asset* asset;
    char* asset_loaded_from; /* the path g.asset was loaded from */
} g;

/* ---------------------------------------------------------------- logging */

static void log_sink(dynem_log_level level, const char* message, void* user_data)
{
    (void)user_data;
    pthread_mutex_lock(&log_lock);
    dynem_log_fn func = host_log.func;
    void* user = host_log.user_data;
    pthread_mutex_unlock(&log_lock);
    if (func) func(level, message, user);
    else fprintf(stderr, "%s\n", message);
}

static void plugin_log(dynem_log_level level, const char* fmt, ...) DYNEM_PRINTF(2, 3);
static void plugin_log(dynem_log_level level, const char* fmt, ...)
{
    char line[512] = "dynem: ";
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line + 7, sizeof line - 7, fmt, ap);
    va_end(ap);
    if (g.ctx) dynem_log(g.ctx, level, line);
    else log_sink(level, line, NULL);
}

/* Logs `message` (with the library's last error if with_error) the first time `kind` fails. */
static void log_once(unsigned kind, const char* message, int with_error)
{
    if (g.logged & kind) return;
    g.logged |= kind;
    if (with_error) plugin_log(DYNEM_LOG_ERROR, "%s: %s", message, dynem_last_error());
    else plugin_log(DYNEM_LOG_WARN, "%s", message);
}

void dynem_unity_set_logger(dynem_log_fn func, void* user_data)
{
    pthread_mutex_lock(&log_lock);
    host_log.func = func;
    host_log.user_data = user_data;
    pthread_mutex_unlock(&log_lock);
}

/* ---------------------------------------------------------------- device events */

static const char* renderer_name(int id)
{
    switch (id) {
    case DYNEM_UNITY_RENDERER_D3D11: return "Direct3D11";
    case DYNEM_UNITY_RENDERER_NULL: return "Null";
    case DYNEM_UNITY_RENDERER_OPENGLES30: return "OpenGLES30";
    case DYNEM_UNITY_RENDERER_METAL: return "Metal";
    case DYNEM_UNITY_RENDERER_OPENGLCORE: return "OpenGLCore";
    case DYNEM_UNITY_RENDERER_D3D12: return "Direct3D12";
    case DYNEM_UNITY_RENDERER_VULKAN: return "Vulkan";
    default: return "unknown";
    }
}

static void on_device_event(int event_type)
{
    pthread_mutex_lock(&data_lock);
    dynem_unity_graphics* graphics = g.graphics;
    pthread_mutex_unlock(&data_lock);
    if (!graphics) return;
    int supported = 0;
    if (event_type == DYNEM_UNITY_DEVICE_INITIALIZE) {
        int id = graphics->GetRenderer ? graphics->GetRenderer() : -1;
        supported = id == DYNEM_UNITY_RENDERER_OPENGLES30 || id == DYNEM_UNITY_RENDERER_OPENGLCORE;
        if (!supported)
            plugin_log(DYNEM_LOG_ERROR,
                       "Unity renderer %s (%d) is not supported (OpenGLES30 and OpenGLCore are); nothing will be drawn",
                       renderer_name(id), id);
    } else if (event_type != DYNEM_UNITY_DEVICE_SHUTDOWN) {
        return; /* BeforeReset / AfterReset: GL objects survive */
    }
    /* Shutdown: the device is gone, no GL call until the next Initialize */
    pthread_mutex_lock(&data_lock);
    g.supported = supported;
    pthread_mutex_unlock(&data_lock);
}

/* ---------------------------------------------------------------- load / unload */

static void clear_settings(void)
{
    pthread_mutex_lock(&data_lock);
    free(g.asset_path);
    g.asset_path = NULL;
    g.has_draw = 0;
    pthread_mutex_unlock(&data_lock);
    pthread_mutex_lock(&session_lock);
    g.session = NULL;
    pthread_mutex_unlock(&session_lock);
}

void UnityPluginLoad(dynem_unity_interfaces* interfaces)
{
    if (!interfaces || !interfaces->GetInterfaceSplit) {
        plugin_log(DYNEM_LOG_ERROR, "UnityPluginLoad: IUnityInterfaces is NULL; the plugin stays inactive");
        return;
    }
    if (g.loaded) {
        plugin_log(DYNEM_LOG_WARN, "UnityPluginLoad: already loaded; ignored");
        return;
    }
    dynem_unity_graphics* graphics =
        interfaces->GetInterfaceSplit(DYNEM_UNITY_GRAPHICS_GUID_HIGH, DYNEM_UNITY_GRAPHICS_GUID_LOW);
    if (!graphics || !graphics->RegisterDeviceEventCallback || !graphics->ReserveEventIDRange) {
        plugin_log(DYNEM_LOG_ERROR, "UnityPluginLoad: no IUnityGraphics interface; the plugin stays inactive");
        return;
    }
    dynem_context_desc cd = {.struct_size = sizeof cd, .logger = {.func = log_sink}};
    if (dynem_context_create(&cd, &g.ctx) != DYNEM_OK || dynem_context_create(NULL, &g.quiet) != DYNEM_OK) {
        plugin_log(DYNEM_LOG_ERROR, "UnityPluginLoad: %s", dynem_last_error());
        dynem_context_destroy(g.ctx);
        g.ctx = NULL;
        return;
    }
    g.logged = 0;
    int base = graphics->ReserveEventIDRange(3);
    pthread_mutex_lock(&data_lock);
    g.graphics = graphics;
    g.event_base = base;
    g.loaded = 1;
    pthread_mutex_unlock(&data_lock);
    graphics->RegisterDeviceEventCallback(on_device_event);
    /* a plugin not named GfxPlugin* is loaded after the device exists: Unity's own
     * Initialize event has gone by */
    on_device_event(DYNEM_UNITY_DEVICE_INITIALIZE);
}

static void unload_gl_library(void)
{
    if (g.gl_library) dlclose(g.gl_library);
    g.gl_library = NULL;
    g.proc_address = NULL;
    g.get_integerv = NULL;
}

void UnityPluginUnload(void)
{
    pthread_mutex_lock(&data_lock);
    dynem_unity_graphics* graphics = g.loaded ? g.graphics : NULL;
    g.loaded = g.supported = 0;
    g.graphics = NULL;
    pthread_mutex_unlock(&data_lock);
    if (!graphics) return;
    if (graphics->UnregisterDeviceEventCallback) graphics->UnregisterDeviceEventCallback(on_device_event);
    if (g.renderer || g.asset)
        plugin_log(DYNEM_LOG_WARN, "UnityPluginUnload: GL objects still alive (no RELEASE event issued): "
                                   "dropped without GL calls (only the render thread may release them)");
    g.renderer = NULL;
    g.asset = NULL;
    free(g.asset_loaded_from);
    g.asset_loaded_from = NULL;
    unload_gl_library();
    clear_settings();
    dynem_context_destroy(g.ctx);
    dynem_context_destroy(g.quiet);
    g.ctx = g.quiet = NULL;
}

/* ---------------------------------------------------------------- render thread */

static void* open_symbol(void* library, const char* name)
{
    return library ? dlsym(library, name) : NULL;
}

/* The platform GL loader, looked up at run time: EGL when an EGL context is current
 * (Android, Linux EGL), else desktop GLX. Android's EGL has no soname version
 * (libEGL.so); Linux ships the versioned libEGL.so.1 (the bare name only with -dev). */
static int resolve_gl_loader(void)
{
    void* egl = dlopen("libEGL.so.1", RTLD_NOW | RTLD_LOCAL);
    if (!egl) egl = dlopen("libEGL.so", RTLD_NOW | RTLD_LOCAL);
    current_context_fn egl_current = NULL;
    proc_address_fn egl_proc = NULL;
    void* sym = open_symbol(egl, "eglGetCurrentContext");
    memcpy(&egl_current, &sym, sizeof sym);
    sym = open_symbol(egl, "eglGetProcAddress");
    memcpy(&egl_proc, &sym, sizeof sym);
    if (egl_current && egl_proc && egl_current()) {
        g.gl_library = egl, g.proc_address = egl_proc;
        return 1;
    }
    if (egl) dlclose(egl);
    void* glx = dlopen("libGL.so.1", RTLD_NOW | RTLD_LOCAL);
    sym = open_symbol(glx, "glXGetProcAddressARB");
    if (!sym) {
        if (glx) dlclose(glx);
        return 0;
    }
    memcpy(&g.proc_address, &sym, sizeof sym);
    g.gl_library = glx;
    return 1;
}

static dynem_gl_proc gl_loader(const char* name, void* user_data)
{
    (void)user_data;
    return g.proc_address ? g.proc_address(name) : NULL;
}

static void release_gl(void)
{
    dynem_render_asset_destroy(g.asset);
    dynem_renderer_destroy(g.renderer);
    g.asset = NULL;
    g.renderer = NULL;
    free(g.asset_loaded_from);
    g.asset_loaded_from = NULL;
    unload_gl_library();
}

/* The renderer, once per CREATE … RELEASE; 0 when there is none (logged). */
static int ensure_renderer(void)
{
    if (g.renderer) return 1;
    if (!resolve_gl_loader()) {
        log_once(ONCE_LOADER,
                 "CREATE event: no GL loader (no EGL context current, no libGL.so.1 glXGetProcAddressARB)", 0);
        return 0;
    }
    dynem_renderer_desc rd = {.struct_size = sizeof rd, .get_proc_address = gl_loader};
    if (dynem_renderer_create(g.quiet, &rd, &g.renderer) != DYNEM_OK) {
        log_once(ONCE_RENDERER, "CREATE event: renderer", 1);
        release_gl();
        return 0;
    }
    dynem_gl_proc get_integerv = gl_loader("glGetIntegerv", NULL);
    memcpy(&g.get_integerv, &get_integerv, sizeof get_integerv);
    return 1;
}

/* CREATE: the renderer if there is none, then the asset from the path set last, when none
 * is loaded or the path changed since the last load, so a CREATE issued before the path was
 * set or one whose load failed is retried by the next. A failed load keeps the asset loaded
 * before (if any). After a successful load, the CREATE / DRAW failures are logged again. */
static void create_gl(void)
{
    if (!ensure_renderer()) return;
    pthread_mutex_lock(&data_lock);
    char* path = g.asset_path ? strdup(g.asset_path) : NULL;
    pthread_mutex_unlock(&data_lock);
    if (!path) {
        log_once(ONCE_NO_PATH, "CREATE event: no asset path set (dynem_unity_set_asset_path)", 0);
        return;
    }
    if (g.asset && !strcmp(path, g.asset_loaded_from)) {
        log_once(ONCE_TWICE, "CREATE event: the asset of this path is loaded already; ignored", 0);
        free(path);
        return;
    }
    dynem_render_asset* asset = NULL;
    dynem_render_asset_desc ad = {.struct_size = sizeof ad, .path = path};
    if (dynem_render_asset_load(g.renderer, &ad, &asset) != DYNEM_OK) {
        log_once(ONCE_ASSET, "CREATE event: asset", 1);
        free(path);
        return;
    }
    dynem_render_asset_destroy(g.asset);
    free(g.asset_loaded_from);
    g.asset = asset;
    g.asset_loaded_from = path;
    g.logged &= ~(unsigned)(ONCE_NO_PATH | ONCE_ASSET | ONCE_NOT_CREATED | ONCE_TWICE);
}

static int all_finite(const float* v, int n)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static int is_zero(const float* v, int n)
{
    for (int i = 0; i < n; ++i)
        if (v[i] != 0.0f) return 0;
    return 1;
}

/* Determinant of a column-major 4×4's upper 3×3, in double. */
static double model_determinant(const float m[16])
{
    double a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], i = m[10];
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
}

/* Reads and checks a caller's draw data (setter or event data); fails through dynem__fail. */
static dynem_status read_draw(const dynem_unity_draw* src, dynem_unity_draw* out, const char* fn)
{
    dynem_status st = dynem__read_desc(NULL, out, sizeof *out, src, fn);
    if (st != DYNEM_OK) return st;
    int projection_set = 0;
    for (int i = 0; i < 16; ++i) projection_set |= out->projection[i] != 0;
    if (!all_finite(out->view, 16) || !all_finite(out->projection, 16) || !all_finite(out->model, 16) ||
        !all_finite(out->shadow_color, 3) || !isfinite(out->shadow_opacity))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: a matrix or shadow value is not finite", fn);
    if (!projection_set)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: projection is all zero (required)", fn);
    if (out->viewport[2] < 0 || out->viewport[3] < 0)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: negative viewport size %dx%d", fn,
                           out->viewport[2], out->viewport[3]);
    if (!is_zero(out->model, 16) && !(model_determinant(out->model) < 0))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                           "%s: model does not mirror (det %g): it maps the baked glTF's right-handed axes into "
                           "Unity's left-handed world, so its determinant is negative; for an object imported by "
                           "glTFast pass transform.localToWorldMatrix * Matrix4x4.Scale(new Vector3(-1, 1, 1))",
                           fn, model_determinant(out->model));
    return DYNEM_OK;
}

/* Unity's world → dynem's: S = diag(1, 1, −1, 1) (dynem/engine.h). view · S negates the
 * view's third column, S · model the model's third row; view · model (what lands on the
 * screen, and the winding) is unchanged, while the model's rotation, which turns the SH
 * lighting into the object's frame, becomes a dynem-world one. An all-zero view is Unity's
 * identity (→ S); an all-zero model is S in Unity terms (→ the dynem identity, zero). */
static void view_to_dynem(const float unity[16], float out[16])
{
    static const float identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    memcpy(out, is_zero(unity, 16) ? identity : unity, 16 * sizeof *out);
    for (int r = 0; r < 4; ++r) out[8 + r] = -out[8 + r];
}

static void model_to_dynem(const float unity[16], float out[16])
{
    memcpy(out, unity, 16 * sizeof *out);
    if (is_zero(unity, 16)) return;
    for (int c = 0; c < 4; ++c) out[4 * c + 2] = -out[4 * c + 2];
}

static dynem_render_frame_desc frame_from_draw(const dynem_unity_draw* d)
{
    dynem_render_frame_desc fd = {.struct_size = sizeof fd, .shadow_opacity = d->shadow_opacity};
    view_to_dynem(d->view, fd.view);
    memcpy(fd.projection, d->projection, sizeof fd.projection);
    model_to_dynem(d->model, fd.model);
    memcpy(fd.shadow_color, d->shadow_color, sizeof fd.shadow_color);
    memcpy(fd.viewport, d->viewport, sizeof fd.viewport);
    if (!fd.viewport[2] && !fd.viewport[3] && g.get_integerv) g.get_integerv(GL_VIEWPORT_ENUM, fd.viewport);
    fd.camera.width = fd.viewport[2], fd.camera.height = fd.viewport[3];
    return fd;
}

static void draw(const dynem_unity_draw* event_data)
{
    if (!g.renderer || !g.asset) {
        log_once(ONCE_NOT_CREATED, "DRAW event: no renderer or asset (CREATE not issued, or it failed)", 0);
        return;
    }
    dynem_unity_draw d;
    int have = 1;
    if (event_data) {
        if (read_draw(event_data, &d, "DRAW event data") != DYNEM_OK) {
            log_once(ONCE_BAD_DATA, "DRAW event data refused", 1);
            return;
        }
    } else {
        pthread_mutex_lock(&data_lock);
        d = g.draw;
        have = g.has_draw;
        pthread_mutex_unlock(&data_lock);
    }
    if (!have) {
        log_once(ONCE_NO_DRAW, "DRAW event: no draw data set (dynem_unity_set_draw)", 0);
        return;
    }
    dynem_render_frame_desc fd = frame_from_draw(&d);
    pthread_mutex_lock(&session_lock);
    dynem_status st = g.session ? dynem_session_draw(g.session, g.renderer, g.asset, &fd) : DYNEM_OK;
    int no_session = !g.session;
    pthread_mutex_unlock(&session_lock);
    if (no_session) log_once(ONCE_NO_SESSION, "DRAW event: no session set (dynem_unity_set_session)", 0);
    else if (st != DYNEM_OK && st != DYNEM_ERROR_NO_DATA) log_once(ONCE_DRAW, "DRAW event", 1);
}

static void on_render_event_and_data(int event_id, void* data)
{
    pthread_mutex_lock(&data_lock);
    int active = g.loaded && g.supported && g.event_base >= 0;
    int which = event_id - g.event_base;
    pthread_mutex_unlock(&data_lock);
    if (!active || which < 0 || which > DYNEM_UNITY_EVENT_RELEASE) return;
    switch (which) {
    case DYNEM_UNITY_EVENT_CREATE: create_gl(); break;
    case DYNEM_UNITY_EVENT_DRAW: draw(data); break;
    default: release_gl(); break;
    }
}

static void on_render_event(int event_id) { on_render_event_and_data(event_id, NULL); }

dynem_unity_render_event_fn dynem_unity_render_event_func(void) { return on_render_event; }
dynem_unity_render_event_and_data_fn dynem_unity_render_event_and_data_func(void) { return on_render_event_and_data; }

int dynem_unity_event_id(dynem_unity_event which)
{
    if ((int)which < DYNEM_UNITY_EVENT_CREATE || which > DYNEM_UNITY_EVENT_RELEASE) return -1;
    pthread_mutex_lock(&data_lock);
    int id = g.loaded && g.event_base >= 0 ? g.event_base + (int)which : -1;
    pthread_mutex_unlock(&data_lock);
    return id;
}

/* ---------------------------------------------------------------- main-thread setters */

dynem_status dynem_unity_set_session(dynem_session* session)
{
    pthread_mutex_lock(&session_lock); /* waits for a draw in progress */
    g.session = session;
    pthread_mutex_unlock(&session_lock);
    return DYNEM_OK;
}

dynem_status dynem_unity_set_asset_path(const char* baked_glb)
{
    if (!baked_glb || !*baked_glb)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_unity_set_asset_path: path is NULL or empty");
    char* copy = strdup(baked_glb);
    if (!copy) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_unity_set_asset_path: out of memory");
    pthread_mutex_lock(&data_lock);
    free(g.asset_path);
    g.asset_path = copy;
    pthread_mutex_unlock(&data_lock);
    return DYNEM_OK;
}

dynem_status dynem_unity_set_draw(const dynem_unity_draw* d)
{
    if (!d) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_unity_set_draw: draw is NULL");
    dynem_unity_draw copy;
    dynem_status st = read_draw(d, &copy, "dynem_unity_set_draw");
    if (st != DYNEM_OK) return st;
    pthread_mutex_lock(&data_lock);
    g.draw = copy;
    g.has_draw = 1;
    pthread_mutex_unlock(&data_lock);
    return DYNEM_OK;
}
