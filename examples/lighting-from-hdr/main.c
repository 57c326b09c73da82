/* lighting-from-hdr — SH lighting of a lat-long environment image, the way an AR app
 * lights a diffuse object: project the image (5 bands), then evaluate the irradiance at
 * a few normals. Usage: lighting-from-hdr IMAGE.hdr|.pfm|.exr */
#include <dynem/image.h>
#include <dynem/sh.h>
#include <stdio.h>

int main(int argc, char** argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s IMAGE.hdr|.pfm|.exr\n", argv[0]);
        return 2;
    }
    dynem_image img;
    if (dynem_image_load(argv[1], &img) != DYNEM_OK) {
        fprintf(stderr, "%s\n", dynem_last_error());
        return 1;
    }
    enum { BANDS = 5 };
    float coeffs[BANDS * BANDS][3];
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc desc = {.width = img.width, .height = img.height, .bands = BANDS};
    dynem_em_view em = {.width = img.width, .height = img.height, .colour = img.rgb, .known = img.known};
    if (dynem_sh_projector_create(&desc, &p) != DYNEM_OK ||
        dynem_sh_projector_project(p, &em, coeffs) != DYNEM_OK) {
        fprintf(stderr, "%s\n", dynem_last_error());
        dynem_sh_projector_destroy(p);
        dynem_image_free(&img);
        return 1;
    }
    const struct { const char* name; float n[3]; } normals[] = {
        {"up", {0, 1, 0}}, {"down", {0, -1, 0}}, {"+x", {1, 0, 0}}, {"-z", {0, 0, -1}}};
    for (int i = 0; i < 4; ++i) {
        float e[3];
        dynem_sh_irradiance(BANDS, (const float (*)[3])coeffs, normals[i].n, e);
        printf("irradiance %-4s %.6f %.6f %.6f\n", normals[i].name, e[0], e[1], e[2]);
    }
    dynem_sh_projector_destroy(p);
    dynem_image_free(&img);
    return 0;
}
