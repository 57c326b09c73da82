/* test_core.c — context lifetime, status strings, last error, logger, struct_size. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <string.h>

#include "dynem/dynem.h"

static void test_version(void** state)
{
    (void)state;
    assert_int_equal(dynem_version(), (0u << 16) | (1u << 8) | 0u);
    assert_string_equal(dynem_version_string(), "0.1.0");
}

static void test_status_strings(void** state)
{
    (void)state;
    assert_string_equal(dynem_status_string(DYNEM_OK), "ok");
    for (int s = 0; s < DYNEM_STATUS_COUNT; ++s) {
        const char* text = dynem_status_string((dynem_status)s);
        assert_non_null(text);
        assert_string_not_equal(text, "unknown status");
        for (int t = 0; t < s; ++t) assert_string_not_equal(text, dynem_status_string((dynem_status)t));
    }
    assert_string_equal(dynem_status_string(DYNEM_STATUS_COUNT), "unknown status");
    assert_string_equal(dynem_status_string((dynem_status)-1), "unknown status");
}

typedef struct captured {
    int calls;
    dynem_log_level level;
    char text[256];
} captured;

static void capture_log(dynem_log_level level, const char* message, void* user)
{
    captured* c = user;
    c->calls++;
    c->level = level;
    strncpy(c->text, message, sizeof c->text - 1);
}

static void test_create_defaults_and_destroy_null(void** state)
{
    (void)state;
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    assert_non_null(ctx);
    dynem_context_destroy(ctx);
    dynem_context_destroy(NULL);
    dynem_context_desc zero = {0};
    assert_int_equal(dynem_context_create(&zero, &ctx), DYNEM_OK);
    dynem_context_destroy(ctx);
}

static void test_bad_arguments(void** state)
{
    (void)state;
    assert_int_equal(dynem_context_create(NULL, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "out_ctx"));

    dynem_context_desc too_big = {.struct_size = sizeof(dynem_context_desc) + 8};
    dynem_context* ctx = (dynem_context*)0x1;
    assert_int_equal(dynem_context_create(&too_big, &ctx), DYNEM_ERROR_UNSUPPORTED);
    assert_null(ctx);
    assert_non_null(strstr(dynem_last_error(), "struct_size"));

    dynem_context_desc bad_level = {.logger = {.min_level = (dynem_log_level)9}};
    assert_int_equal(dynem_context_create(&bad_level, &ctx), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(ctx);
}

static void test_logger_levels(void** state)
{
    (void)state;
    captured c = {0};
    dynem_context_desc desc = {.struct_size = sizeof desc,
                               .logger = {.func = capture_log, .user_data = &c, .min_level = DYNEM_LOG_WARN}};
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(&desc, &ctx), DYNEM_OK);
    dynem_log(ctx, DYNEM_LOG_INFO, "dropped");
    assert_int_equal(c.calls, 0);
    dynem_log(ctx, DYNEM_LOG_ERROR, "kept");
    assert_int_equal(c.calls, 1);
    assert_int_equal(c.level, DYNEM_LOG_ERROR);
    assert_string_equal(c.text, "kept");
    dynem_log(ctx, DYNEM_LOG_ERROR, NULL);
    assert_int_equal(c.calls, 1);
    dynem_log(NULL, DYNEM_LOG_ERROR, "no context");
    dynem_context_destroy(ctx);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_version),
        cmocka_unit_test(test_status_strings),
        cmocka_unit_test(test_create_defaults_and_destroy_null),
        cmocka_unit_test(test_bad_arguments),
        cmocka_unit_test(test_logger_levels),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
