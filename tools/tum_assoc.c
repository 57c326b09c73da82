/* tum_assoc.c — sort once, binary-search each query (tum_assoc.h). */
#include "tum_assoc.h"

#include <math.h>
#include <stdlib.h>

typedef struct timed_index {
    double t;
    int index;
} timed_index;

static int by_time_then_index(const void* a, const void* b)
{
    const timed_index *x = a, *y = b;
    if (x->t != y->t) return x->t < y->t ? -1 : 1;
    return (x->index > y->index) - (x->index < y->index);
}

/* First position whose time is >= t. */
static int lower_bound(const timed_index* v, int n, double t)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (v[mid].t < t) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

/* The nearest time lies just below or at/after q; within a run of equal times the
 * sorted order puts the lowest index first, so each side offers one candidate: the
 * first entry of its run. */
static int nearest(const timed_index* v, int n, double q)
{
    int after = lower_bound(v, n, q);
    int before = after > 0 ? lower_bound(v, n, v[after - 1].t) : -1;
    if (after == n) return v[before].index;
    if (before < 0) return v[after].index;
    double da = fabs(v[after].t - q), db = fabs(v[before].t - q);
    if (da != db) return da < db ? v[after].index : v[before].index;
    return v[after].index < v[before].index ? v[after].index : v[before].index;
}

int dynem_nearest_times(const double* times, int n, const double* queries, int nq, int* out)
{
    if (n <= 0) {
        for (int i = 0; i < nq; ++i) out[i] = -1;
        return 0;
    }
    timed_index* v = malloc(sizeof *v * (size_t)n);
    if (!v) return -1;
    for (int i = 0; i < n; ++i) v[i] = (timed_index){times[i], i};
    qsort(v, (size_t)n, sizeof *v, by_time_then_index);
    for (int i = 0; i < nq; ++i) out[i] = nearest(v, n, queries[i]);
    free(v);
    return 0;
}
