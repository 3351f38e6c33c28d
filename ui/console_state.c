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

void console_model_curve(const mount_params *p, const effect_set *eff, mount_test t, double bias_a,
                         double lo, double hi, double *f, double complex *h)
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

/* The points of a session: the runs of its first run's test at its first
 * run's bias (one curve against one model), from the stored results, or,
 * for a session stored without them (an import), analysed from its samples
 * here (core/phasor, as the live shell does). */
static size_t detail_points(store *st, const store_detail *d, int want, mount_test *test, view_point **out,
                            double *bias_a)
{
    size_t n = 0, k = 0, first = 0;
    *out = NULL;
    for (size_t r = 0; want >= 0 && r < d->nruns; r++)
        if ((int)d->runs[r].test == want && d->runs[r].nsteps) {
            first = r;
            break;
        }
    if (d->nruns == 0 || d->runs[first].nsteps == 0)
        return 0;
    *test = d->runs[first].test;
    double bias = *bias_a = d->runs[first].steps[0].bias_a;
    for (size_t r = 0; r < d->nruns; r++)
        n += d->runs[r].nsteps;
    if (!(*out = calloc(n, sizeof **out)))
        return 0;
    for (size_t r = 0; r < d->nruns; r++) {
        const store_run_info *ri = &d->runs[r];
        for (size_t i = 0; ri->test == *test && i < ri->nsteps; i++)
            if (ri->steps[i].has_result && ri->steps[i].bias_a == bias)
                (*out)[k++] = (view_point){ri->steps[i].freq_hz, ri->steps[i].result.tf,
                                           ri->steps[i].result.tf_se};
    }
    if (k > 0)
        return k;
    dataset *ds = NULL;
    ml_err e = {0};
    if (store_load_session(st, d->s.id, &ds, &e) != ML_OK)
        return 0;
    for (size_t r = 0; r < ds->nruns; r++) {
        const ds_run *run = &ds->runs[r];
        for (size_t i = 0; run->test == *test && i < run->nsteps && k < n; i++) {
            phasor_step ps;
            if (run->steps[i].bias_a == bias &&
                phasor_analyse(ds, run, &run->steps[i], 1, &ps, &e) == ML_OK)
                (*out)[k++] = (view_point){ps.freq_hz, ps.h[0].v, ps.h[0].se};
        }
    }
    ds_free(ds);
    return k;
}

size_t console_detail_points(store *st, const store_detail *d, int want, mount_test *test,
                             view_point **out, double *bias_a, double *lo, double *hi)
{
    *bias_a = 1;
    size_t n = detail_points(st, d, want, test, out, bias_a);
    *lo = INFINITY, *hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
        *lo = fmin(*lo, (*out)[i].freq_hz);
        *hi = fmax(*hi, (*out)[i].freq_hz);
    }
    return n;
}
