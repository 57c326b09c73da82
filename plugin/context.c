/* context.c — the root object: logging, per-thread last error, version, status text. */
#include "internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static _Thread_local char last_error[1024];

uint32_t dynem_version(void) { return DYNEM_VERSION; }

const char* dynem_version_string(void)
{
#define DYNEM_STR2(x) #x
#define DYNEM_STR(x) DYNEM_STR2(x)
    return DYNEM_STR(DYNEM_VERSION_MAJOR) "." DYNEM_STR(DYNEM_VERSION_MINOR) "." DYNEM_STR(DYNEM_VERSION_PATCH);
}

const char* dynem_status_string(dynem_status status)
{
    static const char* const names[DYNEM_STATUS_COUNT] = {
        [DYNEM_OK] = "ok",
        [DYNEM_ERROR_INVALID_ARGUMENT] = "invalid argument",
        [DYNEM_ERROR_OUT_OF_MEMORY] = "out of memory",
        [DYNEM_ERROR_IO] = "i/o error",
        [DYNEM_ERROR_FORMAT] = "malformed data",
        [DYNEM_ERROR_UNSUPPORTED] = "unsupported",
        [DYNEM_ERROR_STATE] = "call out of order",
        [DYNEM_ERROR_NO_DATA] = "no data",
        [DYNEM_ERROR_OVERFLOW] = "size overflow",
        [DYNEM_ERROR_GL] = "OpenGL error",
        [DYNEM_ERROR_INTERNAL] = "internal error",
    };
    if ((unsigned)status >= DYNEM_STATUS_COUNT) return "unknown status";
    return names[status];
}

const char* dynem_last_error(void) { return last_error; }

static void log_message(dynem_context* ctx, dynem_log_level level, const char* message)
{
    if (!ctx || !ctx->logger.func || level < ctx->logger.min_level) return;
    ctx->logger.func(level, message, ctx->logger.user_data);
}

void dynem_log(dynem_context* ctx, dynem_log_level level, const char* message)
{
    if (message) log_message(ctx, level, message);
}

void dynem__logf(dynem_context* ctx, dynem_log_level level, const char* fmt, ...)
{
    if (!ctx || !ctx->logger.func || level < ctx->logger.min_level) return;
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    log_message(ctx, level, buf);
}

dynem_status dynem__fail(dynem_context* ctx, dynem_status status, const char* fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last_error, sizeof last_error, fmt, ap);
    va_end(ap);
    log_message(ctx, DYNEM_LOG_ERROR, last_error);
    return status;
}

dynem_status dynem__check_struct_size(dynem_context* ctx, uint32_t given, size_t known, const char* what)
{
    if (given != 0 && given > known)
        return dynem__fail(ctx, DYNEM_ERROR_UNSUPPORTED,
                           "%s: struct_size %u is larger than this library's %zu (newer header?)",
                           what, given, known);
    return DYNEM_OK;
}

dynem_status dynem__caller_struct_size(dynem_context* ctx, const void* caller, size_t known, const char* what, size_t* n)
{
    uint32_t given;
    memcpy(&given, caller, sizeof given);
    dynem_status st = dynem__check_struct_size(ctx, given, known, what);
    if (st != DYNEM_OK) return st;
    if (given != 0 && given < sizeof given)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "%s: struct_size %u is smaller than the struct_size field itself", what, given);
    *n = given ? given : known;
    return DYNEM_OK;
}

dynem_status dynem__read_desc(dynem_context* ctx, void* dst, size_t known, const void* src, const char* what)
{
    memset(dst, 0, known);
    if (src) {
        size_t n;
        dynem_status st = dynem__caller_struct_size(ctx, src, known, what, &n);
        if (st != DYNEM_OK) return st;
        memcpy(dst, src, n);
    }
    uint32_t size = (uint32_t)known;
    memcpy(dst, &size, sizeof size);
    return DYNEM_OK;
}

dynem_status dynem_context_create(const dynem_context_desc* desc, dynem_context** out_ctx)
{
    if (!out_ctx) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_context_create: out_ctx is NULL");
    *out_ctx = NULL;
    dynem_context_desc d;
    dynem_status st = dynem__read_desc(NULL, &d, sizeof d, desc, "dynem_context_desc");
    if (st != DYNEM_OK) return st;
    if ((unsigned)d.logger.min_level > DYNEM_LOG_ERROR)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_context_create: logger.min_level %d out of range",
                           (int)d.logger.min_level);
    dynem_context* ctx = calloc(1, sizeof *ctx);
    if (!ctx) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_context_create: out of memory");
    ctx->logger = d.logger;
    *out_ctx = ctx;
    return DYNEM_OK;
}

void dynem_context_destroy(dynem_context* ctx) { free(ctx); }
