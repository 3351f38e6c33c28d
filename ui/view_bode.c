/*
 * view_bode.c - measured transfer-function points against the model's curve.
 *
 * Two charts share a log frequency axis: magnitude over phase, or the real
 * part over the imaginary part (K' and K'' for a stiffness test).  Points
 * carry +-1 standard-error bars (se is the standard error of Re and of Im;
 * to first order it is also that of |H|, and se/|H| rad that of the phase).
 * A second data set (a compared session) and a second model (a diagnosis
 * candidate) overlay in their own roles.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ui/plot.h"
#include "ui/tui.h"
#include "ui/views.h"

#define DEG (180.0 / M_PI)

/* Component k (0 top chart, 1 bottom) of h in the mode, and its error. */
static double comp(view_bode_mode m, int k, double complex h)
{
    if (m == VIEW_BODE_REIM)
        return k == 0 ? creal(h) : cimag(h);
    return k == 0 ? cabs(h) : carg(h) * DEG;
}

static double comp_err(view_bode_mode m, int k, const view_point *p)
{
    if (m == VIEW_BODE_MAGPHASE && k == 1) {
        double mag = cabs(p->h);
        return mag > 0 ? p->se / mag * DEG : NAN;
    }
    return p->se;
}

static void chart_axis(plot_axis *ax, view_bode_mode m, int k, const view_bode_data *d)
{
    ax->lo = INFINITY;
    ax->hi = -INFINITY;
    double v[2];
    int any = 0;
    for (size_t i = 0; i < d->nmodel; i++) {
        v[0] = comp(m, k, d->model_h[i]);
        v[1] = d->model2_h ? comp(m, k, d->model2_h[i]) : v[0];
        for (int j = 0; j < 2; j++)
            if (isfinite(v[j])) {
                ax->lo = fmin(ax->lo, v[j]);
                ax->hi = fmax(ax->hi, v[j]);
                any = 1;
            }
    }
    for (int set = 0; set < 2; set++) {
        const view_point *pts = set ? d->pts2 : d->pts;
        size_t n = set ? d->npts2 : d->npts;
        for (size_t i = 0; pts && i < n; i++) {
            double c = comp(m, k, pts[i].h), e = comp_err(m, k, &pts[i]);
            if (!isfinite(c))
                continue;
            if (!isfinite(e) || e > fabs(c) + 1e-300)
                e = 0; /* a bar wider than the value would flatten the chart */
            ax->lo = fmin(ax->lo, c - e);
            ax->hi = fmax(ax->hi, c + e);
            any = 1;
        }
    }
    double range[2] = {ax->lo, ax->hi};
    plot_autoscale(ax, range, any ? 2 : 0, 0);
}

static void freq_axis(plot_axis *ax, const view_bode_data *d)
{
    double range[2] = {INFINITY, -INFINITY};
    for (size_t i = 0; i < d->nmodel; i++) {
        range[0] = fmin(range[0], d->model_f[i]);
        range[1] = fmax(range[1], d->model_f[i]);
    }
    for (size_t i = 0; d->pts && i < d->npts; i++) {
        range[0] = fmin(range[0], d->pts[i].freq_hz);
        range[1] = fmax(range[1], d->pts[i].freq_hz);
    }
    for (size_t i = 0; d->pts2 && i < d->npts2; i++) {
        range[0] = fmin(range[0], d->pts2[i].freq_hz);
        range[1] = fmax(range[1], d->pts2[i].freq_hz);
    }
    plot_autoscale(ax, range, isfinite(range[0]) ? 2 : 0, 1);
}

static void draw_points(plot *p, view_bode_mode m, int k, const view_point *pts, size_t n,
                        char glyph, int role)
{
    for (size_t i = 0; pts && i < n; i++) {
        double c = comp(m, k, pts[i].h), e = comp_err(m, k, &pts[i]);
        if (isfinite(e) && e > 0)
            plot_errbar(p, pts[i].freq_hz, c - e, c + e, role);
    }
    for (size_t i = 0; pts && i < n; i++)
        plot_marker(p, pts[i].freq_hz, comp(m, k, pts[i].h), glyph, role);
}

