/*
 * plot_axis.h - data axes and "nice" ticks, shared by every chart.
 *
 * The console's character-cell plots (ui/plot.h) and the report's SVG
 * charts (ui/chart.h) map data to the page through the same axes and label
 * them with the same ticks, so a chart reads the same on screen and paper.
 * A plot_axis maps data values to [0, 1] linearly or by log10 (log axes
 * refuse values <= 0: they map to NaN and are not drawn).  Ticks are "nice"
 * (1, 2, 5 x 10^k steps, Heckbert 1990) on linear axes and decades (with 2
 * and 5 between when few decades show) on log axes.
 *
 * Pure functions, no allocation, no I/O.
 */
#ifndef ML_PLOT_AXIS_H
#define ML_PLOT_AXIS_H

#include <stddef.h>

#define PLOT_MAX_TICKS 16 /* room enough for plot_ticks on any chart */

typedef struct plot_axis {
    double lo, hi; /* data range shown (lo < hi; for log axes lo > 0) */
    int log;       /* 1: log10 mapping */
} plot_axis;

/* --- axes ---------------------------------------------------------------- */

/* Position of v along a in [0, 1] (values outside the range fall outside
 * [0, 1]); NaN if v is not finite, the axis is degenerate, or a log axis gets
 * v <= 0. */
double plot_axis_frac(const plot_axis *a, double v);

/* Inverse of plot_axis_frac: the value at fraction f. */
double plot_axis_value(const plot_axis *a, double f);

/* A "nice" number near x > 0: 1, 2, 5 or 10 times a power of ten.  round=1
 * gives the nearest, round=0 the smallest nice number >= x. */
double plot_nice_num(double x, int round);

/* Up to cap tick values inside [a->lo, a->hi], ascending, aiming at about
 * want ticks (want >= 2).  Linear: multiples of a nice step.  Log: the
 * decades, plus 2x and 5x when fewer than three decades show.  Returns the
 * count (0 for a degenerate axis). */
int plot_ticks(const plot_axis *a, int want, double *out, int cap);

/* A short label for tick value v (at most 7 characters plus NUL in buf of
 * len >= 8): "0", "-2.5", "100", "1.5k", "20m", "1e-05"; step is the tick
 * spacing (for linear axes; pass 0 on log axes), which decides the digits
 * and forces exact zero for values within step/1000 of 0. */
void plot_tick_label(double v, double step, char *buf, size_t len);

/* Set *a to cover the finite values v[0..n) with a margin of 5 %, rounded
 * out to nice numbers; log = 1 keeps only positive values and rounds out to
 * decade fractions.  With no usable value the axis becomes [-1, 1] (linear)
 * or [1, 10] (log); a constant gets a range around it. */
void plot_autoscale(plot_axis *a, const double *v, size_t n, int log);

/* Widen *a to include [lo, hi] (for overlaying several series). */
void plot_axis_include(plot_axis *a, double lo, double hi);

#endif
