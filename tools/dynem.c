/* dynem.c — the command-line tool's entry point: dispatches to registered commands. */
#include "cli.h"
#include "cli_help.h"
#include "dynem/dynem.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_COMMANDS 64

static struct command {
    const char* name;
    const char* usage;
    const char* summary;
    dynem_cli_fn fn;
} commands[MAX_COMMANDS];
static int command_count;

void dynem_cli_register(const char* name, const char* usage, const char* summary, dynem_cli_fn fn)
{
    if (command_count == MAX_COMMANDS) {
        fprintf(stderr, "dynem: too many commands (raise MAX_COMMANDS)\n");
        abort();
    }
    commands[command_count++] = (struct command){name, usage, summary, fn};
}

static int by_name(const void* a, const void* b)
{
    return strcmp(((const struct command*)a)->name, ((const struct command*)b)->name);
}

static void print_help(FILE* f)
{
    fprintf(f, "dynem %s — coherent AR lighting from RGB-D environment maps\n\nusage: dynem COMMAND [options]\n\n",
            dynem_version_string());
    for (int i = 0; i < command_count; ++i)
        fprintf(f, "  %-60s %s\n", commands[i].usage, commands[i].summary);
    fprintf(f, "\n'dynem help COMMAND' or 'dynem COMMAND --help': its options and their defaults.\n");
}

static const struct command* find_command(const char* name)
{
    for (int i = 0; i < command_count; ++i)
        if (!strcmp(name, commands[i].name)) return &commands[i];
    return NULL;
}

static int unknown_command(const char* name)
{
    fprintf(stderr, "dynem: unknown command '%s' (try 'dynem help')\n", name);
    return 2;
}

/* dynem help [COMMAND | --markdown] */
static int help_command(int argc, char** argv)
{
    if (argc < 2) {
        print_help(stdout);
        return 0;
    }
    if (argc > 2) {
        fprintf(stderr, "dynem help: one COMMAND or --markdown\n");
        return 2;
    }
    if (!strcmp(argv[1], "--markdown")) {
        dynem_cli_print_markdown_header(stdout);
        for (int i = 0; i < command_count; ++i) dynem_cli_print_markdown_row(stdout, commands[i].name, commands[i].summary);
        return 0;
    }
    const struct command* c = find_command(argv[1]);
    if (!c) return unknown_command(argv[1]);
    dynem_cli_print_command_help(stdout, c->name, c->usage, c->summary);
    return 0;
}

int dynem_cli_parse_int(const char* opt, const char* text, long min, long max, long* out)
{
    char* end = NULL;
    errno = 0;
    long v = text ? strtol(text, &end, 10) : 0;
    if (!text || errno || end == text || *end || v < min || v > max) {
        fprintf(stderr, "dynem: %s expects an integer in [%ld, %ld], got '%s'\n", opt, min, max, text ? text : "");
        return -1;
    }
    *out = v;
    return 0;
}

int dynem_cli_parse_double(const char* opt, const char* text, double* out)
{
    char* end = NULL;
    errno = 0;
    double v = text ? strtod(text, &end) : 0;
    if (!text || errno || end == text || *end || !isfinite(v)) {
        fprintf(stderr, "dynem: %s expects a finite number, got '%s'\n", opt, text ? text : "");
        return -1;
    }
    *out = v;
    return 0;
}

int dynem_cli_parse_double_range(const char* opt, const char* text, double min, double max, double* out)
{
    char* end = NULL;
    double v = text ? strtod(text, &end) : 0;
    if (!text || end == text || *end || !(v >= min && v <= max)) { /* NaN and ±Inf fail too */
        fprintf(stderr, "dynem: %s expects a number in [%g, %g], got '%s'\n", opt, min, max, text ? text : "");
        return -1;
    }
    *out = v;
    return 0;
}

const char* dynem_cli_value(int argc, char** argv, int* i)
{
    if (*i + 1 >= argc) {
        fprintf(stderr, "dynem: %s needs a value\n", argv[*i]);
        return NULL;
    }
    return argv[++*i];
}

DYNEM_COMMAND(version, "version", "print the library version")
{
    (void)argc, (void)argv;
    printf("dynem %s\n", dynem_version_string());
    return 0;
}

int main(int argc, char** argv)
{
    qsort(commands, (size_t)command_count, sizeof commands[0], by_name);
    if (argc < 2) {
        print_help(stderr);
        return 2;
    }
    if (!strcmp(argv[1], "help") || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))
        return help_command(argc - 1, argv + 1);
    const struct command* c = find_command(argv[1]);
    if (!c) return unknown_command(argv[1]);
    if (dynem_cli_wants_help(c->name, argc - 1, argv + 1)) {
        dynem_cli_print_command_help(stdout, c->name, c->usage, c->summary);
        return 0;
    }
    return c->fn(argc - 1, argv + 1);
}
