/*
 * report_ms.h - the `report_ms` figure of issue 16: how long `mountlab
 * report` takes to write the HTML report of the 144-step session with its
 * diagnosis (target: under 1 s).
 *
 * A bench_desc run function (bench/bench.h).  To list it, one row in
 * bench_table[] (bench/figures.c):
 *
 *     {{{"report_ms", "ms", 0, "HTML report, 144-step session with its diagnosis"}}, 1, bench_report},
 */
#ifndef ML_BENCH_REPORT_MS_H
#define ML_BENCH_REPORT_MS_H

#include "bench/bench.h"

/* Build, once, in c->dir a store holding the synthetic 144-step session
 * (synth_session, default plan, eddy_lag hidden, seed 11) with its diagnosis
 * stored (not timed); then time report_render() of it into memory.
 * out[0]: milliseconds of one rendering. */
ml_status bench_report(bench_ctx *c, double *out, ml_err *e);

#endif
