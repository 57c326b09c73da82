/* test_asset_mutants.c — the class of defects behind tests/regress/, not just its files:
 * baked .glb files (float and quantised transfer, with a shadow plane) mutated the way the
 * robustness probe mutated them: bytes overwritten, truncations, and JSON numbers
 * replaced by hostile values (negative, huge, fractional, 2^31, 2^32, 1e308). Each mutant
 * goes through import, and when that succeeds, a small bake, the writer and a second
 * import. Every call must return a status (a failure with a message); an accepted asset
 * must keep its invariants (indices and primitive ranges inside the arrays, transfer bands
 * in range). Run under ASan+UBSan too, where an out-of-bounds read or an overflowing
 * conversion aborts the test. Deterministic (fixed seed), a few seconds. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "dynem/bake.h"
#include "meshgen.h"
#include "mutant_util.h"

enum { MUTANTS_PER_KIND = 500 };

static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static uint32_t rng(void) { return mutant_rng(&rng_state); }

/* A baked sphere with a plane, written by our own writer (quantised or float). */
static bytes baked_sphere(int quantize, const char* tmp)
{
    dynem_asset* a = NULL;
    assert_int_equal(dynem__meshgen(NULL, "sphere", 0, &a), DYNEM_OK);
    dynem_bake_desc d = {.rays = 8, .bands = 3, .plane_resolution = 4};
    dynem_bake_result* r = NULL;
    assert_int_equal(dynem_bake(NULL, a, &d, &r), DYNEM_OK);
    dynem_glb_write_options wo = {.quantize = quantize};
    assert_int_equal(dynem_bake_write_glb_ex(NULL, a, r, &wo, tmp), DYNEM_OK);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
    return mutant_read_file(tmp);
}

static uint32_t le32(const uint8_t* p) { return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24; }
static void put_le32(uint8_t* p, uint32_t v) { p[0] = v, p[1] = v >> 8, p[2] = v >> 16, p[3] = v >> 24; }

/* The GLB with JSON chunk bytes [at, at+len) replaced by text; lengths kept consistent
 * (the JSON chunk padded with spaces), so the mutant reaches the glTF checks. */
static bytes replace_in_json(const bytes* glb, size_t at, size_t len, const char* text)
{
    uint32_t json_len = le32(glb->data + 12);
    size_t tail = glb->size - 20 - json_len, n = strlen(text);
    size_t new_json = json_len - len + n, padded = (new_json + 3) & ~(size_t)3;
    bytes m = {.size = 20 + padded + tail};
    m.data = malloc(m.size);
    assert_non_null(m.data);
    memcpy(m.data, glb->data, 20 + at);
    memcpy(m.data + 20 + at, text, n);
    memcpy(m.data + 20 + at + n, glb->data + 20 + at + len, json_len - at - len);
    memset(m.data + 20 + new_json, ' ', padded - new_json);
    memcpy(m.data + 20 + padded, glb->data + 20 + json_len, tail);
    put_le32(m.data + 8, (uint32_t)m.size);
    put_le32(m.data + 12, (uint32_t)padded);
    return m;
}

/* The k-th number token of the JSON chunk (k modulo their count). */
static int nth_number(const bytes* glb, uint32_t k, size_t* at, size_t* len)
{
    const char* j = (const char*)glb->data + 20;
    size_t n = le32(glb->data + 12), count = 0, i;
    for (int pass = 0; pass < 2; ++pass) {
        size_t seen = 0;
        int in_string = 0;
        for (i = 0; i < n; ++i) {
            char c = j[i];
            if (in_string) {
                if (c == '\\') ++i;
                else if (c == '"') in_string = 0;
                continue;
            }
            if (c == '"') in_string = 1;
            if (!((c >= '0' && c <= '9') || c == '-')) continue;
            size_t e = i;
            while (e < n && strchr("0123456789+-.eE", j[e])) ++e;
            if (pass == 1 && seen == k % count) {
                *at = i, *len = e - i;
                return 1;
            }
            ++seen, i = e - 1;
        }
        count = seen;
        if (!count) return 0;
    }
    return 0;
}

