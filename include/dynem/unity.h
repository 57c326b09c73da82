/* dynem/unity.h — Unity native rendering plugin: libdynem.so loaded by Unity draws the
 * baked object, lit by a dynem_session's latest snapshot, on Unity's render thread.
 *
 * Use from C# (examples/unity, [DllImport("dynem")]):
 *   1. Unity loads the library and calls UnityPluginLoad (main thread). The plugin reads
 *      IUnityGraphics, registers for device events and reserves 3 plugin-event ids.
 *   2. Main thread, once: dynem_unity_set_logger (optional), dynem_unity_set_session(s),
 *      dynem_unity_set_asset_path("baked.glb"), then
 *      GL.IssuePluginEvent(dynem_unity_render_event_func(), dynem_unity_event_id(CREATE)).
 *   3. Main thread, each frame: dynem_unity_set_draw(&d) (view = Camera.worldToCameraMatrix,
 *      projection = GL.GetGPUProjectionMatrix(cam.projectionMatrix, renderIntoTexture),
 *      model = the baked glTF's axes → Unity world, for a glTFast import
 *      transform.localToWorldMatrix · Matrix4x4.Scale(−1, 1, 1) (see FRAMES); column-major
 *      as Matrix4x4 marshals), then
 *      GL.IssuePluginEvent(func, dynem_unity_event_id(DYNEM_UNITY_EVENT_DRAW)), or
 *      CommandBuffer.IssuePluginEventAndData(dynem_unity_render_event_and_data_func(), id,
 *      ptr) with ptr a pinned dynem_unity_draw that lives until the render thread ran.
 *   4. Before destroying the session: dynem_unity_set_session(NULL) (returns once no draw
 *      uses it any more); at the end, issue RELEASE.
 *
 * FRAMES
 * - The draw data are in Unity's conventions: Unity's world is left-handed (+Y up) and a
 *   Unity point (x, y, z) is the dynem world point (x, y, −z) (dynem/engine.h). The plugin
 *   converts before drawing, with S = diag(1, 1, −1, 1): view_dynem = view · S and
 *   model_dynem = S · model. view · model, hence the screen position of every vertex and
 *   the triangles' winding, is unchanged; what changes is the model's rotation, through
 *   which the renderer turns the (dynem-world) SH lighting into the object's frame, so
 *   the object is lit from where the light is in Unity's scene, not from its mirror
 *   image in z.
 * - model maps the BAKED glTF's own axes (right-handed, +Y up, as dynem bake read them)
 *   to Unity's world, so it mirrors (determinant < 0; dynem_unity_set_draw refuses a
 *   model with det ≥ 0 and says why). A glTF importer flips an axis to bring the file
 *   into Unity's left-handed frame — glTFast negates x: Unity-local (−x, y, z) is the
 *   file's (x, y, z) — so for an object it imported pass
 *   transform.localToWorldMatrix · Matrix4x4.Scale(new Vector3(−1, 1, 1)) (what
 *   examples/unity/DynemLighting.cs passes); for an importer that negates z, Scale(1, 1, −1).
 *   All zero = S: the object's axes are the dynem world's.
 * - view all zero = identity (Unity's); projection is used as is (clip space has no
 *   handedness to convert).
 *
 * CONTRACT
 * - Threads: the setters and dynem_unity_event_id are main-thread (any thread) calls; the
 *   event callbacks run on Unity's render thread with its GL context current. Setters
 *   copy under a mutex; each DRAW copies the latest draw data.
 * - Renderers: OpenGLES30 (11) and OpenGLCore (17). Any other gets one log line at load
 *   and the events make no GL call at all.
 * - GL: entry points are resolved on the render thread at CREATE through the platform
 *   loader found at run time (libEGL.so.1 eglGetProcAddress when an EGL context is current,
 *   else libGL.so.1 glXGetProcAddressARB); nothing is linked. The GL state the renderer
 *   touches is restored after each event (dynem/render.h).
 * - Events: CREATE = the renderer (if there is none yet) + the asset from the path set
 *   last, loaded when no asset is loaded or the path changed since the last load: a CREATE
 *   issued before dynem_unity_set_asset_path, or one whose load failed (missing file), is
 *   retried by the next CREATE, and a CREATE after a new path swaps the asset (a failed
 *   load keeps the one loaded before); a CREATE with the path already loaded does nothing.
 *   DRAW = dynem_session_draw (nothing drawn without session, asset or draw data),
 *   RELEASE = destroy both. Unknown ids and events before load are ignored. Failures are logged once per kind (no
 *   per-frame spam) to the logger (default stderr) as "dynem: ..." lines.
 * - UnityPluginUnload: unregisters; GL objects still alive (no RELEASE was issued) are
 *   dropped without GL calls (they can only be released on the render thread), with a
 *   log line.
 *
 * LIMITS: the baked asset is read with dynem/asset.h's LIMITS; the session's are
 * dynem/session.h's.
 */
#ifndef DYNEM_UNITY_H
#define DYNEM_UNITY_H

#include "dynem/dynem.h"
#include "dynem/session.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- Unity's documented plugin ABI (IUnityInterface.h, IUnityGraphics.h) ----------- */
typedef struct dynem_unity_guid {
    uint64_t high, low;
} dynem_unity_guid;

