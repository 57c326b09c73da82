/* fake_unity.c — the fake Unity host of fake_unity.h. */
#include "fake_unity.h"

#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

static dynem__fake_unity fake;

dynem__fake_unity* dynem__fake_unity_state(void) { return &fake; }

static int fake_get_renderer(void) { return fake.renderer; }

static void fake_register(dynem_unity_device_event_fn f)
{
    fake.callback = f;
    ++fake.registrations;
}

static void fake_unregister(dynem_unity_device_event_fn f)
{
    if (f == fake.callback) fake.callback = NULL;
    ++fake.unregistrations;
}

static int fake_reserve(int count)
{
    fake.reserved_count = count;
    int first = fake.next_id;
    fake.next_id += count;
    return first;
}

static dynem_unity_graphics fake_graphics = {fake_get_renderer, fake_register, fake_unregister, fake_reserve};

static void* fake_get_split(uint64_t high, uint64_t low)
{
    return high == DYNEM_UNITY_GRAPHICS_GUID_HIGH && low == DYNEM_UNITY_GRAPHICS_GUID_LOW ? &fake_graphics : NULL;
}

static void* fake_get(dynem_unity_guid guid) { return fake_get_split(guid.high, guid.low); }
static void fake_register_interface(dynem_unity_guid guid, void* p) { (void)guid, (void)p; }
static void fake_register_split(uint64_t h, uint64_t l, void* p) { (void)h, (void)l, (void)p; }

static dynem_unity_interfaces fake_interfaces = {fake_get, fake_register_interface, fake_get_split,
                                                 fake_register_split};

dynem_unity_interfaces* dynem__fake_unity_interfaces(void) { return &fake_interfaces; }

void dynem__fake_unity_log(dynem_log_level level, const char* message, void* user_data)
{
    (void)level, (void)user_data;
    ++fake.log_count;
    snprintf(fake.log_last, sizeof fake.log_last, "%s", message ? message : "(null)");
}

/* One entry point by name into *slot (a function pointer's storage). */
static int bind(void* library, const char* name, void* slot, char* why, size_t why_size)
{
    void* p = dlsym(library, name);
    if (!p) {
        snprintf(why, why_size, "%s not exported: %s", name, dlerror());
        return 0;
    }
    memcpy(slot, &p, sizeof p);
    return 1;
}

int dynem__unity_plugin_open(const char* library_path, dynem__unity_plugin* out, char* why, size_t why_size)
{
    memset(out, 0, sizeof *out);
    if (!(out->library = dlopen(library_path, RTLD_NOW | RTLD_LOCAL))) {
        snprintf(why, why_size, "dlopen %s: %s", library_path, dlerror());
        return -1;
    }
    void* l = out->library;
    int ok = bind(l, "UnityPluginLoad", &out->load, why, why_size) &&
             bind(l, "UnityPluginUnload", &out->unload, why, why_size) &&
             bind(l, "dynem_unity_render_event_func", &out->event_func, why, why_size) &&
             bind(l, "dynem_unity_render_event_and_data_func", &out->event_and_data_func, why, why_size) &&
             bind(l, "dynem_unity_event_id", &out->event_id, why, why_size) &&
             bind(l, "dynem_unity_set_session", &out->set_session, why, why_size) &&
             bind(l, "dynem_unity_set_asset_path", &out->set_asset_path, why, why_size) &&
             bind(l, "dynem_unity_set_draw", &out->set_draw, why, why_size) &&
             bind(l, "dynem_unity_set_logger", &out->set_logger, why, why_size);
    if (!ok) {
        dynem__unity_plugin_close(out);
        return -1;
    }
    return 0;
}

void dynem__unity_plugin_close(dynem__unity_plugin* p)
{
    if (p->library) dlclose(p->library);
    memset(p, 0, sizeof *p);
}

void dynem__unity_plugin_load_as(const dynem__unity_plugin* p, int renderer, int first_event_id)
{
    fake.renderer = renderer;
    fake.next_id = first_event_id;
    p->load(&fake_interfaces);
}

void dynem__unity_plugin_event(const dynem__unity_plugin* p, dynem_unity_event which)
{
    p->event_func()(p->event_id(which));
}
