/* cli.h — how a `dynem` subcommand registers itself (one file per command, tools/cmd_*.c):
 *
 *   DYNEM_COMMAND(sh, "sh IMAGE [--bands N] ...", "print SH coefficients of an image")
 *   { ... return 0; }   // body receives (int argc, char** argv), argv[0] = "sh"
 *
 * Commands are registered before main() runs; `dynem help` lists them. */
#ifndef DYNEM_CLI_H
#define DYNEM_CLI_H

typedef int (*dynem_cli_fn)(int argc, char** argv);
void dynem_cli_register(const char* name, const char* usage, const char* summary, dynem_cli_fn fn);

#define DYNEM_COMMAND(ident, usage, summary)                                          \
    static int dynem_cmd_##ident(int argc, char** argv);                              \
    __attribute__((constructor)) static void dynem_cmd_register_##ident(void)         \
    {                                                                                 \
        dynem_cli_register(#ident, usage, summary, dynem_cmd_##ident);                \
    }                                                                                 \
    static int dynem_cmd_##ident(int argc, char** argv)

/* Small shared helpers for option parsing: return 0 on success, print and return -1. */
int dynem_cli_parse_int(const char* opt, const char* text, long min, long max, long* out);
int dynem_cli_parse_double(const char* opt, const char* text, double* out);
/* A number in [min, max] (the message states the range: use it for a value that has one,
 * e.g. before a float cast). */
int dynem_cli_parse_double_range(const char* opt, const char* text, double min, double max, double* out);
/* Returns the value after argv[*i] (advancing *i), or NULL with a message. */
const char* dynem_cli_value(int argc, char** argv, int* i);

#endif