typedef struct dynem_unity_interfaces {
    void* (*GetInterface)(dynem_unity_guid guid);
    void (*RegisterInterface)(dynem_unity_guid guid, void* ptr);
    void* (*GetInterfaceSplit)(uint64_t guid_high, uint64_t guid_low);
    void (*RegisterInterfaceSplit)(uint64_t guid_high, uint64_t guid_low, void* ptr);
} dynem_unity_interfaces;

typedef void (*dynem_unity_device_event_fn)(int event_type);

#define DYNEM_UNITY_GRAPHICS_GUID_HIGH 0x7CBA0A9CA4DDB544ULL
#define DYNEM_UNITY_GRAPHICS_GUID_LOW 0x8C5AD4926EB17B11ULL
typedef struct dynem_unity_graphics {
    int (*GetRenderer)(void);
    void (*RegisterDeviceEventCallback)(dynem_unity_device_event_fn callback);
    void (*UnregisterDeviceEventCallback)(dynem_unity_device_event_fn callback);
    int (*ReserveEventIDRange)(int count);
} dynem_unity_graphics;

enum { /* UnityGfxDeviceEventType */
    DYNEM_UNITY_DEVICE_INITIALIZE = 0,
    DYNEM_UNITY_DEVICE_SHUTDOWN = 1,
    DYNEM_UNITY_DEVICE_BEFORE_RESET = 2,
    DYNEM_UNITY_DEVICE_AFTER_RESET = 3
};
enum { /* UnityGfxRenderer, those named in log lines */
    DYNEM_UNITY_RENDERER_D3D11 = 2,
    DYNEM_UNITY_RENDERER_NULL = 4,
    DYNEM_UNITY_RENDERER_OPENGLES30 = 11,
    DYNEM_UNITY_RENDERER_METAL = 16,
    DYNEM_UNITY_RENDERER_OPENGLCORE = 17,
    DYNEM_UNITY_RENDERER_D3D12 = 18,
    DYNEM_UNITY_RENDERER_VULKAN = 21
};

/* Called by Unity (exported unmangled). NULL interfaces: logged, nothing done. */
DYNEM_API void UnityPluginLoad(dynem_unity_interfaces* interfaces);
DYNEM_API void UnityPluginUnload(void);

/* ---- render events ----------------------------------------------------------------- */
typedef enum dynem_unity_event {
    DYNEM_UNITY_EVENT_CREATE = 0,
    DYNEM_UNITY_EVENT_DRAW,
    DYNEM_UNITY_EVENT_RELEASE
} dynem_unity_event;

typedef void (*dynem_unity_render_event_fn)(int event_id);
typedef void (*dynem_unity_render_event_and_data_fn)(int event_id, void* data);

/* For GL.IssuePluginEvent. */
DYNEM_API dynem_unity_render_event_fn dynem_unity_render_event_func(void);
/* For CommandBuffer.IssuePluginEventAndData: with DRAW, a non-NULL data is a
 * const dynem_unity_draw* used instead of the stored draw data; ignored otherwise. */
DYNEM_API dynem_unity_render_event_and_data_fn dynem_unity_render_event_and_data_func(void);
/* The reserved event id of `which`; -1 before UnityPluginLoad or for a bad `which`. */
DYNEM_API int dynem_unity_event_id(dynem_unity_event which);

/* ---- main-thread setters ----------------------------------------------------------- */
typedef struct dynem_unity_draw {
    uint32_t struct_size;  /* 0 or sizeof(dynem_unity_draw) */
    float view[16];        /* Unity world → eye, Camera.worldToCameraMatrix, column-major;
                              all zero = identity */
    float projection[16];  /* eye → clip, GL.GetGPUProjectionMatrix(...), required */
    float model[16];       /* baked glTF axes → Unity world, det < 0 (FRAMES above); all
                              zero = diag(1, 1, −1, 1) */
    int32_t viewport[4];   /* x, y, w, h; all zero = the GL viewport current at the event */
    float shadow_color[3]; /* linear; all zero = 0.05 grey */
    float shadow_opacity;  /* 0 = 1 */
} dynem_unity_draw;

/* The session whose snapshot lights the object; NULL detaches it (returns once no draw
 * uses the old one, which may then be destroyed). The session must outlive its use (the
 * C# UnityPlugin.SetSession holds a reference on its Session until replaced or detached).
 * Needs no UnityPluginLoad; UnityPluginUnload detaches it. */
DYNEM_API dynem_status dynem_unity_set_session(dynem_session* session);
/* The baked .glb/.gltf loaded at the next CREATE (copied; CREATE reloads when it changed).
 * NULL / empty refused. */
DYNEM_API dynem_status dynem_unity_set_asset_path(const char* baked_glb);
/* Copies d (checked: finite, projection not all zero, viewport size ≥ 0, model all zero
 * or det < 0). NULL refused. Converted to dynem's world at each DRAW (FRAMES above). */
DYNEM_API dynem_status dynem_unity_set_draw(const dynem_unity_draw* d);
/* Where the plugin's log lines go; NULL func = stderr (the default). */
DYNEM_API void dynem_unity_set_logger(dynem_log_fn func, void* user_data);

#ifdef __cplusplus
}
#endif
#endif
