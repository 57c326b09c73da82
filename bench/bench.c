/* bench.c — the harness: registry, timing loop, median/min/max, table and JSON output. */
#include "bench.h"
#include "cli.h"
#include "dynem/dynem.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define MAX_ENTRIES 128

typedef struct entry {
    char name[96];
    double* samples;
    int count, capacity;
    cJSON* params;
    cJSON* error;
    char skipped[256];
} entry;

struct dynem_bench {
    entry* main;
    entry* all[MAX_ENTRIES];
    int entry_count;
    int reps, warmup, iteration;
    double last_ms;
};

static struct { const char* name; dynem_bench_fn fn; } registry[MAX_ENTRIES];
static int registry_count;

void dynem_bench_register(const char* name, dynem_bench_fn fn)
{
    if (registry_count == MAX_ENTRIES) {
        fprintf(stderr, "bench: too many entries\n");
        abort();
    }
    registry[registry_count].name = name;
    registry[registry_count++].fn = fn;
}

double dynem_bench_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static entry* entry_new(dynem_bench* b, const char* name)
{
    if (b->entry_count == MAX_ENTRIES) return NULL;
    entry* e = calloc(1, sizeof *e);
    if (!e) return NULL;
    snprintf(e->name, sizeof e->name, "%s", name);
    e->params = cJSON_CreateObject();
    e->error = cJSON_CreateObject();
    b->all[b->entry_count++] = e;
    return e;
}

static entry* entry_find(dynem_bench* b, const char* name)
{
    for (int i = 0; i < b->entry_count; ++i)
        if (!strcmp(b->all[i]->name, name)) return b->all[i];
    return entry_new(b, name);
}

static void entry_add(entry* e, double ms)
{
    if (e->count == e->capacity) {
        int cap = e->capacity ? 2 * e->capacity : 32;
        double* s = realloc(e->samples, (size_t)cap * sizeof *s);
        if (!s) return;
        e->samples = s;
        e->capacity = cap;
    }
    e->samples[e->count++] = ms;
}

void dynem_bench_set_reps(dynem_bench* b, int reps, int warmup)
{
    b->reps = reps < 1 ? 1 : reps;
    b->warmup = warmup < 0 ? 0 : warmup;
}

bool dynem_bench_iterate(dynem_bench* b)
{
    double now = dynem_bench_now_ms();
    if (b->iteration > b->warmup) entry_add(b->main, now - b->last_ms);
    if (b->iteration == b->warmup + b->reps) return false;
    b->iteration++;
    b->last_ms = dynem_bench_now_ms();
    return true;
}

void dynem_bench_param(dynem_bench* b, const char* key, double value)
{
    cJSON_DeleteItemFromObject(b->main->params, key);
    cJSON_AddNumberToObject(b->main->params, key, value);
}

void dynem_bench_param_str(dynem_bench* b, const char* key, const char* value)
{
    cJSON_DeleteItemFromObject(b->main->params, key);
    cJSON_AddStringToObject(b->main->params, key, value);
}

void dynem_bench_error(dynem_bench* b, const char* key, double value)
{
    cJSON_DeleteItemFromObject(b->main->error, key);
    cJSON_AddNumberToObject(b->main->error, key, value);
}

void dynem_bench_sample(dynem_bench* b, const char* name, double ms)
{
    entry* e = entry_find(b, name);
    if (e) entry_add(e, ms);
}

void dynem_bench_sample_error(dynem_bench* b, const char* name, const char* key, double value)
{
    entry* e = entry_find(b, name);
    if (!e) return;
    cJSON_DeleteItemFromObject(e->error, key);
    cJSON_AddNumberToObject(e->error, key, value);
}

const char* dynem_bench_data_dir(void)
{
    const char* env = getenv("DYNEM_DATA_DIR");
    return env && *env ? env : DYNEM_DATA_DIR;
}

void dynem_bench_skip(dynem_bench* b, const char* why)
{
    snprintf(b->main->skipped, sizeof b->main->skipped, "%s", why);
}

static int cmp_double(const void* a, const void* b)
{
    double x = *(const double*)a, y = *(const double*)b;
    return (x > y) - (x < y);
}

static double median_of_sorted(const double* s, int n)
{
    return n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
}

double dynem_bench_median(double* v, int n)
{
    if (n <= 0) return NAN;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return median_of_sorted(v, n);
}

double dynem_bench_quantile(double* v, int n, double q)
{
    if (n <= 0) return 0.0;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    int k = (int)ceil(q * n) - 1;
    return v[k < 0 ? 0 : k >= n ? n - 1 : k];
}

