/* cli_options_bench.c — the option table of `dynem bench` (its parser: bench/bench.c). */
#include "cli.h"

DYNEM_COMMAND_OPTIONS(bench,
    {"--only", "PREFIX", "all", "run only the entries whose name starts with PREFIX"},
    {"--json", "FILE", NULL, "also write the results and the machine's description as JSON"},
    {"--list", NULL, NULL, "list the entries (with --only: those matching) and exit"})
