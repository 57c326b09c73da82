/* test_asset_limits.c — the importer and the baked-glb writer against hostile input
 * (issue 12): JSON nesting, node graphs that explode, path traversal through external
 * uris, small files that declare huge sizes, non-regular files, signed index types,
 * out-of-range extras.dynem_transfer, a caller's smaller options struct, and a bake
 * result whose sizes lie. Every case must fail cheaply with a status and a message that
 * names the input; the hostile files of the robustness probe are in tests/regress/. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "dynem/bake.h"
#include "meshgen.h"

/* One triangle from a data URI: positions (-1,0,-1), (0,0,1), (1,0,-1). */
#define TRI_BUFFER                                                                                          \
    "{\"byteLength\":36,\"uri\":\"data:application/octet-stream;base64,"                                   \
    "AACAvwAAAAAAAIC/AAAAAAAAAAAAAIA/AACAPwAAAAAAAIC/\"}"

/* printf into a new heap string */
static char* format(const char* fmt, ...)
{
    va_list ap, ap2;
    va_start(ap, fmt);
    va_copy(ap2, ap);
    int n = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    char* s = malloc((size_t)n + 1);
    assert_non_null(s);
    vsnprintf(s, (size_t)n + 1, fmt, ap2);
    va_end(ap2);
    return s;
}

/* The triangle glTF with extra root members (`extra`, starting with ',' or empty) and
 * extra buffers after the data-URI one (`buffers`, likewise). */
static char* tri_gltf(const char* extra, const char* buffers)
{
    return format("{\"asset\":{\"version\":\"2.0\"},\"buffers\":[" TRI_BUFFER "%s],"
                  "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],"
                  "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"}],"
                  "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
                  "\"nodes\":[{\"mesh\":0}],\"scenes\":[{\"nodes\":[0]}]%s}",
                  buffers, extra);
}

static dynem_status load_text(const char* text, dynem_asset** out)
{
    *out = NULL;
    return dynem_asset_load_memory(NULL, text, strlen(text), NULL, out);
}

static void expect_failure(dynem_status st, dynem_status want, const char* message)
{
    if (st != want || !strstr(dynem_last_error(), message))
        fprintf(stderr, "status %d (want %d): '%s' (want '%s')\n", (int)st, (int)want, dynem_last_error(), message);
    assert_int_equal(st, want);
    assert_non_null(strstr(dynem_last_error(), message));
}

static void expect_load_failure(const char* text, dynem_status want, const char* message)
{
    dynem_asset* a = NULL;
    expect_failure(load_text(text, &a), want, message);
    assert_null(a);
}

static void expect_file_failure(const char* path, dynem_status want, const char* message)
{
    dynem_asset* a = NULL;
    expect_failure(dynem_asset_load(NULL, path, NULL, &a), want, message);
    assert_null(a);
}

static void expect_loads(const char* text, uint32_t vertices)
{
    dynem_asset* a = NULL;
    dynem_status st = load_text(text, &a);
    if (st) fprintf(stderr, "load failed: %s\n", dynem_last_error());
    assert_int_equal(st, DYNEM_OK);
    assert_int_equal(a->vertex_count, vertices);
    dynem_asset_free(a);
}

static const char* regress(char* buf, size_t n, const char* name)
{
    const char* src = getenv("DYNEM_SOURCE_DIR");
    snprintf(buf, n, "%s/tests/regress/%s", src ? src : ".", name);
    return buf;
}

static void write_file(const char* path, const void* data, size_t n)
{
    FILE* f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(data, 1, n, f), n);
    assert_int_equal(fclose(f), 0);
}

/* `depth` nested arrays as the root's extras: the document nests depth + 1 levels. */
static char* nested_extras(int depth)
{
    char* open = malloc((size_t)depth + 1);
    char* close = malloc((size_t)depth + 1);
    assert_non_null(open), assert_non_null(close);
    memset(open, '[', (size_t)depth), memset(close, ']', (size_t)depth);
    open[depth] = close[depth] = 0;
    char* extra = format(",\"extras\":%s%s", open, close);
    free(open), free(close);
    return extra;
}