static cJSON* machine_info(void)
{
    cJSON* m = cJSON_CreateObject();
    char model[256] = "unknown";
    FILE* f = fopen("/proc/cpuinfo", "r");
    if (f) {
        char line[512];
        while (fgets(line, sizeof line, f))
            if (!strncmp(line, "model name", 10)) {
                char* colon = strchr(line, ':');
                if (colon) {
                    snprintf(model, sizeof model, "%s", colon + 2);
                    model[strcspn(model, "\n")] = 0;
                }
                break;
            }
        fclose(f);
    }
    cJSON_AddStringToObject(m, "cpu", model);
    cJSON_AddNumberToObject(m, "cores", (double)sysconf(_SC_NPROCESSORS_ONLN));
    cJSON_AddStringToObject(m, "compiler", __VERSION__);
    cJSON_AddStringToObject(m, "dynem", dynem_version_string());
    char when[64];
    time_t t = time(NULL);
    strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", gmtime(&t));
    cJSON_AddStringToObject(m, "date", when);
    return m;
}

static cJSON* entry_json(entry* e, double med, double mn, double mx)
{
    cJSON* r = cJSON_CreateObject();
    cJSON_AddStringToObject(r, "name", e->name);
    cJSON_AddNumberToObject(r, "median_ms", med);
    cJSON_AddNumberToObject(r, "min_ms", mn);
    cJSON_AddNumberToObject(r, "max_ms", mx);
    cJSON_AddNumberToObject(r, "n", e->count);
    cJSON_AddItemToObject(r, "params", cJSON_Duplicate(e->params, 1));
    cJSON_AddItemToObject(r, "error", cJSON_Duplicate(e->error, 1));
    if (e->skipped[0]) cJSON_AddStringToObject(r, "skipped", e->skipped);
    return r;
}

static void print_entry(entry* e, double med, double mn, double mx)
{
    if (e->skipped[0]) {
        printf("%-28s %s\n", e->name, e->skipped);
        return;
    }
    printf("%-28s %10.3f %10.3f %10.3f %5d", e->name, med, mn, mx, e->count);
    for (cJSON* it = e->error->child; it; it = it->next) printf("  %s=%.4g", it->string, it->valuedouble);
    printf("\n");
    fflush(stdout);
}

static void run_one(int index, cJSON* results)
{
    dynem_bench b = {.reps = 15, .warmup = 2};
    entry* e = entry_new(&b, registry[index].name);
    if (!e) return;
    b.main = e;
    registry[index].fn(&b);
    for (int i = 0; i < b.entry_count; ++i) {
        entry* x = b.all[i];
        double med = 0, mn = 0, mx = 0;
        if (x->count) {
            qsort(x->samples, (size_t)x->count, sizeof(double), cmp_double);
            med = median_of_sorted(x->samples, x->count);
            mn = x->samples[0];
            mx = x->samples[x->count - 1];
        }
        print_entry(x, med, mn, mx);
        cJSON_AddItemToArray(results, entry_json(x, med, mn, mx));
        free(x->samples);
        cJSON_Delete(x->params);
        cJSON_Delete(x->error);
        free(x);
    }
}

static int by_name(const void* a, const void* b)
{
    return strcmp(*(const char* const*)a, *(const char* const*)b);
}

DYNEM_COMMAND(bench, "bench [--only PREFIX] [--json FILE] [--list]",
              "run the benchmarks (median/min/max ms, error figures)")
{
    const char* only = NULL;
    const char* json_path = NULL;
    int list = 0;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--only")) {
            if (!(only = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--json")) {
            if (!(json_path = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--list")) {
            list = 1;
        } else {
            fprintf(stderr, "dynem bench: unknown option '%s'\n", argv[i]);
            return 2;
        }
    }
    qsort(registry, (size_t)registry_count, sizeof registry[0], by_name);
    int matched = 0;
    for (int i = 0; i < registry_count; ++i)
        if (!only || !strncmp(registry[i].name, only, strlen(only))) matched++;
    if (!matched) {
        fprintf(stderr, "dynem bench: no benchmark matches '%s'\n", only ? only : "");
        return 1;
    }
    if (list) {
        for (int i = 0; i < registry_count; ++i)
            if (!only || !strncmp(registry[i].name, only, strlen(only))) printf("%s\n", registry[i].name);
        return 0;
    }
    cJSON* root = cJSON_CreateObject();
    cJSON_AddItemToObject(root, "machine", machine_info());
    cJSON* results = cJSON_AddArrayToObject(root, "results");
    printf("%-28s %10s %10s %10s %5s  error\n", "name", "median_ms", "min_ms", "max_ms", "n");
    for (int i = 0; i < registry_count; ++i)
        if (!only || !strncmp(registry[i].name, only, strlen(only))) run_one(i, results);
    int rc = 0;
    if (json_path) {
        char* text = cJSON_Print(root);
        FILE* f = fopen(json_path, "w");
        if (!f || !text || fputs(text, f) < 0) {
            fprintf(stderr, "dynem bench: cannot write %s\n", json_path);
            rc = 1;
        }
        if (f) fclose(f);
        free(text);
    }
    cJSON_Delete(root);
    return rc;
}
