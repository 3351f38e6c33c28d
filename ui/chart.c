/*
 * chart.c - x-y charts as SVG (chart.h).  Layout: y tick labels at the
 * left, x tick labels and the x label below, the title above, the legend
 * inside the top of the plot area.  Drawing is clipped to the plot area by
 * an SVG clipPath, so far-off values cost nothing and never spill.
 */
#include "ui/chart.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define MARGIN_L 58
#define MARGIN_R 12
#define MARGIN_T 26
#define MARGIN_B 38

static const struct {
    const char *colour, *dash;
    double width;
} styles[CHART_STYLE_COUNT] = {
    [CHART_DATA] = {"#1a1a1a", NULL, 1.0},    [CHART_MODEL] = {"#1f5fbf", NULL, 1.6},
    [CHART_BEFORE] = {"#8a8a8a", "5 3", 1.4}, [CHART_AFTER] = {"#d9631e", NULL, 1.6},
    [CHART_DATA2] = {"#2a8a3a", NULL, 1.0},
};

void chart_init(chart *c, const char *title, const char *xlabel, const char *ylabel, int xlog, int ylog)
{
    memset(c, 0, sizeof *c);
    c->title = title;
    c->xlabel = xlabel;
    c->ylabel = ylabel;
    c->x = (plot_axis){xlog ? 1 : 0, xlog ? 10 : 1, xlog};
    c->y = (plot_axis){ylog ? 1 : 0, ylog ? 10 : 1, ylog};
    c->w = CHART_W;
    c->h = CHART_H;
}

static chart_series *add(chart *c, const char *name, chart_style st, const double *x, const double *y, size_t n)
{
    if (c->ns >= CHART_MAX_SERIES)
        return NULL;
    chart_series *s = &c->s[c->ns++];
    *s = (chart_series){name, st, 0, x, y, NULL, NULL, n};
    return s;
}

void chart_add_line(chart *c, const char *name, chart_style st, const double *x, const double *y, size_t n)
{
    add(c, name, st, x, y, n);
}

void chart_add_points(chart *c, const char *name, chart_style st, const double *x, const double *y,
                      const double *ylo, const double *yhi, size_t n)
{
    chart_series *s = add(c, name, st, x, y, n);
    if (s) {
        s->points = 1;
        s->ylo = ylo;
        s->yhi = yhi;
    }
}

/* Range of the usable values of v (positive ones on a log axis). */
static void range(const double *v, size_t n, int log, double *lo, double *hi)
{
    for (size_t i = 0; v && i < n; i++) {
        if (!isfinite(v[i]) || (log && v[i] <= 0))
            continue;
        *lo = fmin(*lo, v[i]);
        *hi = fmax(*hi, v[i]);
    }
}

void chart_autoscale(chart *c)
{
    double xl = INFINITY, xh = -INFINITY, yl = INFINITY, yh = -INFINITY;
    for (int i = 0; i < c->ns; i++) {
        const chart_series *s = &c->s[i];
        range(s->x, s->n, c->x.log, &xl, &xh);
        range(s->y, s->n, c->y.log, &yl, &yh);
        range(s->ylo, s->n, c->y.log, &yl, &yh);
        range(s->yhi, s->n, c->y.log, &yl, &yh);
    }
    double xs[2] = {xl, xh}, ys[2] = {yl, yh};
    plot_autoscale(&c->x, xs, xl <= xh ? 2 : 0, c->x.log);
    plot_autoscale(&c->y, ys, yl <= yh ? 2 : 0, c->y.log);
}

typedef struct area {
    double x, y, w, h;
} area;

static double px(const chart *c, const area *a, double v) { return a->x + plot_axis_frac(&c->x, v) * a->w; }

static double py(const chart *c, const area *a, double v) { return a->y + (1 - plot_axis_frac(&c->y, v)) * a->h; }

static void axes(const chart *c, const area *a, svg_out *o)
{
    double t[PLOT_MAX_TICKS];
    char lab[16];
    int n = plot_ticks(&c->x, 6, t, PLOT_MAX_TICKS);
    double step = !c->x.log && n > 1 ? t[1] - t[0] : 0;
    for (int i = 0; i < n; i++) {
        double x = px(c, a, t[i]);
        svg_line(o, x, a->y, x, a->y + a->h, "#e2e2e2", 0.8, NULL);
        svg_line(o, x, a->y + a->h, x, a->y + a->h + 4, "#444", 1, NULL);
        plot_tick_label(t[i], step, lab, sizeof lab);
        svg_text(o, x, a->y + a->h + 15, SVG_MIDDLE, 10, "#333", lab);
    }
    n = plot_ticks(&c->y, 5, t, PLOT_MAX_TICKS);
    step = !c->y.log && n > 1 ? t[1] - t[0] : 0;
    for (int i = 0; i < n; i++) {
        double y = py(c, a, t[i]);
        svg_line(o, a->x, y, a->x + a->w, y, "#e2e2e2", 0.8, NULL);
        svg_line(o, a->x - 4, y, a->x, y, "#444", 1, NULL);
        plot_tick_label(t[i], step, lab, sizeof lab);
        svg_text(o, a->x - 6, y + 3.5, SVG_END, 10, "#333", lab);
    }
    svg_rect(o, a->x, a->y, a->w, a->h, "none", "#444");
    svg_text(o, a->x + a->w / 2, a->y + a->h + 31, SVG_MIDDLE, 11, "#222", c->xlabel);
    svg_printf(o,
               "<text transform=\"translate(13 %.2f) rotate(-90)\" text-anchor=\"middle\" font-size=\"11\" "
               "fill=\"#222\">",
               a->y + a->h / 2);
    svg_text_escaped(o, c->ylabel);
    svg_printf(o, "</text>\n");
    svg_text(o, a->x, 15, SVG_START, 12, "#000", c->title);
}

