/* bench_results.h — what the entries that write bench/results/ files share (sh.sweep,
 * pipeline.sh_update): the directory, the machine's load for the table's header, and the
 * log-log SVG speed-against-error plots (one frame, the points placed by one mapping);
 * and the pipeline entries' lighting error figure. */
#ifndef DYNEM_BENCH_RESULTS_H
#define DYNEM_BENCH_RESULTS_H

#include <stddef.h>
#include <stdio.h>

/* The irradiance error figure of the pipeline entries (pipeline.sh_update, pipeline.frame,
 * replay.synthetic): 2000 unit normals of a Fibonacci sphere (n: 3 × 2000 floats), and
 * the relative RMS of irradiance E against Eref over them, all three channels
 * (3 × 2000 values each; 0 when Eref is all zero). */
enum { DYNEM_BENCH_NORMALS = 2000 };
void dynem_bench_fibonacci_normals(float* n);
double dynem_bench_irradiance_rel_rms(const float* E, const float* Eref);

/* bench/results of the source tree (DYNEM_SOURCE_DIR), else relative to the working directory. */
const char* dynem_bench_results_dir(void);
/* /proc/loadavg's first line ("?" when unreadable). */
void dynem_bench_load_average(char* out, size_t n);

typedef struct dynem_bench_plot {
    double x0, y0, width, height;  /* the plot area in SVG pixels */
    double lx0, lx1, ly0, ly1;     /* log10 ranges: ms across, relative error up */
} dynem_bench_plot;

/* SVG x of v ms and y of error e (clamped at 1e-9 before the log). */
double dynem_bench_plot_x(const dynem_bench_plot* p, double ms);
double dynem_bench_plot_y(const dynem_bench_plot* p, double error);
/* The SVG header (760×460, white), the title, the frame and a grid line per decade,
 * labelled "N ms" across and "N%" up, and the two axis titles. Close with
 * "</svg>\n" after the points. */
void dynem_bench_plot_begin(FILE* f, const dynem_bench_plot* p, const char* title, const char* x_title,
                            const char* y_title);

#endif