/* A GLB of one JSON chunk (padded with spaces) and no BIN chunk. */
static uint8_t* glb_of(const char* json, size_t* size)
{
    size_t n = strlen(json), padded = (n + 3) & ~(size_t)3;
    *size = 20 + padded;
    uint8_t* g = malloc(*size);
    assert_non_null(g);
    uint32_t head[5] = {0x46546C67u, 2, (uint32_t)*size, (uint32_t)padded, 0x4E4F534Au};
    memcpy(g, head, 20);
    memcpy(g + 20, json, n);
    memset(g + 20 + n, ' ', padded - n);
    return g;
}

/* ---- item 2: JSON nesting ----------------------------------------------------------- */
static void test_json_depth(void** s)
{
    (void)s;
    char path[4096];
    expect_file_failure(regress(path, sizeof path, "90-deep-extras-100000.glb"), DYNEM_ERROR_FORMAT,
                        "90-deep-extras-100000.glb': GLB JSON chunk nests deeper than 128 levels");
    /* the limit exactly, and one over, as .gltf text and as a GLB's JSON chunk */
    for (int over = 0; over < 2; ++over) {
        char* extra = nested_extras(DYNEM_ASSET_MAX_JSON_DEPTH - 1 + over);
        char* text = tri_gltf(extra, "");
        size_t n;
        uint8_t* glb = glb_of(text, &n);
        dynem_asset* a = NULL;
        if (over) {
            expect_load_failure(text, DYNEM_ERROR_FORMAT, "glTF JSON nests deeper than 128 levels");
            expect_failure(dynem_asset_load_memory(NULL, glb, n, NULL, &a), DYNEM_ERROR_FORMAT,
                           "GLB JSON chunk nests deeper than 128 levels");
        } else {
            expect_loads(text, 3);
            assert_int_equal(dynem_asset_load_memory(NULL, glb, n, NULL, &a), DYNEM_OK);
            dynem_asset_free(a);
        }
        free(glb), free(text), free(extra);
    }
    /* brackets inside strings (with escaped quotes) are not nesting */
    char brackets[1001];
    memset(brackets, '[', 1000);
    brackets[1000] = 0;
    char* extra = format(",\"extras\":{\"a\\\"%s\":\"\\\\%s\"}", brackets, brackets);
    char* text = tri_gltf(extra, "");
    expect_loads(text, 3);
    free(text), free(extra);
}

/* ---- item 3: node graphs ------------------------------------------------------------ */
/* `nodes` nodes sharing one mesh of `prims` triangle primitives, all scene roots. */
static char* instanced(int nodes, int prims)
{
    size_t cap = (size_t)nodes * 24 + (size_t)prims * 40 + 1024, len = 0;
    char* t = malloc(cap);
    assert_non_null(t);
    len += (size_t)sprintf(t + len, "{\"asset\":{\"version\":\"2.0\"},\"buffers\":[" TRI_BUFFER "],"
                                    "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],"
                                    "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"}],"
                                    "\"meshes\":[{\"primitives\":[");
    for (int p = 0; p < prims; ++p) len += (size_t)sprintf(t + len, "%s{\"attributes\":{\"POSITION\":0}}", p ? "," : "");
    len += (size_t)sprintf(t + len, "]}],\"nodes\":[");
    for (int n = 0; n < nodes; ++n) len += (size_t)sprintf(t + len, "%s{\"mesh\":0}", n ? "," : "");
    len += (size_t)sprintf(t + len, "],\"scenes\":[{\"nodes\":[");
    for (int n = 0; n < nodes; ++n) len += (size_t)sprintf(t + len, "%s%d", n ? "," : "", n);
    sprintf(t + len, "]}]}");
    return t;
}

