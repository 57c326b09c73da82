/* cmd_mesh.c — `dynem mesh`: procedural test meshes with known transfer, as .glb. */
#include "cli.h"
#include "dynem/bake.h"
#include "meshgen.h"

#include <stdio.h>
#include <string.h>

DYNEM_COMMAND_OPTIONS(mesh,
    {"-o", "OUT.glb", NULL, "output glTF binary (required)"},
    {"--detail", "N", "3", "sphere and cavity: icosphere subdivisions (0 = 3; at most 7, cavity 6)"})

DYNEM_COMMAND(mesh, "mesh sphere|cavity|triangle|box|disc -o OUT.glb [--detail N]",
              "write a procedural test mesh (see tests/support/meshgen.h)")
{
    const char *kind = NULL, *outp = NULL;
    long detail = 0;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "-o")) {
            if (!(outp = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--detail")) {
            if (dynem_cli_parse_int("--detail", dynem_cli_value(argc, argv, &i), 0, 1024, &detail)) return 2;
        } else if (argv[i][0] == '-') {
            return dynem_cli_unknown_option("mesh", argv[i]);
        } else if (!kind) {
            kind = argv[i];
        } else {
            fprintf(stderr, "dynem mesh: unexpected argument '%s'\n", argv[i]);
            return 2;
        }
    }
    if (!kind || !outp) {
        fprintf(stderr, "usage: dynem mesh sphere|cavity|triangle|box|disc -o OUT.glb\n");
        return 2;
    }
    dynem_asset* a = NULL;
    if (dynem__meshgen(NULL, kind, (int)detail, &a) != DYNEM_OK) {
        fprintf(stderr, "dynem mesh: %s\n", dynem__meshgen_last_error());
        return 1;
    }
    if (dynem_bake_write_glb(NULL, a, NULL, outp) != DYNEM_OK) {
        fprintf(stderr, "dynem mesh: %s\n", dynem_last_error());
        dynem_asset_free(a);
        return 1;
    }
    printf("mesh: %s, %u vertices, %u triangles -> %s\n", kind, a->vertex_count, a->index_count / 3, outp);
    dynem_asset_free(a);
    return 0;
}
