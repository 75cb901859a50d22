/*
 * Timing driver for benchmarks/codegen.py: calls one control function over a table of
 * precomputed points, many times, and prints the median ns per call over repeats.
 *
 * The benchmark script writes two files next to this one for each build:
 *   bench_adapter.h: includes the law's header and defines BENCH_NIN (doubles per point) and
 *                    BENCH_CALL(p, sink): evaluate the law at point p (const double *) and add
 *                    its u to the double lvalue sink;
 *   bench_points.c:  const double bench_points[] and const int bench_npoints.
 * The law lives in its own translation unit (no LTO), so neither the generated nor the
 * hand-written code can be inlined into the loop.
 *
 * usage: bench_driver time ITER REPEATS   -> prints "ns_per_call <median>"
 *        bench_driver count ITER          -> runs ITER calls once (for callgrind)
 *        bench_driver baseline ITER       -> the same loop without the call (callgrind baseline)
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_adapter.h"

extern const double bench_points[];
extern const int bench_npoints;

volatile double bench_sink;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static void run_calls(long iter)
{
    double sink = 0.0;
    long i;
    int k = 0;
    for (i = 0; i < iter; ++i) {
        const double *p = bench_points + (size_t)k * BENCH_NIN;
        BENCH_CALL(p, sink);
        if (++k == bench_npoints) k = 0;
    }
    bench_sink = sink;
}

static void run_baseline(long iter)
{
    double sink = 0.0;
    long i;
    int k = 0;
    for (i = 0; i < iter; ++i) {
        const double *p = bench_points + (size_t)k * BENCH_NIN;
        sink += p[0];
        if (++k == bench_npoints) k = 0;
    }
    bench_sink = sink;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    long iter;
    if (argc < 3) {
        fprintf(stderr, "usage: %s time|count|baseline ITER [REPEATS]\n", argv[0]);
        return 2;
    }
    iter = atol(argv[2]);
    if (strcmp(argv[1], "time") == 0) {
        int r, repeats = argc > 3 ? atoi(argv[3]) : 15;
        double *ns = malloc(sizeof(double) * (size_t)repeats);
        if (ns == NULL) return 1;
        run_calls(iter / 10 + 1);                      /* warm caches and the clock */
        for (r = 0; r < repeats; ++r) {
            double t0 = now_ns();
            run_calls(iter);
            ns[r] = (now_ns() - t0) / (double)iter;
        }
        qsort(ns, (size_t)repeats, sizeof(double), cmp_double);
        printf("ns_per_call %.4f\n", ns[repeats / 2]);
        free(ns);
    } else if (strcmp(argv[1], "count") == 0) {
        run_calls(iter);
    } else if (strcmp(argv[1], "baseline") == 0) {
        run_baseline(iter);
    } else {
        return 2;
    }
    return 0;
}
