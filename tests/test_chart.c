/*
 * test_chart.c - SVG charts: where points land, what is left out.
 *
 * Guards: a log frequency axis puts the geometric mean of its ends in the
 * middle of the plot frame and a linear one its mean; points the axes
 * cannot show (NaN, <= 0 on a log axis) are not drawn and a NaN breaks the
 * model curve into two polylines; error bars span their bounds; the axes
 * come from ui/plot_axis (the console's ticks) with the labels escaped; the
 * autoscaled range covers the error bars.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "ui/chart.h"

/* The plot frame: the rect drawn with the axis colour. */
static void frame(const char *svg, double *x, double *y, double *w, double *h)
{
    const char *p = strstr(svg, "fill=\"none\" stroke=\"#444\"");
    assert_non_null(p);
    while (p > svg && strncmp(p, "<rect", 5) != 0)
        p--;
    assert_int_equal(sscanf(p, "<rect x=\"%lf\" y=\"%lf\" width=\"%lf\" height=\"%lf\"", x, y, w, h), 4);
}

static int count(const char *s, const char *what)
{
    int n = 0;
    for (const char *p = strstr(s, what); p; p = strstr(p + 1, what))
        n++;
    return n;
}

static void test_point_positions(void **state)
{
    (void)state;
    double x[4] = {10, NAN, 0.0, 20}, y[4] = {5, 5, 5, NAN};
    chart c;
    chart_init(&c, "t <1>", "frequency (Hz)", "|K| (N/mm)", 1, 0);
    c.x = (plot_axis){1, 100, 1};
    c.y = (plot_axis){0, 10, 0};
    chart_add_points(&c, "measured", CHART_DATA, x, y, NULL, NULL, 4);
    svg_out o;
    svg_init(&o);
    chart_svg(&c, &o);
    double fx, fy, fw, fh;
    frame(o.buf, &fx, &fy, &fw, &fh);
    /* one data circle (x = 10) plus the legend's */
    assert_int_equal(count(o.buf, "<circle"), 2);
    char want[64];
    snprintf(want, sizeof want, "<circle cx=\"%.2f\" cy=\"%.2f\"", fx + fw / 2, fy + fh / 2);
    assert_non_null(strstr(o.buf, want));
    assert_non_null(strstr(o.buf, "<title>t &lt;1&gt;</title>"));
    assert_non_null(strstr(o.buf, ">100</text>")); /* a decade tick label from plot_tick_label */
    svg_free(&o);
}

static void test_curve_breaks_and_bars(void **state)
{
    (void)state;
    double x[5] = {1, 2, 3, 4, 5}, y[5] = {1, 2, NAN, 4, 5};
    double px[1] = {3}, py[1] = {3}, lo[1] = {2}, hi[1] = {4};
    chart c;
    chart_init(&c, "c", "x", "y", 0, 0);
    chart_add_line(&c, "model", CHART_MODEL, x, y, 5);
    chart_add_points(&c, "data", CHART_DATA, px, py, lo, hi, 1);
    chart_autoscale(&c);
    assert_true(c.y.lo <= 1 && c.y.hi >= 5);
    assert_true(c.x.lo <= 1 && c.x.hi >= 5);
    svg_out o;
    svg_init(&o);
    chart_svg(&c, &o);
    assert_int_equal(count(o.buf, "<polyline"), 2);
    double fx, fy, fw, fh;
    frame(o.buf, &fx, &fy, &fw, &fh);
    /* the bar's vertical line runs from y(2) to y(4) at x(3) */
    double xb = fx + (3 - c.x.lo) / (c.x.hi - c.x.lo) * fw;
    double y2 = fy + (1 - (2 - c.y.lo) / (c.y.hi - c.y.lo)) * fh,
           y4 = fy + (1 - (4 - c.y.lo) / (c.y.hi - c.y.lo)) * fh;
    char want[128];
    snprintf(want, sizeof want, "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\"", xb, y2, xb, y4);
    assert_non_null(strstr(o.buf, want));
    svg_free(&o);
}

static void test_log_autoscale_ignores_nonpositive(void **state)
{
    (void)state;
    double x[3] = {5, 10, 80}, y[3] = {200, -1, 350}, lo[3] = {-5, -2, 300}, hi[3] = {210, 0, 400};
    chart c;
    chart_init(&c, "c", "x", "y", 1, 1);
    chart_add_points(&c, "d", CHART_DATA, x, y, lo, hi, 3);
    chart_autoscale(&c);
    assert_true(c.y.log && c.y.lo > 0 && c.y.lo <= 200 && c.y.hi >= 400);
    assert_true(c.x.lo <= 5 && c.x.hi >= 80);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_point_positions),
        cmocka_unit_test(test_curve_breaks_and_bars),
        cmocka_unit_test(test_log_autoscale_ignores_nonpositive),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