static void polyline(const chart *c, const area *a, const chart_series *s, svg_out *o)
{
    int open = 0;
    for (size_t i = 0; i <= s->n; i++) {
        double x = i < s->n ? px(c, a, s->x[i]) : NAN, y = i < s->n ? py(c, a, s->y[i]) : NAN;
        if (!isfinite(x) || !isfinite(y)) {
            if (open)
                svg_printf(o, "\" fill=\"none\" stroke=\"%s\" stroke-width=\"%.2g\"%s%s%s/>\n",
                           styles[s->style].colour, styles[s->style].width,
                           styles[s->style].dash ? " stroke-dasharray=\"" : "",
                           styles[s->style].dash ? styles[s->style].dash : "", styles[s->style].dash ? "\"" : "");
            open = 0;
            continue;
        }
        svg_printf(o, "%s%.2f,%.2f", open ? " " : "<polyline class=\"curve\" points=\"", x, y);
        open = 1;
    }
}

static void points(const chart *c, const area *a, const chart_series *s, svg_out *o)
{
    const char *col = styles[s->style].colour;
    for (size_t i = 0; i < s->n; i++) {
        double x = px(c, a, s->x[i]), y = py(c, a, s->y[i]);
        if (!isfinite(x) || !isfinite(y))
            continue;
        if (s->ylo && s->yhi) {
            double y0 = py(c, a, s->ylo[i]), y1 = py(c, a, s->yhi[i]);
            if (!isfinite(y0)) /* below a log axis: the bar runs off the bottom */
                y0 = a->y + a->h + 10;
            if (isfinite(y1)) {
                svg_line(o, x, y0, x, y1, col, 1, NULL);
                svg_line(o, x - 2.5, y0, x + 2.5, y0, col, 1, NULL);
                svg_line(o, x - 2.5, y1, x + 2.5, y1, col, 1, NULL);
            }
        }
        svg_circle(o, x, y, 2.4, col);
    }
}

static void legend(const chart *c, const area *a, svg_out *o)
{
    double x = a->x + 8, y = a->y + 12;
    for (int i = 0; i < c->ns; i++) {
        const chart_series *s = &c->s[i];
        if (!s->name)
            continue;
        const char *col = styles[s->style].colour;
        if (s->points)
            svg_circle(o, x + 7, y - 3.5, 2.4, col);
        else
            svg_line(o, x, y - 3.5, x + 14, y - 3.5, col, styles[s->style].width, styles[s->style].dash);
        svg_text(o, x + 18, y, SVG_START, 9.5, "#222", s->name);
        y += 12;
    }
}

void chart_svg(const chart *c, svg_out *o)
{
    area a = {MARGIN_L, MARGIN_T, c->w - MARGIN_L - MARGIN_R, c->h - MARGIN_T - MARGIN_B};
    char clip[32];
    svg_new_id(o, "clip", clip, sizeof clip);
    svg_printf(o,
               "<svg class=\"chart\" viewBox=\"0 0 %d %d\" width=\"%d\" height=\"%d\" role=\"img\" "
               "font-family=\"sans-serif\"><title>",
               c->w, c->h, c->w, c->h);
    svg_text_escaped(o, c->title);
    svg_printf(o,
               "</title>\n<defs><clipPath id=\"%s\"><rect x=\"%.2f\" y=\"%.2f\" width=\"%.2f\" height=\"%.2f\"/>"
               "</clipPath></defs>\n",
               clip, a.x, a.y, a.w, a.h);
    svg_rect(o, 0, 0, c->w, c->h, "#ffffff", "none");
    axes(c, &a, o);
    svg_printf(o, "<g clip-path=\"url(#%s)\">\n", clip);
    for (int i = 0; i < c->ns; i++)
        if (!c->s[i].points)
            polyline(c, &a, &c->s[i], o);
    for (int i = 0; i < c->ns; i++)
        if (c->s[i].points)
            points(c, &a, &c->s[i], o);
    svg_printf(o, "</g>\n");
    legend(c, &a, o);
    svg_printf(o, "</svg>\n");
}
