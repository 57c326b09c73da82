/* test_json_depth.c — the nesting bound run before cJSON parses a tool's JSON: exact at
 * the limit, blind to brackets inside strings (escapes included), linear on 10^6 levels,
 * and cJSON agrees on the depth of what it accepts. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "json_depth.h"

/* depth nested arrays (or objects {"a": ...}) around a number. */
static char* nested(int depth, int objects)
{
    size_t cap = (size_t)depth * 6 + 8, n = 0;
    char* s = malloc(cap);
    assert_non_null(s);
    for (int i = 0; i < depth; ++i) n += (size_t)(objects ? sprintf(s + n, "{\"a\":") : sprintf(s + n, "["));
    n += (size_t)sprintf(s + n, "1");
    for (int i = 0; i < depth; ++i) s[n++] = objects ? '}' : ']';
    s[n] = 0;
    return s;
}

static int exceeds(const char* s, int max) { return dynem_tool_json_depth_exceeds(s, strlen(s), max); }

static void test_limit_is_exact(void** state)
{
    (void)state;
    for (int objects = 0; objects < 2; ++objects) {
        char* at = nested(DYNEM_TOOL_JSON_MAX_DEPTH, objects);
        char* over = nested(DYNEM_TOOL_JSON_MAX_DEPTH + 1, objects);
        assert_int_equal(exceeds(at, DYNEM_TOOL_JSON_MAX_DEPTH), 0);
        assert_int_equal(exceeds(over, DYNEM_TOOL_JSON_MAX_DEPTH), 1);
        cJSON* j = cJSON_Parse(at); /* what passes the bound is ordinary JSON to cJSON */
        assert_non_null(j);
        cJSON_Delete(j);
        free(at), free(over);
    }
    /* siblings do not add up: depth is the deepest path, not the bracket count */
    assert_int_equal(exceeds("[[1],[2],[3],{\"a\":4}]", 2), 0);
    assert_int_equal(exceeds("[[1],[2],[[3]]]", 2), 1);
    assert_int_equal(exceeds("", 0), 0);
    assert_int_equal(exceeds("1", 0), 0);
    assert_int_equal(exceeds("[]", 0), 1);
    assert_int_equal(exceeds("]]]][[", 1), 1); /* stray closers do not buy depth */
}

static void test_strings_are_skipped(void** state)
{
    (void)state;
    assert_int_equal(exceeds("[\"[[[[{{{{\"]", 1), 0);
    assert_int_equal(exceeds("{\"k\\\"[[[\": \"\\\\\"}", 1), 0); /* \" and \\ inside strings */
    assert_int_equal(exceeds("[\"\\\\\", [[1]]]", 2), 1);          /* string ends after \\ */
    /* length, not NUL: a bracket past len is not seen, one before it is */
    assert_int_equal(dynem_tool_json_depth_exceeds("[[[[", 2, 2), 0);
    assert_int_equal(dynem_tool_json_depth_exceeds("[[[[", 3, 2), 1);
    assert_int_equal(dynem_tool_json_depth_exceeds("\"\\", 2, 0), 0); /* escape at the very end */
}

static void test_million_levels(void** state)
{
    (void)state;
    char* deep = nested(1000000, 0);
    assert_int_equal(exceeds(deep, DYNEM_TOOL_JSON_MAX_DEPTH), 1);
    free(deep);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_limit_is_exact),
        cmocka_unit_test(test_strings_are_skipped),
        cmocka_unit_test(test_million_levels),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
