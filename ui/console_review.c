/*
 * console_review.c - session review: list, search, open, compare, notes.
 *
 * A second connection to the store the shell records in, opened read-write
 * but used for reading and for notes, so review works while a session is
 * being recorded (WAL).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/diagnose.h"
#include "core/phasor.h"
#include "db/store.h"
#include "ui/console.h"

/* ---- review: the store ----------------------------------------------- */

int console_review_store(console *c)
{
    if (c->st)
        return 0;
    ml_err e = {0};
    if (store_open(&c->st, c->db_path, 0, &e) != ML_OK) {
        snprintf(c->rv_error, sizeof c->rv_error, "store: %s", e.msg);
        c->rv.error = c->rv_error;
        c->st = NULL;
        return -1;
    }
    return 0;
}

void console_review_load(console *c)
{
    c->rv_stale = 0;
    if (console_review_store(c) != 0)
        return;
    store_filter f = {.search = c->rv_search[0] ? c->rv_search : NULL};
    store_session *ss = NULL;
    size_t n = 0;
    ml_err e = {0};
    if (store_list_sessions(c->st, &f, &ss, &n, &e) != ML_OK) {
        snprintf(c->rv_error, sizeof c->rv_error, "store: %s", e.msg);
        c->rv.error = c->rv_error;
        return;
    }
    view_session *v = n ? calloc(n, sizeof *v) : NULL;
    if (n && !v)
        n = 0;
    for (size_t i = 0; i < n; i++) {
        v[i].id = ss[i].id;
        snprintf(v[i].started, sizeof v[i].started, "%s", ss[i].started_iso);
        snprintf(v[i].operator_, sizeof v[i].operator_, "%s", ss[i].operator_);
        snprintf(v[i].tests, sizeof v[i].tests, "%s", ss[i].tests);
        v[i].nruns = ss[i].nruns;
        v[i].nsteps = ss[i].nsteps;
        snprintf(v[i].note, sizeof v[i].note, "%s", ss[i].note);
    }
    free(ss);
    free(c->sessions);
    c->sessions = v;
    c->rv.s = v;
    c->rv.n = n;
    c->rv.error = NULL;
}

/* The points of a session: the runs of its first run's test at its first
 * run's bias (one curve against one model), from the stored results, or,
 * for a session stored without them (an import), analysed from its samples
 * here (core/phasor, as the live shell does). */
size_t console_detail_points(store *st, const store_detail *d, int want, mount_test *test,
                            view_point **out)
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
    double bias = d->runs[first].steps[0].bias_a;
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

/* Open session id (slot 0) and, if another is marked, overlay it (slot 1). */
void console_review_open(console *c)
{
    if (console_review_store(c) != 0 || c->rv.open_id <= 0)
        return;
    ml_err e = {0};
    store_detail *d[2] = {NULL, NULL};
    long long ids[2] = {c->rv.open_id, c->rv.mark_id != c->rv.open_id ? c->rv.mark_id : 0};
    ml_status st = ids[1] > 0 ? store_get_pair(c->st, ids[0], ids[1], &d[0], &d[1], &e)
                              : store_get_detail(c->st, ids[0], &d[0], &e);
    for (int k = 0; k < 2; k++) {
        free(c->rv_pts[k]);
        c->rv_pts[k] = NULL;
        c->rv_npts[k] = 0;
    }
    free(c->rv_notes);
    c->rv_notes = NULL;
    c->rv.notes = NULL;
    if (st != ML_OK) {
        console_say(c, TUI_ERR, "open session %lld: %s", ids[0], e.msg);
        return;
    }
    c->rv_test = TEST_STIFFNESS;
    for (int k = 0; k < 2; k++)
        if (d[k]) {
            mount_test t = c->rv_test;
            c->rv_npts[k] = console_detail_points(c->st, d[k], k == 0 ? -1 : (int)c->rv_test,
                                          k == 0 ? &c->rv_test : &t, &c->rv_pts[k]);
            snprintf(c->rv_label[k], sizeof c->rv_label[k], "session %lld", ids[k]);
        }
    if (d[0]->notes) {
        c->rv_notes = strdup(d[0]->notes);
        c->rv.notes = c->rv_notes;
    }
    /* The model in force when it was recorded, over the measured range. */
    mount_params p = d[0]->has_params ? d[0]->params : params_nominal();
    effect_set ef = d[0]->has_params ? d[0]->effects : effects_none();
    double lo = INFINITY, hi = -INFINITY, bias = 1;
    for (size_t i = 0; i < c->rv_npts[0]; i++) {
        lo = fmin(lo, c->rv_pts[0][i].freq_hz);
        hi = fmax(hi, c->rv_pts[0][i].freq_hz);
    }
    if (d[0]->nruns && d[0]->runs[0].nsteps)
        bias = d[0]->runs[0].steps[0].bias_a;
    if (!(hi > lo))
        lo = 1, hi = 100;
    mount_drive dr = {.bias_a = bias, .amp = 0, .h = 0};
    for (int i = 0; i < CONSOLE_MODEL_N; i++) {
        double f = lo * pow(hi / lo, i / (double)(CONSOLE_MODEL_N - 1));
        c->rv_model_f[i] = f;
        c->rv_model_h[i] = mount_response(&p, &ef, c->rv_test, I * 2 * M_PI * f, &dr);
    }
    if (ids[1] > 0)
        snprintf(c->rv_title, sizeof c->rv_title, "session %lld vs %lld", ids[0], ids[1]);
    else
        snprintf(c->rv_title, sizeof c->rv_title, "session %lld", ids[0]);
    store_detail_free(d[0]);
    store_detail_free(d[1]);
}

void console_review_note(console *c, const char *text)
{
    if (!c->rv.n || console_review_store(c) != 0 || !*text)
        return;
    ml_err e = {0};
    long long id = c->rv.s[c->rv.sel].id;
    if (store_add_note(c->st, id, text, &e) != ML_OK)
        console_say(c, TUI_ERR, "note: %s", e.msg);
    else
        console_say(c, TUI_OK, "note added to session %lld", id);
    c->rv_stale = 1;
    if (c->rv.open_id == id)
        console_review_open(c);
}
