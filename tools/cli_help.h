/* cli_help.h — help text of the `dynem` commands, from their option tables (cli.h):
 * `dynem CMD --help`, `dynem help CMD` and the README's command table. */
#ifndef DYNEM_CLI_HELP_H
#define DYNEM_CLI_HELP_H

#include "cli.h"

#include <stdio.h>

/* The table registered for a command, or NULL. */
const dynem_cli_option* dynem_cli_options_of(const char* command);

/* 1 when the arguments after the command name ask for help: "--help" or "-h" where an
 * option is expected (not as the value of an option that takes one). */
int dynem_cli_wants_help(const char* command, int argc, char** argv);

/* usage, summary, then every option with its argument, default and text. */
void dynem_cli_print_command_help(FILE* f, const char* name, const char* usage, const char* summary);

/* The README's command table: a header, then one row per call. */
void dynem_cli_print_markdown_header(FILE* f);
void dynem_cli_print_markdown_row(FILE* f, const char* name, const char* summary);

#endif
