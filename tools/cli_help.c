/* cli_help.c — the commands' option tables (DYNEM_COMMAND_OPTIONS, cli.h) and the help
 * printed from them. */
#include "cli_help.h"

#include <stdlib.h>
#include <string.h>

#define MAX_TABLES 64

static struct option_table {
    const char* command;
    const dynem_cli_option* options;
} tables[MAX_TABLES];
static int table_count;

/* What every command accepts, after its own options. */
static const dynem_cli_option help_option = {"-h, --help", NULL, NULL, "print this help and exit"};

void dynem_cli_register_options(const char* command, const dynem_cli_option* options)
{
    if (table_count == MAX_TABLES) {
        fprintf(stderr, "dynem: too many option tables (raise MAX_TABLES)\n");
        abort();
    }
    tables[table_count++] = (struct option_table){command, options};
}

const dynem_cli_option* dynem_cli_options_of(const char* command)
{
    for (int i = 0; i < table_count; ++i)
        if (!strcmp(tables[i].command, command)) return tables[i].options;
    return NULL;
}

int dynem_cli_unknown_option(const char* command, const char* arg)
{
    fprintf(stderr, "dynem %s: unknown option '%s' (see 'dynem %s --help')\n", command, arg, command);
    return 2;
}

/* 1 when arg is one of the names in "-o, --out". */
static int names_match(const char* names, const char* arg)
{
    size_t n = strlen(arg);
    for (const char* p = names; *p;) {
        size_t len = strcspn(p, ",");
        if (len == n && !strncmp(p, arg, n)) return 1;
        p += len;
        while (*p == ',' || *p == ' ') ++p;
    }
    return 0;
}

static int takes_value(const dynem_cli_option* options, const char* arg)
{
    for (const dynem_cli_option* o = options; o && o->name; ++o)
        if (names_match(o->name, arg)) return o->arg != NULL;
    return 0;
}

int dynem_cli_wants_help(const char* command, int argc, char** argv)
{
    const dynem_cli_option* options = dynem_cli_options_of(command);
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) return 1;
        if (takes_value(options, argv[i])) ++i;
    }
    return 0;
}

static void print_option(FILE* f, const dynem_cli_option* o)
{
    char left[96];
    snprintf(left, sizeof left, "%s%s%s", o->name, o->arg ? " " : "", o->arg ? o->arg : "");
    fprintf(f, "  %-30s  %s", left, o->help); /* two spaces at least: tests split the columns there */
    if (o->def) fprintf(f, " (default: %s)", o->def);
    fputc('\n', f);
}

void dynem_cli_print_command_help(FILE* f, const char* name, const char* usage, const char* summary)
{
    fprintf(f, "usage: dynem %s\n\n%s\n\noptions:\n", usage, summary);
    for (const dynem_cli_option* o = dynem_cli_options_of(name); o && o->name; ++o) print_option(f, o);
    print_option(f, &help_option);
}

/* Text for a Markdown table cell: '|' escaped. */
static void print_cell(FILE* f, const char* text)
{
    for (const char* p = text; *p; ++p) {
        if (*p == '|') fputc('\\', f);
        fputc(*p, f);
    }
}

void dynem_cli_print_markdown_header(FILE* f)
{
    fprintf(f, "| command | what it does | options (default) |\n|---|---|---|\n");
}

void dynem_cli_print_markdown_row(FILE* f, const char* name, const char* summary)
{
    fprintf(f, "| `dynem %s` | ", name);
    print_cell(f, summary);
    fprintf(f, " |");
    const char* sep = " ";
    for (const dynem_cli_option* o = dynem_cli_options_of(name); o && o->name; ++o, sep = " · ") {
        fprintf(f, "%s`", sep);
        print_cell(f, o->name);
        if (o->arg) fputc(' ', f), print_cell(f, o->arg);
        fputc('`', f);
        if (o->def) fputc(' ', f), fputc('(', f), print_cell(f, o->def), fputc(')', f);
    }
    fprintf(f, " |\n");
}