static void draw_model(plot *p, view_bode_mode m, int k, const double *f,
                       const double complex *h, size_t n, int role)
{
    double y[512], x[512];
    size_t done = 0;
    while (done < n) {
        size_t c = n - done > 512 ? 512 : n - done;
        for (size_t i = 0; i < c; i++) {
            x[i] = f[done + i];
            y[i] = comp(m, k, h[done + i]);
        }
        /* Phase wraps at +-180: do not draw the jump as a vertical line. */
        if (m == VIEW_BODE_MAGPHASE && k == 1)
            for (size_t i = 1; i < c; i++)
                if (fabs(y[i] - y[i - 1]) > 180)
                    y[i - 1] = NAN;
        plot_series(p, x, y, c, role);
        done += c;
    }
}

void view_bode_draw(view_rect r, view_bode_mode mode, const view_bode_data *d)
{
    if (r.w < 20 || r.h < 5)
        return;
    const char *unit = mount_test_unit(d->test);
    char title[160];
    snprintf(title, sizeof title, "Bode %s%s%s", mount_test_name(d->test),
             d->title ? "  " : "", d->title ? d->title : "");
    int col = r.col + tui_put(r.row, r.col, TUI_TITLE, r.w, title);
    const char *bullet = tui_unicode() ? "\xe2\x97\x8f" : "o";
    const char *diamond = tui_unicode() ? "\xe2\x97\x86" : "x";
    col += tui_printf(r.row, col, TUI_DATA, r.col + r.w - col, "  %s %s", bullet,
                      d->label1 ? d->label1 : "measured");
    if (d->pts2)
        col += tui_printf(r.row, col, TUI_DATA2, r.col + r.w - col, "  %s %s", diamond,
                          d->label2 ? d->label2 : "compare");
    col += tui_put(r.row, col, TUI_MODEL, r.col + r.w - col, "  -- model");
    if (d->model2_h)
        tui_put(r.row, col, TUI_WARN, r.col + r.w - col, "  -- candidate");

    int w = r.w > VIEW_MAX_W ? VIEW_MAX_W : r.w;
    int avail = r.h - 1, top_h = (avail - 2) / 2 + ((avail - 2) % 2);
    if (top_h < 2)
        top_h = 2;
    int bot_h = avail - top_h;
    static plot_cell cells[2][VIEW_MAX_W * VIEW_MAX_H];
    plot p[2];
    plot_axis fx;
    freq_axis(&fx, d);
    for (int k = 0; k < 2; k++) {
        int h = k == 0 ? top_h : bot_h;
        if (h > VIEW_MAX_H)
            h = VIEW_MAX_H;
        plot_init(&p[k], cells[k], w, h, !tui_unicode());
        p[k].x = fx;
        chart_axis(&p[k].y, mode, k, d);
    }
    p[0].flags = PLOT_HIDE_X;
    int lw0 = plot_label_width(&p[0], top_h - 1), lw1 = plot_label_width(&p[1], bot_h - 3);
    p[0].label_w = p[1].label_w = lw0 > lw1 ? lw0 : lw1;
    char yl[2][48];
    if (mode == VIEW_BODE_REIM) {
        const char *n0 = d->test == TEST_STIFFNESS || d->test == TEST_TUNING ? "K'" : "Re";
        const char *n1 = d->test == TEST_STIFFNESS || d->test == TEST_TUNING ? "K''" : "Im";
        snprintf(yl[0], sizeof yl[0], "%s %s", n0, unit);
        snprintf(yl[1], sizeof yl[1], "%s %s", n1, unit);
    } else {
        snprintf(yl[0], sizeof yl[0], "|H| %s", unit);
        snprintf(yl[1], sizeof yl[1], "phase deg");
    }
    for (int k = 0; k < 2; k++) {
        plot_frame(&p[k], k == 1 ? "Hz" : NULL, yl[k], TUI_DIM);
        if (d->nmodel > 1)
            draw_model(&p[k], mode, k, d->model_f, d->model_h, d->nmodel, TUI_MODEL);
        if (d->model2_h && d->nmodel > 1)
            draw_model(&p[k], mode, k, d->model_f, d->model2_h, d->nmodel, TUI_WARN);
        draw_points(&p[k], mode, k, d->pts2, d->npts2, PLOT_G_DIAMOND, TUI_DATA2);
        draw_points(&p[k], mode, k, d->pts, d->npts, PLOT_G_BULLET, TUI_DATA);
        if (d->npts == 0 && d->npts2 == 0 && k == 0)
            plot_text(&p[k], p[k].ax + 2, p[k].ay + p[k].ah / 2, "no measured points yet",
                      TUI_DIM);
    }
    tui_blit(r.row + 1, r.col, &p[0]);
    tui_blit(r.row + 1 + top_h, r.col, &p[1]);
}