static void test_node_graphs(void** s)
{
    (void)s;
    char path[4096];
    /* ~2^60 paths through shared children: refused at the first shared node */
    expect_file_failure(regress(path, sizeof path, "66-node-dag-explosion-64x2-no-mesh-below.glb"), DYNEM_ERROR_FORMAT,
                        "nodes[60] is reached twice in the scene");
    /* a scene listing one node a million times */
    size_t cap = 2000000 + 64, len = 0;
    char* roots = malloc(cap);
    assert_non_null(roots);
    len += (size_t)sprintf(roots, "0");
    for (int i = 1; i < 1000000; ++i) roots[len++] = ',', roots[len++] = '0';
    roots[len] = 0;
    char* text = format("{\"asset\":{\"version\":\"2.0\"},\"buffers\":[" TRI_BUFFER "],"
                        "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],"
                        "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"}],"
                        "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
                        "\"nodes\":[{\"mesh\":0}],\"scenes\":[{\"nodes\":[%s]}]}",
                        roots);
    expect_load_failure(text, DYNEM_ERROR_FORMAT, "nodes[0] is reached twice in the scene");
    free(text), free(roots);
    /* a cycle and a shared child */
    text = format("{\"asset\":{\"version\":\"2.0\"},\"nodes\":[{\"children\":[1]},{\"children\":[0]}],"
                  "\"scenes\":[{\"nodes\":[0]}]}");
    expect_load_failure(text, DYNEM_ERROR_FORMAT, "nodes[0] is reached twice in the scene");
    free(text);
    /* instances = nodes × primitives: one over the limit (2405 × 109 = 262,145) fails before
     * any is built; 1000 × 10 sharing one mesh is fine */
    assert_int_equal(2405 * 109, DYNEM_ASSET_MAX_PRIMITIVE_INSTANCES + 1);
    text = instanced(2405, 109);
    expect_load_failure(text, DYNEM_ERROR_OVERFLOW, "more than 262144 primitive instances");
    free(text);
    text = instanced(1000, 10);
    dynem_asset* a = NULL;
    assert_int_equal(load_text(text, &a), DYNEM_OK);
    assert_int_equal(a->primitive_count, 10000);
    assert_int_equal(a->vertex_count, 30000);
    assert_int_equal(a->report.nodes, 1000);
    dynem_asset_free(a);
    free(text);
}

/* ---- item 4: external uris stay inside the asset's directory ------------------------- */
typedef struct tree {
    char root[64], asset[128], gltf[192];
} tree;

/* root/outside.bin (36 bytes), root/asset/ with sub/good.bin, a symlink to the outside
 * file and one to the root directory, a FIFO and a subdirectory. */
static void make_tree(tree* t)
{
    snprintf(t->root, sizeof t->root, "/tmp/dynem-limits-XXXXXX");
    assert_non_null(mkdtemp(t->root));
    snprintf(t->asset, sizeof t->asset, "%s/asset", t->root);
    snprintf(t->gltf, sizeof t->gltf, "%s/a.gltf", t->asset);
    char p[256];
    uint8_t bytes[36] = {0};
    assert_int_equal(mkdir(t->asset, 0700), 0);
    snprintf(p, sizeof p, "%s/outside.bin", t->root), write_file(p, bytes, sizeof bytes);
    snprintf(p, sizeof p, "%s/sub", t->asset), assert_int_equal(mkdir(p, 0700), 0);
    snprintf(p, sizeof p, "%s/sub/good file.bin", t->asset), write_file(p, bytes, sizeof bytes);
    snprintf(p, sizeof p, "%s/link.bin", t->asset), assert_int_equal(symlink("../outside.bin", p), 0);
    snprintf(p, sizeof p, "%s/up", t->asset), assert_int_equal(symlink("..", p), 0);
    snprintf(p, sizeof p, "%s/fifo.bin", t->asset), assert_int_equal(mkfifo(p, 0600), 0);
}

static void remove_tree(const tree* t)
{
    const char* names[] = {"asset/a.gltf", "asset/sub/good file.bin", "asset/sub", "asset/link.bin", "asset/up",
                           "asset/fifo.bin", "asset", "outside.bin"};
    char p[256];
    for (size_t i = 0; i < sizeof names / sizeof names[0]; ++i) {
        snprintf(p, sizeof p, "%s/%s", t->root, names[i]);
        if (remove(p) != 0 && errno != ENOENT) fprintf(stderr, "cannot remove %s: %s\n", p, strerror(errno));
    }
    rmdir(t->root);
}

