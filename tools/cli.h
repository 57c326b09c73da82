/* cli.h — how a `dynem` subcommand registers itself (one file per command, tools/cmd_*.c):
 *
 *   DYNEM_COMMAND(sh, "sh IMAGE [--bands N] ...", "print SH coefficients of an image")
 *   { ... return 0; }   // body receives (int argc, char** argv), argv[0] = "sh"
 *
 * Commands are registered before main() runs; `dynem help` lists them. Each command also
 * declares its options, once, beside its parser:
 *
 *   DYNEM_COMMAND_OPTIONS(sh,
 *       {"--bands", "N", "5", "SH bands to project"},
 *       {"--json", NULL, NULL, "print JSON"})
 *
 * `dynem CMD --help`, `dynem help CMD` and the README's command table (`dynem help
 * --markdown`) come from these tables; tests/test_cli_help.sh checks that every option in
 * a table is accepted by the command's parser and every option its parser compares is in
 * the table, and that the README's table is up to date (README.md "Commands" says how to
 * regenerate it). A new option: the parser's branch, its table entry, the README table. */
#ifndef DYNEM_CLI_H
#define DYNEM_CLI_H

#include <stddef.h> /* NULL in option tables */

typedef int (*dynem_cli_fn)(int argc, char** argv);
void dynem_cli_register(const char* name, const char* usage, const char* summary, dynem_cli_fn fn);

#define DYNEM_COMMAND(ident, usage, summary)                                          \
    static int dynem_cmd_##ident(int argc, char** argv);                              \
    __attribute__((constructor)) static void dynem_cmd_register_##ident(void)         \
    {                                                                                 \
        dynem_cli_register(#ident, usage, summary, dynem_cmd_##ident);                \
    }                                                                                 \
    static int dynem_cmd_##ident(int argc, char** argv)

/* One option of a command. name: "--bands", or aliases "-o, --out"; arg: the value's
 * placeholder ("N", "X,Y,Z"), NULL for a flag; def: the default as a user would write or
 * read it ("5", "all cores"), NULL when there is none (unset, or a required option: say so
 * in help); help: one line. */
typedef struct dynem_cli_option {
    const char* name;
    const char* arg;
    const char* def;
    const char* help;
} dynem_cli_option;
/* options: terminated by an entry whose name is NULL. */
void dynem_cli_register_options(const char* command, const dynem_cli_option* options);

#define DYNEM_COMMAND_OPTIONS(ident, ...)                                             \
    static const dynem_cli_option dynem_cmd_options_##ident[] = {__VA_ARGS__, {0}};  \
    __attribute__((constructor)) static void dynem_cmd_register_options_##ident(void) \
    {                                                                                 \
        dynem_cli_register_options(#ident, dynem_cmd_options_##ident);                \
    }

/* The one line for an option the parser does not know (the same words in every command,
 * with where to look); returns 2, the exit status of a usage error. */
int dynem_cli_unknown_option(const char* command, const char* arg);

/* Small shared helpers for option parsing: return 0 on success, print and return -1. */
int dynem_cli_parse_int(const char* opt, const char* text, long min, long max, long* out);
int dynem_cli_parse_double(const char* opt, const char* text, double* out);
/* A number in [min, max] (the message states the range: use it for a value that has one,
 * e.g. before a float cast). */
int dynem_cli_parse_double_range(const char* opt, const char* text, double min, double max, double* out);
/* Returns the value after argv[*i] (advancing *i), or NULL with a message. */
const char* dynem_cli_value(int argc, char** argv, int* i);

#endif
