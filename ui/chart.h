/*
 * chart.h - an x-y chart as inline SVG: axes with units, ticks, grid,
 * model curves, measured points with error bars, a legend.
 *
 * Every chart of a report (Bode magnitude and phase, K' and K'', the model
 * before and after a diagnosis) is one `chart` drawn by chart_svg(); the
 * axes and ticks are the console's (ui/plot_axis.h), so a chart reads the
 * same on screen and on paper.  Series hold pointers into caller memory;
 * nothing is copied or kept after chart_svg returns.
 *
 * Usage:
 *     chart c;
 *     chart_init(&c, "|K| run 1", "frequency (Hz)", "|K| (N/mm)", 1, 1);
 *     chart_add_line(&c, "model", CHART_MODEL, f, kmod, nf);
 *     chart_add_points(&c, "measured", CHART_DATA, fm, k, klo, khi, nm);
 *     chart_autoscale(&c);
 *     chart_svg(&c, &out);          // appends one <svg> element
 *
 * Units: the caller's (labels carry them); sizes in px.  Points or bounds
 * that the axes cannot show (NaN, <= 0 on a log axis) are left out.
 */
#ifndef ML_CHART_H
#define ML_CHART_H

#include <stddef.h>

#include "ui/plot_axis.h"
#include "ui/svg.h"

#define CHART_MAX_SERIES 8
#define CHART_W 330 /* default size, px: two charts side by side on A4 */
#define CHART_H 230

typedef enum chart_style {
    CHART_DATA,   /* measured: dark dots, error bars */
    CHART_MODEL,  /* the model in force: solid line */
    CHART_BEFORE, /* a diagnosis' model before: dashed grey */
    CHART_AFTER,  /* its model after: solid orange */
    CHART_DATA2,  /* a second measured set: hollow-looking blue dots */
    CHART_STYLE_COUNT
} chart_style;

typedef struct chart_series {
    const char *name; /* legend text (escaped on output) */
    chart_style style;
    int points;              /* 1: markers (+ bars when ylo/yhi); 0: a polyline */
    const double *x, *y;     /* n values each */
    const double *ylo, *yhi; /* error bar bounds or NULL */
    size_t n;
} chart_series;

typedef struct chart {
    const char *title, *xlabel, *ylabel;
    plot_axis x, y;
    int w, h; /* px */
    int ns;
    chart_series s[CHART_MAX_SERIES];
} chart;

/* Empty chart of the default size; xlog / ylog choose log axes. */
void chart_init(chart *c, const char *title, const char *xlabel, const char *ylabel, int xlog, int ylog);
/* Add a polyline / a set of points (ignored past CHART_MAX_SERIES). */
void chart_add_line(chart *c, const char *name, chart_style st, const double *x, const double *y, size_t n);
void chart_add_points(chart *c, const char *name, chart_style st, const double *x, const double *y,
                      const double *ylo, const double *yhi, size_t n);
/* Fit both axes to every series (error bars included), keeping the log
 * choice made at chart_init. */
void chart_autoscale(chart *c);
/* Append the chart as one <svg> element with class "chart". */
void chart_svg(const chart *c, svg_out *o);

#endif
