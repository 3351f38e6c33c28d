/*
 * bench.h - mountlab's performance figures, measured beside a peer.
 *
 * The benchmark program (build/mountlab-bench, built from bench/; `mountlab
 * bench` runs it) is not part of the library: libmountlab.a holds no
 * benchmark code (tests/e2e_bench.sh checks with nm).  What it needs from
 * inside the drivers and the store is in bench/hooks.h.
 *
 * One table, bench_table[], lists the measurements.  Each measurement
 * produces one or two figures (the keys of `--json` are a contract: issue 9
 * and docs/performance.md), each with its unit and whether higher is better.
 * A measurement is self-contained: it takes nothing from another row, so the
 * rows can run in any order, alone (--only) or all; one repetition of a
 * measurement gives all of its figures at once (the store's rate and its
 * latency come from one recording, the console's CPU and its latency from one
 * run).  The runner repeats each several times and reports the median with
 * min and max.  Inputs shared with the scipy peer (bench/peer.py) are written
 * to a folder first, so both sides do equal work on identical data, and each
 * side's outputs are compared (bench_check_tol).
 */
#ifndef ML_BENCH_H
#define ML_BENCH_H

#include "core/ml_err.h"

#define BENCH_NCHECK 16
#define BENCH_MAX_FIGS 2

typedef struct bench_ctx {
    int quick;                  /* tiny sizes: the whole run under ~20 s */
    const char *dir;            /* folder with the shared inputs (bench_write_inputs) */
    const char *mountlab;       /* the mountlab program, for figures that run the console */
    double check[BENCH_NCHECK]; /* outputs for the equal-work checks (each written by one row) */
} bench_ctx;

typedef struct bench_fig {
    const char *key;   /* "frf_ns_per_point" */
    const char *unit;  /* "ns/point" */
    int higher_better; /* 1: a larger figure is better (rates); 0: times */
    const char *what;  /* one line */
} bench_fig;

typedef struct bench_desc {
    bench_fig fig[BENCH_MAX_FIGS];
    int nfig;
    /* One repetition: fills out[0..nfig); ML_OK, or a status with *e set
     * when it cannot run. */
    ml_status (*run)(bench_ctx *c, double *out, ml_err *e);
} bench_desc;

/* Relative tolerance of each equal-work check: the peer's algorithm differs
 * (RK45 against RK4, lstsq against QR), so each gets what its method allows. */
extern const double bench_check_tol[BENCH_NCHECK];

extern const bench_desc bench_table[];
extern const int bench_count;

/* Write the shared inputs (frequency grid, signals, sweeps) into c->dir. */
ml_status bench_write_inputs(bench_ctx *c, ml_err *e);

#endif