/* a.gltf with a second buffer of 36 bytes at `uri` (or an image at `uri`) */
static dynem_status load_with_uri(const tree* t, const char* uri, int image, dynem_asset** out)
{
    char* extra = image ? format(",\"images\":[{\"uri\":\"%s\"}]", uri) : format("");
    char* buffer = image ? format("") : format(",{\"byteLength\":36,\"uri\":\"%s\"}", uri);
    char* text = tri_gltf(extra, buffer);
    write_file(t->gltf, text, strlen(text));
    free(text), free(extra), free(buffer);
    *out = NULL;
    return dynem_asset_load(NULL, t->gltf, NULL, out);
}

static void test_external_uris(void** s)
{
    (void)s;
    char path[4096];
    expect_file_failure(regress(path, sizeof path, "buf-passwd.gltf"), DYNEM_ERROR_FORMAT,
                        "buffers[1].uri '../../../../../../../../etc/passwd' resolves to '/etc/passwd', outside the "
                        "asset's directory");
    tree t;
    make_tree(&t);
    char abs_outside[256];
    snprintf(abs_outside, sizeof abs_outside, "%s/outside.bin", t.root);
    const struct {
        const char* uri;
        int image;
        dynem_status want;
        const char* message;
    } bad[] = {
        {"../outside.bin", 0, DYNEM_ERROR_FORMAT, "buffers[1].uri '../outside.bin' resolves to"},
        {"%2e%2e/outside.bin", 0, DYNEM_ERROR_FORMAT, "'%2e%2e/outside.bin' resolves to"},
        {"%2E%2E%2Foutside.bin", 0, DYNEM_ERROR_FORMAT, "outside the asset's directory"},
        {"sub/../../outside.bin", 0, DYNEM_ERROR_FORMAT, "outside the asset's directory"},
        {"link.bin", 0, DYNEM_ERROR_FORMAT, "'link.bin' resolves to"},     /* symlink to a file outside */
        {"up/outside.bin", 0, DYNEM_ERROR_FORMAT, "outside the asset's directory"}, /* through a directory link */
        {abs_outside, 0, DYNEM_ERROR_FORMAT, "is an absolute path"},
        {"file:///etc/passwd", 0, DYNEM_ERROR_UNSUPPORTED, "has a scheme"},
        {".", 0, DYNEM_ERROR_FORMAT, "buffers[1].uri '.' names the asset's directory, not a file"},
        {"sub", 0, DYNEM_ERROR_FORMAT, "buffers[1].uri 'sub' is not a regular file"},
        {"fifo.bin", 0, DYNEM_ERROR_FORMAT, "'fifo.bin' is not a regular file"}, /* would block */
        {"missing.bin", 0, DYNEM_ERROR_FORMAT, "cannot load buffers[1].uri 'missing.bin': No such file"},
        {"../outside.bin", 1, DYNEM_ERROR_FORMAT, "images[0].uri '../outside.bin' resolves to"},
        {"up/outside.bin", 1, DYNEM_ERROR_FORMAT, "outside the asset's directory"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        dynem_asset* a = NULL;
        expect_failure(load_with_uri(&t, bad[i].uri, bad[i].image, &a), bad[i].want, bad[i].message);
        assert_null(a);
    }
    /* inside: a percent-encoded name in a subdirectory, and a missing image (a warning) */
    dynem_asset* a = NULL;
    assert_int_equal(load_with_uri(&t, "sub/good%20file.bin", 0, &a), DYNEM_OK);
    assert_int_equal(a->vertex_count, 3);
    dynem_asset_free(a);
    assert_int_equal(load_with_uri(&t, "sub/./missing.png", 1, &a), DYNEM_OK);
    assert_int_equal(a->image_count, 1);
    assert_null(a->images[0].data);
    dynem_asset_free(a);
    /* from memory there is no directory to resolve in */
    char* text = tri_gltf("", ",{\"byteLength\":36,\"uri\":\"sub/good%20file.bin\"}");
    expect_load_failure(text, DYNEM_ERROR_FORMAT, "needs the asset loaded from a file");
    free(text);
    remove_tree(&t);
}

/* ---- item 5: declared sizes, non-regular files ---------------------------------------- */
static void test_sizes_and_files(void** s)
{
    (void)s;
    char path[4096];
    /* 364 bytes declaring 49,999,998 zero vertices: refused before allocating */
    expect_file_failure(regress(path, sizeof path, "19b-no-bufferview-count-49999998.glb"), DYNEM_ERROR_OVERFLOW,
                        "accessor 0 has no bufferView and count 49999998");
    const char* zeros = "{\"asset\":{\"version\":\"2.0\"},"
                        "\"accessors\":[{\"componentType\":5126,\"count\":%u,\"type\":\"VEC3\"}],"
                        "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
                        "\"nodes\":[{\"mesh\":0}],\"scenes\":[{\"nodes\":[0]}]}";
    char* text = format(zeros, DYNEM_ASSET_MAX_ZERO_ACCESSOR_COUNT + 1u);
    expect_load_failure(text, DYNEM_ERROR_OVERFLOW, "more than the limit of 1048576 for all-zero accessors");
    free(text);
    text = format(zeros, 3u); /* all zeros, per the spec: a degenerate triangle */
    dynem_asset* a = NULL;
    assert_int_equal(load_text(text, &a), DYNEM_OK);
    assert_int_equal(a->vertex_count, 3);
    assert_true(a->positions[0] == 0 && a->positions[8] == 0);
    assert_int_equal(a->report.degenerate_triangles, 1);
    dynem_asset_free(a);
    free(text);
    /* not regular files: refused by type, before any read (a FIFO would block) */
    tree t;
    make_tree(&t);
    expect_file_failure(t.asset, DYNEM_ERROR_IO, "is a directory, not a file");
    snprintf(path, sizeof path, "%s/fifo.bin", t.asset);
    expect_file_failure(path, DYNEM_ERROR_IO, "fifo.bin' is not a regular file");
    expect_file_failure("/dev/zero", DYNEM_ERROR_IO, "'/dev/zero' is not a regular file");
    if (access("/proc/self/maps", R_OK) == 0)
        expect_file_failure("/proc/self/maps", DYNEM_ERROR_FORMAT, "'/proc/self/maps' is empty (or a special file");
    remove_tree(&t);
}

/* ---- item 6: index types, extras.dynem_transfer ---------------------------------------- */
static void test_index_types(void** s)
{
    (void)s;
    char path[4096];
    expect_file_failure(regress(path, sizeof path, "36-index-signed-byte.glb"), DYNEM_ERROR_FORMAT,
                        "indices: componentType 5120 is not an index type");
    /* indices 0,1,2 as bytes, then as shorts, in a second buffer */
    const char* fmt = "{\"asset\":{\"version\":\"2.0\"},\"buffers\":[" TRI_BUFFER
                      ",{\"byteLength\":8,\"uri\":\"data:application/octet-stream;base64,AAABAAIAAAA=\"}],"
                      "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36},{\"buffer\":1,\"byteLength\":8}],"
                      "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"},"
                      "{\"bufferView\":1,\"componentType\":%d,\"count\":3,\"type\":\"SCALAR\"%s}],"
                      "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1}]}],"
                      "\"nodes\":[{\"mesh\":0}],\"scenes\":[{\"nodes\":[0]}]}";
    char* text = format(fmt, 5122, "");
    expect_load_failure(text, DYNEM_ERROR_FORMAT, "componentType 5122 is not an index type");
    free(text);
    text = format(fmt, 5123, ",\"normalized\":true");
    expect_load_failure(text, DYNEM_ERROR_FORMAT, "componentType 5123 normalized is not an index type");
    free(text);
    text = format(fmt, 5123, "");
    dynem_asset* a = NULL;
    assert_int_equal(load_text(text, &a), DYNEM_OK);
    assert_int_equal(a->index_count, 3);
    assert_int_equal(a->indices[2], 2);
    dynem_asset_free(a);
    free(text);
}

