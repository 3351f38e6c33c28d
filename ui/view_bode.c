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

/* Component k (0 top chart, 1 bottom) of h in the mode; the phase on the
 * branch nearest ref (plot_phase_deg: the one unwrapping rule). */
static double comp(view_bode_mode m, int k, double complex h, double ref)
{
    if (m == VIEW_BODE_REIM)
        return k == 0 ? creal(h) : cimag(h);
    return k == 0 ? cabs(h) : plot_phase_deg(h, ref);
}

static double comp_err(view_bode_mode m, int k, const view_point *p)
{
    if (m == VIEW_BODE_MAGPHASE && k == 1) {
        double mag = cabs(p->h);
        return mag > 0 ? p->se / mag * DEG : NAN;
    }
    return p->se;
}

#define BODE_MAX_MODEL 1024
#define BODE_MAX_PTS 2048

/* What one chart draws, every value already in the chart's unit. */
typedef struct chart_vals {
    size_t nmodel;
    double ym[3][BODE_MAX_MODEL]; /* model, model2, model3 */
    int has[3];
    size_t np[2];
    double yp[2][BODE_MAX_PTS], ep[2][BODE_MAX_PTS];
} chart_vals;

/* The first model's (unwrapped) phase at f: the reference for points. */
static double model_ref(const view_bode_data *d, const double *ym, double f)
{
    if (d->nmodel < 1 || !(f > 0))
        return 0;
    size_t best = 0;
    for (size_t i = 1; i < d->nmodel; i++)
        if (fabs(log(d->model_f[i] / f)) < fabs(log(d->model_f[best] / f)))
            best = i;
    return isfinite(ym[best]) ? ym[best] : 0;
}

static void chart_values(chart_vals *v, view_bode_mode m, int k, const view_bode_data *d)
{
    v->nmodel = d->nmodel < BODE_MAX_MODEL ? d->nmodel : BODE_MAX_MODEL;
    const double complex *mh[3] = {d->model_h, d->model2_h, d->model3_h};
    for (int j = 0; j < 3; j++) {
        v->has[j] = mh[j] != NULL && v->nmodel > 0;
        for (size_t i = 0; v->has[j] && i < v->nmodel; i++) {
            /* each curve follows itself; the others start on the first's branch */
            double ref = i ? v->ym[j][i - 1] : (j ? v->ym[0][0] : 0);
            v->ym[j][i] = comp(m, k, mh[j][i], isfinite(ref) ? ref : 0);
        }
    }
    for (int set = 0; set < 2; set++) {
        const view_point *pts = set ? d->pts2 : d->pts;
        size_t n = set ? d->npts2 : d->npts;
        v->np[set] = pts ? (n < BODE_MAX_PTS ? n : BODE_MAX_PTS) : 0;
        for (size_t i = 0; i < v->np[set]; i++) {
            double ref = v->has[0] ? model_ref(d, v->ym[0], pts[i].freq_hz) : 0;
            v->yp[set][i] = comp(m, k, pts[i].h, ref);
            v->ep[set][i] = comp_err(m, k, &pts[i]);
        }
    }
}

