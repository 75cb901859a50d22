/*
 * The C bound of the sampled-data loop, for benchmarks/sampled.py: per sample, every agent's
 * generated step() and the plants' RK4 substeps with u held, nothing else (no summary, no
 * record, no failure handling, no Python). The loop the simulator runs is timed against it.
 *
 * benchmarks/sampled.py writes bench_sampled_adapter.h beside this file for each build:
 *   BENCH_SIZE, BENCH_NX, BENCH_NA      the stacked state, the plants' states, the agents;
 *   bench_x0[BENCH_SIZE]                the case's initial state;
 *   bench_law(t, Ts, snap, s, u)        every agent's step() on snap: writes the law's new
 *                                       states into s and u[BENCH_NA]; returns 0 when all are OK;
 *   bench_plant(z, h)                   one RK4 substep, z = [x; t; u] (CasADi's generated C).
 *
 * usage: bench_sampled_driver SAMPLES TS SUBSTEPS REPEATS  -> prints "us_per_sample <median>"
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_sampled_adapter.h"

volatile double bench_sink;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* K samples from x0; returns the samples run (fewer when a step fails). */
static long run(long K, double Ts, long m)
{
    double s[BENCH_SIZE], snap[BENCH_SIZE], u[BENCH_NA], z[BENCH_NX + 1 + BENCH_NA];
    const double h = Ts / (double)m;
    long k, j;
    int q;
    memcpy(s, bench_x0, sizeof s);
    for (k = 0; k < K; ++k) {
        const double t = (double)k * Ts;
        memcpy(snap, s, sizeof s);
        if (bench_law(t, Ts, snap, s, u) != 0) {
            break;
        }
        bench_gather(snap, u, t, z);
        for (j = 0; j < m; ++j) {
            bench_plant(z, h);
        }
        bench_scatter(z, s);
    }
    for (q = 0; q < BENCH_SIZE; ++q) {
        bench_sink += s[q];
    }
    return k;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    long K, m, done = 0;
    double Ts, *us;
    int r, repeats;
    if (argc < 5) {
        fprintf(stderr, "usage: %s SAMPLES TS SUBSTEPS REPEATS\n", argv[0]);
        return 2;
    }
    K = atol(argv[1]);
    Ts = atof(argv[2]);
    m = atol(argv[3]);
    repeats = atoi(argv[4]);
    if (K < 1 || !(Ts > 0) || m < 1 || repeats < 1) {
        return 2;
    }
    us = malloc(sizeof(double) * (size_t)repeats);
    if (us == NULL) {
        return 1;
    }
    for (r = 0; r < repeats; ++r) {
        double t0 = now_s();
        done = run(K, Ts, m);
        us[r] = (now_s() - t0) * 1e6 / (double)(done > 0 ? done : 1);
    }
    qsort(us, (size_t)repeats, sizeof(double), cmp_double);
    printf("us_per_sample %.4f samples %ld\n", us[repeats / 2], done);
    free(us);
    return 0;
}
