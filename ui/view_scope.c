/*
 * view_scope.c - the live scope: force, displacement and current against time.
 *
 * Drawn like a bench oscilloscope: the three channels share one grid, each
 * with its own scale (the y labels show the selected channel's), and the
 * sweep is triggered on the excitation's phase so a periodic signal stands
 * still.  At 10 kS/s a window holds thousands of samples against a couple
 * of hundred dot columns, so each column draws the min..max of its samples
 * (a peak-detect envelope): the cost is one pass over the window, and no
 * spike is lost between columns.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ui/plot.h"
#include "ui/tui.h"
#include "ui/views.h"

static const struct {
    const char *name, *unit;
    int role;
    double span;     /* default half-height when not autoscaled */
    double min_span; /* autoscale never zooms past this: a constant channel (the
                        coil at bias in a stiffness test) shows as a line, not
                        as its noise magnified to full height */
} chan[VIEW_NCH] = {
    [VIEW_CH_FORCE] = {"F", "N", TUI_FORCE, 100, 2},
    [VIEW_CH_DISP] = {"x", "mm", TUI_DISP, 1, 0.02},
    [VIEW_CH_CURR] = {"i", "A", TUI_CURR, 0.5, 0.05},
};

void view_scope_state_init(view_scope_state *s)
{
    memset(s, 0, sizeof *s);
    s->sel = VIEW_CH_FORCE;
    s->cycles = 3;
    s->cursor = 0.5;
    for (int c = 0; c < VIEW_NCH; c++) {
        s->autoscale[c] = 1;
        s->span[c] = chan[c].span;
    }
}

double view_scope_window(const view_scope_state *s, double freq_hz)
{
    double cyc = s->cycles < 1 ? 1 : s->cycles;
    return freq_hz > 0 ? cyc / freq_hz : cyc / 10.0;
}

size_t view_scope_trigger(const double *t, const double *ref, size_t n, double freq_hz, double window_s)
{
    if (n < 2)
        return 0;
    /* The latest start that still leaves a full window after it. */
    size_t kmax = n - 1;
    while (kmax > 0 && t[n - 1] - t[kmax] < window_s)
        kmax--;
    if (!(freq_hz > 0))
        return kmax;
    double dt = (t[n - 1] - t[0]) / (double)(n - 1);
    size_t per = dt > 0 ? (size_t)(1.0 / (freq_hz * dt)) + 1 : n;
    size_t from = kmax > 3 * per ? kmax - 3 * per : 0;
    double lo = INFINITY, hi = -INFINITY, sum = 0;
    for (size_t i = from; i < n; i++) {
        lo = fmin(lo, ref[i]);
        hi = fmax(hi, ref[i]);
        sum += ref[i];
    }
    double mean = sum / (double)(n - from), hyst = 0.1 * (hi - lo);
    if (hi - lo > 0 && isfinite(mean)) {
        /* A Schmitt trigger: armed below mean - hyst, fires on reaching the mean. */
        int armed = 0;
        size_t hit = (size_t)-1;
        for (size_t i = from; i <= kmax; i++) {
            if (ref[i] < mean - hyst)
                armed = 1;
            else if (armed && ref[i] >= mean) {
                hit = i;
                armed = 0;
            }
        }
        if (hit != (size_t)-1)
            return hit;
    }
    /* No clean crossing (flat or buried in noise): the rig clock's phase. */
    for (size_t i = kmax; i > from; i--)
        if (floor(t[i] * freq_hz) > floor(t[i - 1] * freq_hz))
            return i;
    return kmax;
}

/* The axis channel c uses in the window [a, b). */
static plot_axis channel_axis(const view_scope_state *s, const view_scope_data *d, int c, size_t a, size_t b)
{
    plot_axis ax;
    if (s->autoscale[c]) {
        plot_autoscale(&ax, d->ch[c] + a, b - a, 0);
        double mid = (ax.lo + ax.hi) / 2;
        if (ax.hi - mid < chan[c].min_span) {
            double r[2] = {mid - chan[c].min_span, mid + chan[c].min_span};
            plot_autoscale(&ax, r, 2, 0);
        }
        return ax;
    }
    double sum = 0;
    size_t k = 0;
    for (size_t i = a; i < b; i++)
        if (isfinite(d->ch[c][i])) {
            sum += d->ch[c][i];
            k++;
        }
    double mid = k ? sum / (double)k : 0;
    ax.lo = mid - s->span[c];
    ax.hi = mid + s->span[c];
    ax.log = 0;
    return ax;
}

