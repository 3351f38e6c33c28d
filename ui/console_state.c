/*
 * console_state.c - what the console's pages share, below them all: the
 * message line, the model's curve on a frequency grid, and a stored
 * session's Bode points (console_state.h).
 *
 * console.c (the loop) calls the pages (console_review.c, console_diag.c);
 * the pages call only this file of the family, never back up.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "core/phasor.h"
#include "ui/console_state.h"

void console_say(console *c, int role, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->msg, sizeof c->msg, fmt, ap);
    va_end(ap);
    c->msg_role = role;
    c->dirty = 1;
}

void console_model_curve(const mount_params *p, const effect_set *eff, mount_test t, double bias_a, double lo,
                         double hi, double *f, double complex *h)
{
    if (!(lo > 0) || !(hi > lo)) {
        lo = 1;
        hi = 100;
    }
    mount_drive d = {.bias_a = bias_a, .amp = 0, .h = 0};
    for (int i = 0; i < CONSOLE_MODEL_N; i++) {
        f[i] = lo * pow(hi / lo, i / (double)(CONSOLE_MODEL_N - 1));
        h[i] = mount_response(p, eff, t, I * 2 * M_PI * f[i], &d);
    }
}

/* The runs of d that have steps, in order: their indices into d->runs. */
static size_t runs_with_steps(const store_detail *d, size_t *idx, size_t cap)
{
    size_t n = 0;
    for (size_t r = 0; r < d->nruns && n < cap; r++)
        if (d->runs[r].nsteps)
            idx[n++] = r;
    return n;
}

/* The points of one run of a session (sel->run: its index among the runs
 * with steps; or, when negative, the first run of test sel->want, at the
 * bias nearest sel->bias_a when that is finite), from the stored results,
 * or, for a session stored without them (an import), analysed from its
 * samples here (core/phasor, as the live shell does). */
static size_t detail_points(store *st, const store_detail *d, console_run_sel *sel, view_point **out)
{
    size_t idx[256], nr = runs_with_steps(d, idx, 256), k = 0;
    *out = NULL;
    sel->nruns = (int)nr;
    if (nr == 0)
        return 0;
    size_t pick = 0;
    if (sel->run >= 0) {
        pick = (size_t)sel->run < nr ? (size_t)sel->run : nr - 1;
    } else {
        double best = INFINITY;
        int found = 0;
        for (size_t i = 0; i < nr; i++) {
            const store_run_info *ri = &d->runs[idx[i]];
            if (sel->want >= 0 && (int)ri->test != sel->want)
                continue;
            double dist = isfinite(sel->bias_a) ? fabs(ri->steps[0].bias_a - sel->bias_a) : 0;
            if (!found || dist < best)
                best = dist, pick = i, found = 1;
        }
    }
    const store_run_info *ri = &d->runs[idx[pick]];
    sel->run = (int)pick;
    sel->run_no = ri->run_no;
    snprintf(sel->appended, sizeof sel->appended, "%s", ri->appended ? ri->started_iso : "");
    sel->test = ri->test;
    sel->bias_a = ri->steps[0].bias_a;
    if (!(*out = calloc(ri->nsteps, sizeof **out)))
        return 0;
    for (size_t i = 0; i < ri->nsteps; i++)
        if (ri->steps[i].has_result)
            (*out)[k++] = (view_point){.freq_hz = ri->steps[i].freq_hz,
                                       .h = ri->steps[i].result.tf,
                                       .se = ri->steps[i].result.tf_se,
                                       .thd = ri->steps[i].result.thd,
                                       .run_no = ri->run_no,
                                       .step_no = ri->steps[i].step_no};
    if (k > 0)
        return k;
    dataset *ds = NULL;
    ml_err e = {0};
    if (store_load_session(st, d->s.id, &ds, &e) != ML_OK)
        return 0;
    for (size_t r = 0; r < ds->nruns; r++) {
        const ds_run *run = &ds->runs[r];
        if (run->run_no != ri->run_no)
            continue;
        for (size_t i = 0; i < run->nsteps && k < ri->nsteps; i++) {
            phasor_step ps;
            if (phasor_analyse(ds, run, &run->steps[i], 1, &ps, &e) == ML_OK)
                (*out)[k++] = (view_point){.freq_hz = ps.freq_hz,
                                           .h = ps.h[0].v,
                                           .se = ps.h[0].se,
                                           .thd = NAN,
                                           .run_no = ri->run_no,
                                           .step_no = (int)i + 1};
        }
    }
    ds_free(ds);
    return k;
}

size_t console_detail_points(store *st, const store_detail *d, console_run_sel *sel, view_point **out)
{
    size_t n = detail_points(st, d, sel, out);
    sel->lo = INFINITY, sel->hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
        sel->lo = fmin(sel->lo, (*out)[i].freq_hz);
        sel->hi = fmax(sel->hi, (*out)[i].freq_hz);
    }
    return n;
}
