/* fake_unity.h — a fake Unity host for the native plugin (test support: the
 * dynem_testsupport library, used by test_unity_plugin and the bench).
 *
 * Unity's side of dynem/unity.h without Unity: IUnityInterfaces whose GetInterface(Split)
 * hands out a fake IUnityGraphics that reports a chosen renderer id, records the device-event
 * callback the plugin registers (and unregisters), and reserves event ids from a chosen
 * first id; a log sink for dynem_unity_set_logger that counts the plugin's lines and keeps
 * the last; and the plugin's entry points taken from a dlopen'ed libdynem.so with dlsym, as
 * Unity takes them. Unity's callbacks carry no user data, so the fake is one process-wide
 * state (one host at a time, like Unity). */
#ifndef DYNEM_FAKE_UNITY_H
#define DYNEM_FAKE_UNITY_H

#include "dynem/unity.h"

#include <stddef.h>

typedef struct dynem__fake_unity {
    int renderer;                          /* what GetRenderer reports */
    dynem_unity_device_event_fn callback;  /* registered, NULL once unregistered */
    int registrations, unregistrations;    /* since the process started */
    int reserved_count;                    /* the last ReserveEventIDRange count */
    int next_id;                           /* the first id the next reservation returns */
    int log_count;                         /* lines sent to dynem__fake_unity_log */
    char log_last[512];
} dynem__fake_unity;

/* The fake's state (read and write freely between plugin calls). */
dynem__fake_unity* dynem__fake_unity_state(void);
/* Unity's IUnityInterfaces, serving IUnityGraphics for its GUID and NULL otherwise. */
dynem_unity_interfaces* dynem__fake_unity_interfaces(void);
/* A dynem_log_fn for dynem_unity_set_logger: counts the line and keeps it in log_last. */
void dynem__fake_unity_log(dynem_log_level level, const char* message, void* user_data);

/* The plugin's exported entry points, by dlsym. */
typedef struct dynem__unity_plugin {
    void* library;
    void (*load)(dynem_unity_interfaces*);
    void (*unload)(void);
    dynem_unity_render_event_fn (*event_func)(void);
    dynem_unity_render_event_and_data_fn (*event_and_data_func)(void);
    int (*event_id)(dynem_unity_event);
    dynem_status (*set_session)(dynem_session*);
    dynem_status (*set_asset_path)(const char*);
    dynem_status (*set_draw)(const dynem_unity_draw*);
    void (*set_logger)(dynem_log_fn, void*);
} dynem__unity_plugin;

/* dlopens `library_path` (RTLD_NOW | RTLD_LOCAL) and binds every entry point; 0 on
 * success, else -1 with the reason in why (the library closed again). */
int dynem__unity_plugin_open(const char* library_path, dynem__unity_plugin* out, char* why, size_t why_size);
void dynem__unity_plugin_close(dynem__unity_plugin* p);
/* UnityPluginLoad with the fake reporting `renderer` and reserving ids from first_event_id. */
void dynem__unity_plugin_load_as(const dynem__unity_plugin* p, int renderer, int first_event_id);
/* The render-event callback for the reserved id of `which`, as GL.IssuePluginEvent runs it. */
void dynem__unity_plugin_event(const dynem__unity_plugin* p, dynem_unity_event which);

#endif
