/* test_meshgen.c — the test-support meshes report their own refusals through the public
 * API only: status, dynem__meshgen_last_error() and the context's logger. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <string.h>

#include "meshgen.h"

/* Keeps the last error-level message (user: char[256]). */
static void keep_last_error(dynem_log_level level, const char* message, void* user)
{
    if (level == DYNEM_LOG_ERROR) snprintf(user, 256, "%s", message);
}

static void test_unknown_kind_is_refused_with_a_message(void** state)
{
    (void)state;
    char logged[256] = "";
    dynem_context* ctx = NULL;
    dynem_context_desc cd = {.logger = {.func = keep_last_error, .user_data = logged}};
    assert_int_equal(dynem_context_create(&cd, &ctx), DYNEM_OK);
    dynem_asset* a = NULL;
    assert_int_equal(dynem__meshgen(ctx, "teapot", 0, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(a);
    assert_non_null(strstr(dynem__meshgen_last_error(), "teapot"));
    assert_non_null(strstr(dynem__meshgen_last_error(), "unknown mesh"));
    assert_string_equal(logged, dynem__meshgen_last_error());
    dynem_context_destroy(ctx);
}

static void test_null_arguments_are_refused(void** state)
{
    (void)state;
    dynem_asset* a = NULL;
    assert_int_equal(dynem__meshgen(NULL, NULL, 0, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_string_equal(dynem__meshgen_last_error(), "meshgen: NULL argument");
    assert_int_equal(dynem__meshgen(NULL, "sphere", 0, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_string_equal(dynem__meshgen_last_error(), "meshgen: sphere: NULL argument");
}

/* Each kind builds through dynem_asset_from_arrays; the triangle's data is known exactly. */
static void test_every_kind_builds(void** state)
{
    (void)state;
    const char* kinds[] = {"sphere", "cavity", "triangle", "box", "disc"};
    for (size_t k = 0; k < sizeof kinds / sizeof *kinds; ++k) {
        dynem_asset* a = NULL;
        assert_int_equal(dynem__meshgen(NULL, kinds[k], 1, &a), DYNEM_OK);
        assert_non_null(a);
        assert_true(a->vertex_count >= 3 && a->index_count % 3 == 0 && a->index_count >= 3);
        if (!strcmp(kinds[k], "triangle")) {
            const float p[9] = {-1, 0, -1, 0, 0, 1, 1, 0, -1};
            assert_int_equal(a->vertex_count, 3);
            assert_memory_equal(a->positions, p, sizeof p);
        }
        dynem_asset_free(a);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_unknown_kind_is_refused_with_a_message),
        cmocka_unit_test(test_null_arguments_are_refused),
        cmocka_unit_test(test_every_kind_builds),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
