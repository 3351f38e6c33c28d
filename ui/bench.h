/*
 * bench.h - mountlab's performance figures, measured beside a peer.
 *
 * One table, bench_table[], names every figure `mountlab bench` reports
 * (the keys of `--json` are a contract: issue 9 and docs/performance.md),
 * its unit, whether higher is better, and the function that measures one
 * repetition.  The runner repeats each several times and reports the median
 * with min and max.  Inputs shared with the scipy peer (bench/peer.py) are
 * written to a folder first, so both sides do equal work on identical data,
 * and each side's outputs are compared (bench_check).
 */
#ifndef ML_BENCH_H
#define ML_BENCH_H

#include "core/ml_err.h"

typedef struct bench_ctx {
    int quick;            /* tiny sizes: the whole run under ~20 s */
    const char *dir;      /* folder with the shared inputs (bench_write_inputs) */
    const char *exe;      /* this binary, for figures that run a child process */
    double latency_ms[2]; /* side results carried from one figure to the next */
    double check[16];     /* outputs for the equal-work checks (bench_check_tol) */
} bench_ctx;

typedef struct bench_desc {
    const char *key;      /* "frf_ns_per_point" */
    const char *unit;     /* "ns/point" */
    int higher_better;    /* 1: a larger figure is better (rates); 0: times */
    const char *what;     /* one line */
    /* One repetition: the figure, or NAN with *e set when it cannot run. */
    double (*run)(bench_ctx *c, ml_err *e);
} bench_desc;

/* Relative tolerance of each equal-work check: the peer's algorithm differs
 * (RK45 against RK4, lstsq against QR), so each gets what its method allows. */
extern const double bench_check_tol[16];

extern const bench_desc bench_table[];
extern const int bench_count;

/* Write the shared inputs (frequency grid, signals, sweeps) into c->dir. */
ml_status bench_write_inputs(bench_ctx *c, ml_err *e);

#endif