static void chart_axis(plot_axis *ax, const chart_vals *v)
{
    ax->lo = INFINITY;
    ax->hi = -INFINITY;
    int any = 0;
    for (int j = 0; j < 3; j++)
        for (size_t i = 0; v->has[j] && i < v->nmodel; i++)
            if (isfinite(v->ym[j][i])) {
                ax->lo = fmin(ax->lo, v->ym[j][i]);
                ax->hi = fmax(ax->hi, v->ym[j][i]);
                any = 1;
            }
    for (int set = 0; set < 2; set++)
        for (size_t i = 0; i < v->np[set]; i++) {
            double c = v->yp[set][i], e = v->ep[set][i];
            if (!isfinite(c))
                continue;
            if (!isfinite(e) || e > fabs(c) + 1e-300)
                e = 0; /* a bar wider than the value would flatten the chart */
            ax->lo = fmin(ax->lo, c - e);
            ax->hi = fmax(ax->hi, c + e);
            any = 1;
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

static void draw_points(plot *p, const view_point *pts, size_t n, const double *y, const double *e, char glyph,
                        int role)
{
    for (size_t i = 0; pts && i < n; i++)
        if (isfinite(e[i]) && e[i] > 0)
            plot_errbar(p, pts[i].freq_hz, y[i] - e[i], y[i] + e[i], role);
    for (size_t i = 0; pts && i < n; i++)
        plot_marker(p, pts[i].freq_hz, y[i], glyph, role);
}

/* A curve: a braille line (glyph 0), or glyph marks every few cells, so
 * curves differ without colour (--mono). */
static void draw_model(plot *p, const double *f, const double *y, size_t n, char glyph, int role)
{
    if (glyph) {
        int last = -1000;
        for (size_t i = 0; i < n; i++) {
            int col = (int)(plot_dot_x(p, f[i]) / 2);
            if (col - last >= 3 && isfinite(y[i])) {
                plot_marker(p, f[i], y[i], glyph, role);
                last = col;
            }
        }
        return;
    }
    double yy[BODE_MAX_MODEL];
    size_t m = n < BODE_MAX_MODEL ? n : BODE_MAX_MODEL;
    memcpy(yy, y, m * sizeof *yy);
    plot_series(p, f, yy, m, role);
}

/* Indices of d->pts in frequency order (n <= BODE_MAX_PTS). */
static size_t sorted_points(const view_bode_data *d, size_t *ord)
{
    size_t n = d->pts ? (d->npts < BODE_MAX_PTS ? d->npts : BODE_MAX_PTS) : 0;
    for (size_t i = 0; i < n; i++) {
        size_t j = i;
        while (j > 0 && d->pts[ord[j - 1]].freq_hz > d->pts[i].freq_hz) {
            ord[j] = ord[j - 1];
            j--;
        }
        ord[j] = i;
    }
    return n;
}

/* The cursor's line: frequency, measured and model values, residual. */
static void cursor_readout(int row, int col, int w, const view_bode_data *d, const view_point *pt)
{
    const char *unit = mount_test_unit(d->test);
    if (!pt->has_model) {
        tui_printf(row, col, TUI_NORMAL, w, "cursor %.4g Hz  |H| %.4g %s  phase %.1f deg", pt->freq_hz,
                   cabs(pt->h), unit, plot_phase_deg(pt->h, 0));
        return;
    }
    double pm = plot_phase_deg(pt->model, 0), ph = plot_phase_deg(pt->h, pm);
    tui_printf(row, col, TUI_NORMAL, w,
               "cursor %.4g Hz  measured %.4g %s %.2f deg  model %.4g %s %.2f deg  residual %.2f se", pt->freq_hz,
               cabs(pt->h), unit, ph, cabs(pt->model), unit, pm, pt->resid);
}

void view_bode_draw(view_rect r, view_bode_mode mode, const view_bode_data *d)
{
    if (r.w < 20 || r.h < 5)
        return;
    const char *unit = mount_test_unit(d->test);
    char title[200];
    snprintf(title, sizeof title, "Bode %s%s%s", mount_test_name(d->test), d->title ? "  " : "",
             d->title ? d->title : "");
    int col = r.col + tui_put(r.row, r.col, TUI_TITLE, r.w, title);
    const char *bullet = tui_unicode() ? "\xe2\x97\x8f" : "o";
    const char *diamond = tui_unicode() ? "\xe2\x97\x86" : "x";
    col +=
        tui_printf(r.row, col, TUI_DATA, r.col + r.w - col, "  %s %s", bullet, d->label1 ? d->label1 : "measured");
    if (d->pts2)
        col += tui_printf(r.row, col, TUI_DATA2, r.col + r.w - col, "  %s %s", diamond,
                          d->label2 ? d->label2 : "compare");
    col += tui_put(r.row, col, TUI_MODEL, r.col + r.w - col, "  -- model");
    if (d->model2_h)
        col += tui_printf(r.row, col, TUI_WARN, r.col + r.w - col, "  ~ %s",
                          d->label_model2 ? d->label_model2 : "model 2");
    if (d->model3_h)
        tui_printf(r.row, col, TUI_KEY, r.col + r.w - col, "  + candidate %s",
                   d->label_model3 ? d->label_model3 : "");

    size_t ord[BODE_MAX_PTS];
    size_t ns = sorted_points(d, ord);
    const view_point *cur = d->cursor >= 0 && (size_t)d->cursor < ns ? &d->pts[ord[d->cursor]] : NULL;
    int w = r.w > VIEW_MAX_W ? VIEW_MAX_W : r.w;
    int avail = r.h - 1 - (cur != NULL), top_h = (avail - 2) / 2 + ((avail - 2) % 2);
    if (top_h < 2)
        top_h = 2;
    int bot_h = avail - top_h;
    static plot_cell cells[2][VIEW_MAX_W * VIEW_MAX_H];
    static chart_vals vals[2];
    plot p[2];
    plot_axis fx;
    freq_axis(&fx, d);
    for (int k = 0; k < 2; k++) {
        int h = k == 0 ? top_h : bot_h;
        if (h > VIEW_MAX_H)
            h = VIEW_MAX_H;
        plot_init(&p[k], cells[k], w, h, !tui_unicode());
        p[k].x = fx;
        chart_values(&vals[k], mode, k, d);
        chart_axis(&p[k].y, &vals[k]);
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
        const chart_vals *v = &vals[k];
        plot_frame(&p[k], k == 1 ? "Hz" : NULL, yl[k], TUI_DIM);
        if (cur)
            plot_vline(&p[k], cur->freq_hz, TUI_DIM);
        if (v->nmodel > 1) {
            if (v->has[0])
                draw_model(&p[k], d->model_f, v->ym[0], v->nmodel, 0, TUI_MODEL);
            if (v->has[1])
                draw_model(&p[k], d->model_f, v->ym[1], v->nmodel, '~', TUI_WARN);
            if (v->has[2])
                draw_model(&p[k], d->model_f, v->ym[2], v->nmodel, '+', TUI_KEY);
        }
        draw_points(&p[k], d->pts2, v->np[1], v->yp[1], v->ep[1], PLOT_G_DIAMOND, TUI_DATA2);
        draw_points(&p[k], d->pts, v->np[0], v->yp[0], v->ep[0], PLOT_G_BULLET, TUI_DATA);
        if (d->npts == 0 && d->npts2 == 0 && k == 0)
            plot_text(&p[k], p[k].ax + 2, p[k].ay + p[k].ah / 2, "no measured points yet", TUI_DIM);
    }
    tui_blit(r.row + 1, r.col, &p[0]);
    tui_blit(r.row + 1 + top_h, r.col, &p[1]);
    if (cur)
        cursor_readout(r.row + r.h - 1, r.col, r.w, d, cur);
}

void view_steps_draw(view_rect r, const view_bode_data *d)
{
    if (r.w < 20 || r.h < 3)
        return;
    int row = r.row, end = r.row + r.h;
    tui_printf(row++, r.col, TUI_TITLE, r.w, "Steps %s%s%s  (v: Bode plot)", mount_test_name(d->test),
               d->title ? "  " : "", d->title ? d->title : "");
    const char *unit = mount_test_unit(d->test);
    tui_printf(row++, r.col, TUI_DIM, r.w, " %4s %4s %9s %10s %8s %10s %8s %8s %7s   (%s, deg)", "run", "step",
               "Hz", "|H|", "phase", "model", "phase", "resid", "THD %", unit);
    size_t ord[BODE_MAX_PTS];
    size_t n = sorted_points(d, ord);
    if (n == 0 && row < end)
        tui_put(row++, r.col + 1, TUI_DIM, r.w - 1, "no measured points yet");
    int rows = end - row;
    size_t first = 0;
    if (rows > 0 && d->cursor >= rows)
        first = (size_t)d->cursor - (size_t)rows + 1;
    for (size_t i = first; i < n && row < end; i++) {
        const view_point *pt = &d->pts[ord[i]];
        int sel = d->cursor == (int)i;
        double pm = pt->has_model ? plot_phase_deg(pt->model, 0) : 0;
        char model[40] = "", mph[16] = "", res[16] = "", thd[16] = "";
        if (pt->has_model) {
            snprintf(model, sizeof model, "%.4g", cabs(pt->model));
            snprintf(mph, sizeof mph, "%.2f", pm);
            snprintf(res, sizeof res, "%.2f", pt->resid);
        }
        if (pt->has_model && isfinite(pt->thd))
            snprintf(thd, sizeof thd, "%.2f", 100 * pt->thd);
        int role = sel ? TUI_SEL : pt->has_model && pt->resid > 3 ? TUI_WARN : TUI_NORMAL;
        tui_printf(row++, r.col, role, r.w, " %4d %4d %9.4g %10.4g %8.2f %10s %8s %8s %7s", pt->run_no,
                   pt->step_no, pt->freq_hz, cabs(pt->h), plot_phase_deg(pt->h, pm), model, mph, res, thd);
    }
}
