/*
 * plot_axis.c - axes and ticks shared by every chart: the console's
 * character-cell plots (plot.c) and the report's SVG charts (chart.c).
 * See plot_axis.h.
 */
#include "ui/plot_axis.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* --- axes ---------------------------------------------------------------- */

double plot_axis_frac(const plot_axis *a, double v)
{
    if (!isfinite(v) || !isfinite(a->lo) || !isfinite(a->hi) || !(a->hi > a->lo))
        return NAN;
    if (a->log) {
        if (v <= 0 || a->lo <= 0)
            return NAN;
        return (log10(v) - log10(a->lo)) / (log10(a->hi) - log10(a->lo));
    }
    return (v - a->lo) / (a->hi - a->lo);
}

double plot_axis_value(const plot_axis *a, double f)
{
    if (a->log && a->lo > 0 && a->hi > 0)
        return pow(10, log10(a->lo) + f * (log10(a->hi) - log10(a->lo)));
    return a->lo + f * (a->hi - a->lo);
}

double plot_nice_num(double x, int round)
{
    if (!(x > 0) || !isfinite(x))
        return 1;
    double ex = floor(log10(x));
    double f = x / pow(10, ex), nf;
    if (round)
        nf = f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10;
    else
        nf = f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10;
    return nf * pow(10, ex);
}

static int ticks_linear(double lo, double hi, int want, double *out, int cap)
{
    double step = plot_nice_num((hi - lo) / (want > 1 ? want - 1 : 1), 1);
    int n = 0;
    for (double k = ceil(lo / step - 1e-9); n < cap; k++) {
        double v = k * step;
        if (v > hi + step * 1e-9)
            break;
        out[n++] = fabs(v) < step * 1e-9 ? 0.0 : v;
    }
    return n;
}

int plot_ticks(const plot_axis *a, int want, double *out, int cap)
{
    if (!(a->hi > a->lo) || !isfinite(a->lo) || !isfinite(a->hi) || cap <= 0)
        return 0;
    if (want < 2)
        want = 2;
    if (!a->log)
        return ticks_linear(a->lo, a->hi, want, out, cap);
    if (a->lo <= 0)
        return 0;
    double l0 = log10(a->lo), l1 = log10(a->hi);
    static const double all[] = {1, 2, 5}, one[] = {1};
    const double *m = (l1 - l0 < 3) ? all : one;
    int nm = (l1 - l0 < 3) ? 3 : 1;
    /* Thin the decades when they outnumber what fits. */
    int every = 1;
    while ((l1 - l0) / every + 1 > want + 1 && every < 100)
        every++;
    int n = 0;
    for (int d = (int)floor(l0); d <= (int)ceil(l1) && n < cap; d++) {
        if (nm == 1 && d % every != 0)
            continue;
        for (int k = 0; k < nm && n < cap; k++) {
            double v = m[k] * pow(10, d);
            if (v >= a->lo * (1 - 1e-9) && v <= a->hi * (1 + 1e-9))
                out[n++] = v;
        }
    }
    if (n < 2) /* less than a decade and no 1-2-5 inside: linear steps */
        return ticks_linear(a->lo, a->hi, want, out, cap);
    return n;
}

void plot_tick_label(double v, double step, char *buf, size_t len)
{
    if (len == 0)
        return;
    if (!isfinite(v)) {
        snprintf(buf, len, "?");
        return;
    }
    if (v == 0 || (step > 0 && fabs(v) < step * 1e-3)) {
        snprintf(buf, len, "0");
        return;
    }
    static const struct {
        double scale;
        const char *sfx;
    } si[] = {{1e9, "G"}, {1e6, "M"}, {1e3, "k"}, {1, ""}, {1e-3, "m"}, {1e-6, "u"}, {1e-9, "n"}};
    double av = fabs(v), ref = step > 0 ? fmax(av, step) : av;
    size_t k = 3;
    if (ref >= 1e4)
        for (k = 0; k < 3 && ref < si[k].scale; k++) {
        }
    else if (ref < 1e-2)
        for (k = 4; k < 6 && ref < si[k].scale; k++) {
        }
    double sv = v / si[k].scale;
    int dec;
    if (step > 0) {
        double ss = step / si[k].scale;
        dec = (int)ceil(-log10(ss) - 1e-9);
        if (dec < 0)
            dec = 0;
        if (dec > 4)
            dec = 4;
    } else {
        dec = fabs(sv) >= 10 || sv == floor(sv) ? 0 : 1;
    }
    char tmp[32];
    snprintf(tmp, sizeof tmp, "%.*f%s", dec, sv, si[k].sfx);
    if (strlen(tmp) > 7)
        snprintf(tmp, sizeof tmp, "%.0e", v);
    snprintf(buf, len, "%s", tmp);
}

void plot_axis_include(plot_axis *a, double lo, double hi)
{
    if (isfinite(lo) && lo < a->lo && (!a->log || lo > 0))
        a->lo = lo;
    if (isfinite(hi) && hi > a->hi)
        a->hi = hi;
}

void plot_autoscale(plot_axis *a, const double *v, size_t n, int log)
{
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(v[i]) || (log && v[i] <= 0))
            continue;
        if (v[i] < lo)
            lo = v[i];
        if (v[i] > hi)
            hi = v[i];
    }
    a->log = log;
    if (!(lo <= hi)) {
        a->lo = log ? 1 : -1;
        a->hi = log ? 10 : 1;
        return;
    }
    if (log) {
        if (hi / lo < 1.01) {
            lo /= 2;
            hi *= 2;
        }
        /* Round out to 1, 2, 5 x 10^k. */
        double dl = pow(10, floor(log10(lo))), dh = pow(10, floor(log10(hi)));
        double ml = lo / dl, mh = hi / dh;
        a->lo = (ml >= 5 ? 5 : ml >= 2 ? 2 : 1) * dl;
        a->hi = (mh <= 1 + 1e-9 ? 1 : mh <= 2 ? 2 : mh <= 5 ? 5 : 10) * dh;
        return;
    }
    if (hi - lo <= 1e-12 * fmax(fabs(lo), fabs(hi))) {
        double d = lo == 0 ? 1 : fabs(lo) * 0.1;
        lo -= d;
        hi += d;
    }
    double m = (hi - lo) * 0.05;
    lo -= m;
    hi += m;
    double step = plot_nice_num((hi - lo) / 4, 1);
    a->lo = floor(lo / step) * step;
    a->hi = ceil(hi / step) * step;
}
