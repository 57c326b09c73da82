/* tum_assoc.h — nearest-timestamp association for TUM RGB-D lists (rgb.txt, depth.txt,
 * groundtruth.txt hold one timestamp per line, in any order).
 *
 * dynem_nearest_times(times, n, queries, nq, out): out[i] = the index in times[0..n) of
 * the time nearest queries[i] (|t − q| in double), ties going to the lowest index; -1
 * when n = 0. O((n + nq) log n) time, n ints + n doubles of scratch. Returns 0, or -1
 * when out of memory. Times must be finite. It gives what a linear scan keeping the
 * first minimum gives whenever the differences are exact, which holds for every pair
 * within a factor 2 of each other (Sterbenz), so for every pair within TUM's 20 ms
 * window at TUM's Unix-epoch times. */
#ifndef DYNEM_TUM_ASSOC_H
#define DYNEM_TUM_ASSOC_H

int dynem_nearest_times(const double* times, int n, const double* queries, int nq, int* out);

#endif