/* Channel value v mapped into the selected channel's axis. */
static double to_sel(const plot_axis *from, const plot_axis *to, double v)
{
    return to->lo + (v - from->lo) / (from->hi - from->lo) * (to->hi - to->lo);
}

static void draw_trace(plot *p, const view_scope_data *d, int c, const plot_axis *ax, size_t a, size_t b,
                       double t0)
{
    int cols = p->aw * 2;
    double span_ms = p->x.hi - p->x.lo;
    double prev_t = NAN, prev_v = NAN;
    size_t i = a;
    for (int col = 0; col < cols && i < b; col++) {
        double tc_hi = p->x.lo + span_ms * (col + 1) / cols;
        double mn = INFINITY, mx = -INFINITY, first = NAN, last = NAN, tf = NAN;
        for (; i < b && (d->t[i] - t0) * 1e3 < tc_hi; i++) {
            double v = to_sel(ax, &p->y, d->ch[c][i]);
            if (!isfinite(v))
                continue;
            if (isnan(first)) {
                first = v;
                tf = (d->t[i] - t0) * 1e3;
            }
            last = v;
            mn = fmin(mn, v);
            mx = fmax(mx, v);
        }
        if (isnan(first))
            continue;
        if (isfinite(prev_v))
            plot_segment(p, prev_t, prev_v, tf, first, chan[c].role);
        double tc = p->x.lo + span_ms * (col + 0.5) / cols;
        plot_segment(p, tc, mn, tc, mx, chan[c].role);
        prev_t = tc;
        prev_v = last;
    }
}

static void fmt_scale(char *buf, size_t len, int c, const plot_axis *ax)
{
    double half = (ax->hi - ax->lo) / 2, mid = (ax->hi + ax->lo) / 2;
    const char *pm = tui_unicode() ? "\xc2\xb1" : "+-";
    if (fabs(mid) > half * 0.2)
        snprintf(buf, len, "%s %.3g%s%.3g %s", chan[c].name, mid, pm, half, chan[c].unit);
    else
        snprintf(buf, len, "%s %s%.3g %s", chan[c].name, pm, half, chan[c].unit);
}

