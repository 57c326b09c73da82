/* minimal-host — the smallest program that loads libdynem: create a context with a
 * logger, provoke one error to see it logged, print the version. */
#include <dynem/dynem.h>
#include <stdio.h>

static void print_log(dynem_log_level level, const char* message, void* user_data)
{
    (void)user_data;
    fprintf(stderr, "[dynem %d] %s\n", (int)level, message);
}

int main(void)
{
    dynem_context_desc desc = {.logger = {.func = print_log}};
    dynem_context* ctx = NULL;
    dynem_status st = dynem_context_create(&desc, &ctx);
    if (st != DYNEM_OK) {
        fprintf(stderr, "dynem_context_create: %s: %s\n", dynem_status_string(st), dynem_last_error());
        return 1;
    }
    printf("dynem %s\n", dynem_version_string());
    dynem_context_destroy(ctx);
    return 0;
}