static bytes mutate(const bytes* base, int kind)
{
    static const char* hostile[] = {"-1", "0", "1e20", "-1e20", "2.5", "2147483648", "4294967296", "1e308", "-0", "65536"};
    if (kind == 1) { /* a JSON number replaced */
        size_t at = 0, len = 0;
        assert_true(nth_number(base, rng(), &at, &len));
        return replace_in_json(base, at, len, hostile[rng() % (sizeof hostile / sizeof *hostile)]);
    }
    bytes m = {.size = base->size, .data = malloc(base->size)};
    assert_non_null(m.data);
    memcpy(m.data, base->data, base->size);
    if (kind == 2) { /* truncated */
        m.size = rng() % base->size;
        return m;
    }
    for (uint32_t k = 1 + rng() % 8; k--;) { /* bytes overwritten, anywhere */
        size_t at = rng() % m.size;
        m.data[at] = (uint8_t)(rng() % 3 == 0 ? 0xFF : rng());
    }
    return m;
}

static void check_invariants(const dynem_asset* a)
{
    for (uint32_t i = 0; i < a->index_count; ++i) assert_true(a->indices[i] < a->vertex_count);
    for (uint32_t p = 0; p < a->primitive_count; ++p) {
        const dynem_asset_primitive* q = &a->primitives[p];
        assert_true((uint64_t)q->first_vertex + q->vertex_count <= a->vertex_count);
        assert_true((uint64_t)q->first_index + q->index_count <= a->index_count);
    }
    assert_true(a->transfer_bands >= 0 && a->transfer_bands <= DYNEM_BAKE_MAX_BANDS);
    if (a->transfer_bands) assert_true(a->transfer_channels == 1 || a->transfer_channels == 3);
    for (uint32_t i = 0; i < a->plane.index_count; ++i) assert_true(a->plane.indices[i] < a->plane.vertex_count);
}

static int failed_with_message(dynem_status st)
{
    assert_true(st != DYNEM_OK);
    assert_true(strlen(dynem_last_error()) > 0);
    return 1;
}

/* One mutant through import → bake → write → import; returns 1 if it was imported. */
static int run_mutant(const bytes* m, const char* out)
{
    dynem_asset* a = NULL;
    dynem_status st = dynem_asset_load_memory(NULL, m->data, m->size, NULL, &a);
    if (st != DYNEM_OK) return !failed_with_message(st);
    check_invariants(a);
    dynem_bake_desc d = {.rays = 4, .bands = 2, .plane_resolution = 2};
    dynem_bake_result* r = NULL;
    st = dynem_bake(NULL, a, &d, &r);
    if (st == DYNEM_OK) {
        st = dynem_bake_write_glb(NULL, a, r, out);
        if (st == DYNEM_OK) {
            dynem_asset* back = NULL;
            st = dynem_asset_load(NULL, out, NULL, &back);
            if (st == DYNEM_OK) check_invariants(back), dynem_asset_free(back);
            else failed_with_message(st);
        } else {
            failed_with_message(st);
        }
    } else {
        failed_with_message(st);
    }
    dynem_bake_result_free(r);
    dynem_asset_free(a);
    return 1;
}

static void test_mutants(void** s)
{
    (void)s;
    char out[] = "/tmp/dynem-mutants-XXXXXX";
    int fd = mkstemp(out);
    assert_true(fd >= 0);
    close(fd);
    for (int quantize = 0; quantize < 2; ++quantize) {
        bytes base = baked_sphere(quantize, out);
        for (int kind = 0; kind < 3; ++kind) {
            int imported = 0;
            for (int i = 0; i < MUTANTS_PER_KIND; ++i) {
                bytes m = mutate(&base, kind);
                imported += run_mutant(&m, out);
                free(m.data);
            }
            /* both paths exercised: some mutants refused, and (except truncations, which
             * cut the BIN chunk or the JSON) some imported and baked */
            assert_true(imported < MUTANTS_PER_KIND);
            if (kind != 2) assert_true(imported > 0);
            print_message("quantize %d, mutation %d: %d of %d imported\n", quantize, kind, imported, MUTANTS_PER_KIND);
        }
        free(base.data);
    }
    unlink(out);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_mutants)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