void view_scope_draw(view_rect r, const view_scope_state *s, const view_scope_data *d)
{
    if (r.w < 20 || r.h < 4)
        return;
    double win = view_scope_window(s, d->freq_hz);
    int readout = s->cursor_on && r.h >= 6;
    /* Legend row: channel scales, frequency, pause. */
    int col = r.col;
    col += tui_put(r.row, col, TUI_TITLE, r.w, "Scope ");
    size_t a = 0, b = d->n;
    if (d->n > 1) {
        a = view_scope_trigger(d->t, d->ch[d->ref], d->n, d->freq_hz, win);
        b = a;
        while (b < d->n && d->t[b] - d->t[a] < win)
            b++;
    }
    plot_axis ax[VIEW_NCH];
    for (int c = 0; c < VIEW_NCH; c++) {
        ax[c] = b > a ? channel_axis(s, d, c, a, b) : (plot_axis){-chan[c].span, chan[c].span, 0};
        if (s->hidden[c])
            continue;
        char buf[64];
        fmt_scale(buf, sizeof buf, c, &ax[c]);
        int role = c == s->sel ? chan[c].role : chan[c].role;
        if (c == s->sel)
            col += tui_put(r.row, col, TUI_SEL, r.col + r.w - col, ">");
        col += tui_put(r.row, col, role, r.col + r.w - col, buf);
        col += tui_put(r.row, col, TUI_NORMAL, r.col + r.w - col, s->autoscale[c] ? "* " : "  ");
    }
    char info[64];
    if (d->freq_hz > 0) /* as the Controls panel prints the frequency in force */
        snprintf(info, sizeof info, "%.2f Hz", d->freq_hz);
    else
        snprintf(info, sizeof info, "no excitation");
    col += tui_put(r.row, col, TUI_DIM, r.col + r.w - col, info);
    if (s->paused)
        tui_put(r.row, col, TUI_WARN, r.col + r.w - col, "  PAUSED");

    int limrow = r.h >= 8; /* the limits and the window's peaks, beside each other */
    if (limrow) {
        int lc = r.col + tui_put(r.row + 1, r.col, TUI_DIM, r.w, "limits");
        for (int c = 0; c < VIEW_NCH; c++) {
            if (!(d->limit[c] > 0))
                continue;
            double pk = 0;
            for (size_t i = a; i < b; i++)
                if (isfinite(d->ch[c][i]) && fabs(d->ch[c][i]) > pk)
                    pk = fabs(d->ch[c][i]);
            int over = pk > d->limit[c];
            char buf[80];
            if (c == VIEW_CH_CURR && d->gap_a > 0)
                snprintf(buf, sizeof buf, "  %s %.3g %s (gap %.3g) peak %.3g", chan[c].name, d->limit[c],
                         chan[c].unit, d->gap_a, pk);
            else
                snprintf(buf, sizeof buf, "  %s %.3g %s peak %.3g", chan[c].name, d->limit[c], chan[c].unit, pk);
            lc += tui_put(r.row + 1, lc, over ? TUI_ERR : chan[c].role, r.col + r.w - lc, buf);
        }
    }
    int ph = r.h - 1 - limrow - readout, pw = r.w > VIEW_MAX_W ? VIEW_MAX_W : r.w;
    if (ph > VIEW_MAX_H)
        ph = VIEW_MAX_H;
    static plot_cell cells[VIEW_MAX_W * VIEW_MAX_H];
    plot p;
    plot_init(&p, cells, pw, ph, !tui_unicode());
    p.x = (plot_axis){0, win * 1e3, 0};
    p.y = ax[s->sel];
    plot_frame(&p, "ms", NULL, TUI_DIM);
    if (b > a) {
        double t0 = d->t[a];
        /* The model's force amplitude as a dotted envelope about the mean. */
        if (d->model_force_amp > 0 && !s->hidden[VIEW_CH_FORCE]) {
            double mid = (ax[VIEW_CH_FORCE].lo + ax[VIEW_CH_FORCE].hi) / 2;
            for (int sign = -1; sign <= 1; sign += 2) {
                double y = plot_dot_y(&p, to_sel(&ax[VIEW_CH_FORCE], &p.y, mid + sign * d->model_force_amp));
                if (isfinite(y))
                    for (int dx = 0; dx < p.aw * 2; dx += 4)
                        plot_dot(&p, dx, (int)floor(y + 0.5), TUI_MODEL);
            }
        }
        /* Active limits as dashed lines (dash-dot for the gap current) at
         * +-limit where they fall inside the grid. */
        for (int c = 0; c < VIEW_NCH; c++) {
            if (s->hidden[c])
                continue;
            for (int m = 0; m < 2; m++) {
                double lim = m ? (c == VIEW_CH_CURR ? d->gap_a : 0) : d->limit[c];
                if (!(lim > 0))
                    continue;
                for (int sign = -1; sign <= 1; sign += 2) {
                    double y = plot_dot_y(&p, to_sel(&ax[c], &p.y, sign * lim));
                    if (isfinite(y) && y >= 0 && y < p.ah * 4)
                        for (int dx = 0; dx < p.aw * 2; dx += m ? 6 : 3)
                            plot_dot(&p, dx, (int)floor(y + 0.5), TUI_ERR);
                }
            }
        }
        for (int k = 0; k < VIEW_NCH; k++) {
            int c = (s->sel + 1 + k) % VIEW_NCH; /* the selected channel on top */
            if (!s->hidden[c])
                draw_trace(&p, d, c, &ax[c], a, b, t0);
        }
        if (readout) {
            double tc = s->cursor * win;
            plot_vline(&p, tc * 1e3, TUI_NORMAL);
            size_t k = a;
            while (k + 1 < b && d->t[k] - t0 < tc)
                k++;
            tui_printf(r.row + r.h - 1, r.col, TUI_NORMAL, r.w, "cursor t=%.2f ms  F=%.4g N  x=%.4g mm  i=%.4g A",
                       tc * 1e3, d->ch[VIEW_CH_FORCE][k], d->ch[VIEW_CH_DISP][k], d->ch[VIEW_CH_CURR][k]);
        }
    } else {
        plot_text(&p, p.ax + 2, p.ay + p.ah / 2, "no samples", TUI_DIM);
    }
    tui_blit(r.row + 1 + limrow, r.col, &p);
}
