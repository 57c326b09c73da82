/* bench_results.c — see bench_results.h. */
#include "bench_results.h"

#include <math.h>
#include <string.h>

void dynem_bench_fibonacci_normals(float* n)
{
    for (int k = 0; k < DYNEM_BENCH_NORMALS; ++k) {
        double y = 1 - 2 * (k + 0.5) / DYNEM_BENCH_NORMALS, r = sqrt(1 - y * y), ph = k * 2.399963229728653;
        n[3 * k] = (float)(r * sin(ph)), n[3 * k + 1] = (float)y, n[3 * k + 2] = (float)(r * cos(ph));
    }
}

double dynem_bench_irradiance_rel_rms(const float* E, const float* Eref)
{
    double num = 0, den = 0;
    for (int i = 0; i < 3 * DYNEM_BENCH_NORMALS; ++i) {
        double d = (double)E[i] - Eref[i];
        num += d * d, den += (double)Eref[i] * Eref[i];
    }
    return den > 0 ? sqrt(num / den) : 0.0;
}

const char* dynem_bench_results_dir(void)
{
#ifdef DYNEM_SOURCE_DIR
    return DYNEM_SOURCE_DIR "/bench/results";
#else
    return "bench/results";
#endif
}

void dynem_bench_load_average(char* out, size_t n)
{
    snprintf(out, n, "?");
    FILE* la = fopen("/proc/loadavg", "r");
    if (!la) return;
    if (!fgets(out, (int)n, la)) snprintf(out, n, "?");
    out[strcspn(out, "\n")] = 0;
    fclose(la);
}

double dynem_bench_plot_x(const dynem_bench_plot* p, double ms)
{
    return p->x0 + p->width * (log10(fmax(ms, 1e-9)) - p->lx0) / (p->lx1 - p->lx0);
}

double dynem_bench_plot_y(const dynem_bench_plot* p, double error)
{
    return p->y0 + p->height * (1 - (log10(fmax(error, 1e-9)) - p->ly0) / (p->ly1 - p->ly0));
}

void dynem_bench_plot_begin(FILE* f, const dynem_bench_plot* p, const char* title, const char* x_title,
                            const char* y_title)
{
    fprintf(f, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"760\" height=\"460\" font-family=\"sans-serif\" "
               "font-size=\"12\">\n<rect width=\"760\" height=\"460\" fill=\"white\"/>\n");
    fprintf(f, "<text x=\"%g\" y=\"18\" font-size=\"14\">%s</text>\n", p->x0, title);
    fprintf(f, "<rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\" fill=\"none\" stroke=\"black\"/>\n", p->x0, p->y0,
            p->width, p->height);
    for (double e = p->lx0; e <= p->lx1; ++e) {
        double x = dynem_bench_plot_x(p, pow(10, e));
        fprintf(f, "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"#ddd\"/><text x=\"%g\" y=\"%g\" "
                   "text-anchor=\"middle\">%g ms</text>\n",
                x, p->y0, x, p->y0 + p->height, x, p->y0 + p->height + 16, pow(10, e));
    }
    for (double e = p->ly0; e <= p->ly1; ++e) {
        double y = dynem_bench_plot_y(p, pow(10, e));
        fprintf(f, "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"#ddd\"/><text x=\"%g\" y=\"%g\" "
                   "text-anchor=\"end\">%g%%</text>\n",
                p->x0, y, p->x0 + p->width, y, p->x0 - 4, y + 4, 100 * pow(10, e));
    }
    fprintf(f, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">%s</text>\n", p->x0 + p->width / 2,
            p->y0 + p->height + 34, x_title);
    fprintf(f, "<text x=\"16\" y=\"%g\" transform=\"rotate(-90 16 %g)\" text-anchor=\"middle\">%s</text>\n",
            p->y0 + p->height / 2, p->y0 + p->height / 2, y_title);
}