static void test_transfer_extras(void** s)
{
    (void)s;
    const struct {
        const char* block;
        const char* message;
    } bad[] = {
        {"{\"bands\":1e20}", "extras.dynem_transfer.bands = 1e+20 is not an integer in 1 … 8"},
        {"{\"bands\":-1e20}", "extras.dynem_transfer.bands = -1e+20 is not an integer"},
        {"{\"bands\":2.5}", "extras.dynem_transfer.bands = 2.5 is not an integer"},
        {"{\"bands\":9}", "extras.dynem_transfer.bands = 9 is not an integer in 1 … 8"},
        {"{\"bands\":\"3\"}", "extras.dynem_transfer.bands = \"3\" is not an integer"},
        {"{\"colour_channels\":1}", "extras.dynem_transfer.bands is missing"},
        {"{\"bands\":2,\"colour_channels\":-1e20}", "extras.dynem_transfer.colour_channels = -1e+20 is not an integer in 1 … 3"},
        {"{\"bands\":2,\"colour_channels\":1e300}", "colour_channels = 1e+300 is not an integer"},
        {"{\"bands\":2,\"colour_channels\":2}", "colour_channels must be 1 or 3"},
        {"{\"bands\":2,\"quantization_scale\":-1}", "quantization_scale must be a finite number > 0"},
        {"{\"bands\":2,\"quantization_scale\":1e300}", "quantization_scale must be a finite number > 0"},
        {"[]", "extras.dynem_transfer is not an object"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        char* extra = format(",\"extras\":{\"dynem_transfer\":%s}", bad[i].block);
        char* text = tri_gltf(extra, "");
        expect_load_failure(text, DYNEM_ERROR_FORMAT, bad[i].message);
        free(text), free(extra);
    }
    char* text = tri_gltf(",\"extras\":{\"dynem_transfer\":{\"bands\":3.0,\"colour_channels\":3}}", "");
    dynem_asset* a = NULL;
    assert_int_equal(load_text(text, &a), DYNEM_OK);
    assert_int_equal(a->transfer_bands, 3);
    assert_int_equal(a->transfer_channels, 3);
    dynem_asset_free(a);
    free(text);
}

/* ---- item 7: options within struct_size, a lying bake result ---------------------------- */
static void test_options_struct_size(void** s)
{
    (void)s;
    char* text = tri_gltf("", "");
    /* only the struct_size field, in a 4-byte allocation (ASan sees any read past it) */
    uint32_t* tiny = malloc(sizeof *tiny);
    assert_non_null(tiny);
    *tiny = 4;
    dynem_asset* a = NULL;
    assert_int_equal(dynem_asset_load_memory(NULL, text, strlen(text), (const dynem_asset_options*)tiny, &a), DYNEM_OK);
    assert_int_equal(a->vertex_count, 3);
    dynem_asset_free(a);
    /* an older struct without max_vertices: what follows it in memory (1 here) is not read */
    dynem_asset_options* older = calloc(1, sizeof *older);
    assert_non_null(older);
    older->struct_size = (uint32_t)offsetof(dynem_asset_options, max_vertices);
    older->max_vertices = 1;
    assert_int_equal(dynem_asset_load_memory(NULL, text, strlen(text), older, &a), DYNEM_OK);
    assert_int_equal(a->vertex_count, 3);
    char out[] = "/tmp/dynem-limits-XXXXXX";
    int fd = mkstemp(out);
    assert_true(fd >= 0);
    close(fd);
    assert_int_equal(dynem_bake_write_glb_ex(NULL, a, NULL, (const dynem_glb_write_options*)tiny, out), DYNEM_OK);
    dynem_asset_free(a);
    /* and the full struct still applies max_vertices */
    older->struct_size = sizeof *older;
    expect_failure(dynem_asset_load_memory(NULL, text, strlen(text), older, &a), DYNEM_ERROR_OVERFLOW, "more than 1 vertices");
    *tiny = 2; /* smaller than the struct_size field itself */
    expect_failure(dynem_asset_load_memory(NULL, text, strlen(text), (const dynem_asset_options*)tiny, &a),
                   DYNEM_ERROR_INVALID_ARGUMENT, "struct_size 2");
    unlink(out);
    free(older), free(tiny), free(text);
}

/* The writer reads a result's arrays by its sizes: a result whose sizes were changed, a
 * copy, a freed one, one made for another asset, or plane indices out of range must be
 * refused before any array is read (under ASan, each of these read out of bounds before). */
static void test_lying_result(void** s)
{
    (void)s;
    dynem_asset *a = NULL, *other = NULL;
    assert_int_equal(dynem__meshgen(NULL, "sphere", 0, &a), DYNEM_OK);
    assert_int_equal(dynem__meshgen(NULL, "triangle", 0, &other), DYNEM_OK);
    dynem_bake_desc d = {.rays = 4, .plane_resolution = 2, .bands = 2};
    dynem_bake_result *r = NULL, *freed = NULL;
    assert_int_equal(dynem_bake(NULL, a, &d, &r), DYNEM_OK);
    char out[] = "/tmp/dynem-limits-XXXXXX";
    int fd = mkstemp(out);
    assert_true(fd >= 0);
    close(fd);
    const dynem_bake_result made = *r;
    for (int lie = 0; lie < 8; ++lie) {
        const char* message = NULL;
        switch (lie) { /* each changes the live result in place, then puts it back */
        case 0: r->bands = 3, message = "its bands was changed"; break;
        case 1: r->coeffs = 9, message = "its coeffs was changed"; break;
        case 2: r->colour_channels = 3, message = "its colour_channels was changed"; break;
        case 3: r->vertex_count += 1, message = "its vertex_count was changed"; break;
        case 4: r->plane_vertex_count += 1, message = "its plane_vertex_count was changed"; break;
        case 5: r->plane_resolution = 3, message = "its plane_resolution was changed"; break;
        case 6: r->transfer = NULL, message = "its transfer was changed"; break;
        case 7: r->desc.bands = 3, message = "its desc.bands was changed"; break;
        }
        expect_failure(dynem_bake_write_glb(NULL, a, r, out), DYNEM_ERROR_INVALID_ARGUMENT, message);
        *r = made;
    }
    dynem_bake_result copy = *r;
    expect_failure(dynem_bake_write_glb(NULL, a, &copy, out), DYNEM_ERROR_INVALID_ARGUMENT, "not a result of dynem_bake");
    expect_failure(dynem_bake_write_glb(NULL, other, r, out), DYNEM_ERROR_INVALID_ARGUMENT, "vertices, the asset has 3");
    uint32_t kept = r->plane_indices[23];
    r->plane_indices[23] = r->plane_vertex_count;
    expect_failure(dynem_bake_write_glb(NULL, a, r, out), DYNEM_ERROR_INVALID_ARGUMENT, "plane_indices[23] = 9 out of range");
    r->plane_indices[23] = kept;
    assert_int_equal(dynem_bake(NULL, a, &d, &freed), DYNEM_OK);
    dynem_bake_result_free(freed); /* only its address is compared, never read */
    if (freed != r)
        expect_failure(dynem_bake_write_glb(NULL, a, freed, out), DYNEM_ERROR_INVALID_ARGUMENT, "not a result of dynem_bake");
    assert_int_equal(dynem_bake_write_glb(NULL, a, r, out), DYNEM_OK);
    dynem_asset* back = NULL;
    assert_int_equal(dynem_asset_load(NULL, out, NULL, &back), DYNEM_OK);
    assert_int_equal(back->transfer_bands, 2);
    assert_int_equal(back->plane.vertex_count, 9);
    dynem_asset_free(back);
    unlink(out);
    dynem_bake_result_free(r);
    dynem_asset_free(other);
    dynem_asset_free(a);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_json_depth),       cmocka_unit_test(test_node_graphs),
        cmocka_unit_test(test_external_uris),    cmocka_unit_test(test_sizes_and_files),
        cmocka_unit_test(test_index_types),      cmocka_unit_test(test_transfer_extras),
        cmocka_unit_test(test_options_struct_size), cmocka_unit_test(test_lying_result),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
