/*
 * console_diag.c - the diagnosis view's work: core/diagnose on a worker
 * thread with its own store connection (seconds of fitting must not stop the
 * loop), the report into the view, and adopting the model it found.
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

/* ---- diagnosis: core/diagnose on a worker thread ---------------------- */

/* The worker: its own store connection (SQLite connections are not shared
 * across threads), the session's samples, the workflow; then one byte on
 * the pipe wakes the loop.  It touches nothing but c->job. */
static void *diag_worker(void *arg)
{
    console *c = arg;
    store *st = NULL;
    dataset *ds = NULL;
    diag_data *dd = NULL;
    ml_err *e = &c->job.e;
    c->job.st = store_open(&st, c->job.db_path, STORE_READONLY, e);
    if (c->job.st == ML_OK)
        c->job.st = store_load_session(st, c->job.session, &ds, e);
    if (c->job.st == ML_OK)
        c->job.st = diagnose_prepare(ds, &dd, e);
    if (c->job.st == ML_OK)
        c->job.st = diagnose_run(dd, &c->job.p, &c->job.eff, NULL, &c->job.rep, e);
    diagnose_free(dd);
    ds_free(ds);
    store_close(st);
    char b = 'd';
    if (write(c->job.pipe[1], &b, 1) < 0) {
        /* the loop also polls job.running; nothing else to do */
    }
    return NULL;
}

void console_diag_start(console *c, long long session)
{
    if (c->job.running) {
        console_say(c, TUI_WARN, "a diagnosis is already running");
        return;
    }
    if (session <= 0) {
        shell_status ss;
        shell_get_status(c->sh, &ss);
        session = c->rv.open_id > 0 ? c->rv.open_id : ss.session_id;
    }
    if (session <= 0 || console_review_store(c) != 0) {
        console_say(c, TUI_ERR, "diagnose: no session to diagnose (open one in review, or record one)");
        return;
    }
    ml_err e = {0};
    int64_t mid = 0;
    if (store_get_adopted_model(c->st, &c->job.p, &c->job.eff, &mid, &e) != ML_OK) {
        console_say(c, TUI_ERR, "diagnose: %s", e.msg);
        return;
    }
    c->job.model_id = mid;
    c->job.session = session;
    snprintf(c->job.db_path, sizeof c->job.db_path, "%s", c->db_path);
    memset(&c->job.e, 0, sizeof c->job.e);
    if (pthread_create(&c->job.th, NULL, diag_worker, c) != 0) {
        console_say(c, TUI_ERR, "diagnose: cannot start a worker thread");
        return;
    }
    c->job.running = 1;
    c->page = PAGE_DIAG;
    c->dg.session_id = session;
    c->dg.have = 0;
    snprintf(c->dg_status, sizeof c->dg_status,
             "diagnosing session %lld: fitting every effect of the catalogue (the console stays live) ...",
             session);
    c->dg.status = c->dg_status;
    c->dirty = 1;
}

static void fmt_effect(const diag_effect *ef, char *buf, size_t len)
{
    const effect_desc *d = &effects_table[ef->id];
    size_t n = 0;
    buf[0] = 0;
    for (int k = 0; k < d->nparams && n < len; k++)
        n += (size_t)snprintf(buf + n, len - n, "%s%s=%.4g %s (95%%: %.4g..%.4g)", k ? ", " : "", d->p[k].name,
                              ef->v[k], d->p[k].unit, ef->ci_lo[k], ef->ci_hi[k]);
}

/* Bounded copy (source and destination both live in the one console
 * struct, which snprintf's restrict qualifiers forbid). */
static void copy_str(char *dst, size_t cap, const char *src)
{
    size_t n = strlen(src);
    if (n >= cap)
        n = cap - 1;
    memmove(dst, src, n);
    dst[n] = 0;
}

/* The worker is done: join it and turn the report into the view. */
void console_diag_finish(console *c)
{
    char b[8];
    if (read(c->job.pipe[0], b, sizeof b) <= 0 || !c->job.running)
        return;
    pthread_join(c->job.th, NULL);
    c->job.running = 0;
    view_diag *d = &c->dg;
    long long sid = c->job.session;
    memset(d, 0, sizeof *d);
    d->session_id = sid;
    if (c->job.st != ML_OK) {
        snprintf(c->dg_status, sizeof c->dg_status, "diagnosis failed: %s", c->job.e.msg);
        d->status = c->dg_status;
        return;
    }
    c->rep = c->job.rep;
    c->have_rep = 1;
    const diag_report *r = &c->rep;
    d->have = 1;
    copy_str(c->dg_status, sizeof c->dg_status, r->summary);
    d->status = c->dg_status;
    snprintf(d->verdict, sizeof d->verdict, "%s", diagnose_verdict_name(r->verdict));
    ml_err ae = {0};
    d->adoptable = diagnose_adoptable(r, &ae) == ML_OK;
    if (!d->adoptable && r->verdict == DIAG_UNEXPLAINED)
        copy_str(d->not_adoptable, sizeof d->not_adoptable, ae.msg);
    if (r->verdict == DIAG_EFFECT && r->neffects > 0) {
        size_t n = 0;
        for (int i = 0; i < r->neffects; i++)
            n += (size_t)snprintf(d->effect + n, sizeof d->effect - n, "%s%s", i ? "+" : "",
                                  effects_table[r->effects[i].id].name);
        fmt_effect(&r->effects[0], d->effect_params, sizeof d->effect_params);
    }
    size_t n = 0;
    for (int i = 0; i < r->nrefit && n < sizeof d->refit; i++)
        n += (size_t)snprintf(d->refit + n, sizeof d->refit - n, "%s%s=%.4g", i ? ", " : "",
                              params_table[r->refit_idx[i]].name, r->refit_val[i]);
    d->gap_before = r->gap_before;
    d->gap_after = r->gap_after;
    for (int i = 0; i < r->nwhere && d->nwhere < VIEW_DIAG_MAX; i++) {
        view_diag_where *w = &d->where[d->nwhere++];
        snprintf(w->test, sizeof w->test, "%s", mount_test_name(r->where[i].test));
        w->f_lo = r->where[i].f_lo, w->f_hi = r->where[i].f_hi;
        w->bias_lo = r->where[i].b_lo, w->bias_hi = r->where[i].b_hi;
        copy_str(w->what, sizeof w->what, r->where[i].what);
    }
    for (int i = 0; i < r->ncand && d->ncand < VIEW_DIAG_MAX; i++) {
        const diag_candidate *k = &r->cand[i];
        view_diag_cand *v = &d->cand[d->ncand++];
        const effect_desc *ed = &effects_table[k->id];
        snprintf(v->name, sizeof v->name, "%s", ed->name);
        v->gap = k->ok ? k->gap : INFINITY;
        v->bic = k->ok ? k->bic : INFINITY;
        size_t m = 0;
        for (int p = 0; p < ed->nparams && m < sizeof v->params; p++)
            m += (size_t)snprintf(v->params + m, sizeof v->params - m, "%s%s=%.3g", p ? " " : "",
                                  ed->p[p].name, k->v[p]);
    }
    /* The report goes on the session, as `mountlab diagnose` stores it. */
    char json[16384];
    if (console_review_store(c) == 0 && diagnose_json(r, json, sizeof json) < (int)sizeof json) {
        ml_err e = {0};
        if (store_add_report(c->st, sid, "diagnose", json, &e) != ML_OK)
            console_say(c, TUI_WARN, "diagnosis not stored: %s", e.msg);
    }
    /* Curves: the session's points, the model before and the proposed one. */
    store_detail *det = NULL;
    ml_err e = {0};
    free(c->dg_pts);
    c->dg_pts = NULL;
    c->dg_npts = 0;
    if (c->st && store_get_detail(c->st, sid, &det, &e) == ML_OK) {
        c->dg_test = TEST_STIFFNESS;
        /* Show the test where model and data disagree most visibly. */
        int want = r->nwhere > 0 ? (int)r->where[0].test : -1;
        c->dg_npts = console_detail_points(c->st, det, want, &c->dg_test, &c->dg_pts);
        double lo = INFINITY, hi = -INFINITY, bias = 1;
        for (size_t i = 0; i < c->dg_npts; i++) {
            lo = fmin(lo, c->dg_pts[i].freq_hz);
            hi = fmax(hi, c->dg_pts[i].freq_hz);
        }
        for (size_t i = 0; i < det->nruns; i++)
            if (det->runs[i].test == c->dg_test && det->runs[i].nsteps) {
                bias = det->runs[i].steps[0].bias_a;
                break;
            }
        if (!(hi > lo))
            lo = 1, hi = 100;
        mount_drive dr = {.bias_a = bias, .amp = 0, .h = 0};
        for (int i = 0; i < CONSOLE_MODEL_N; i++) {
            double f = lo * pow(hi / lo, i / (double)(CONSOLE_MODEL_N - 1));
            c->dg_f[i] = f;
            c->dg_h[0][i] = mount_response(&r->p_before, &r->eff_before, c->dg_test, I * 2 * M_PI * f, &dr);
            c->dg_h[1][i] = mount_response(&r->p_after, &r->eff_after, c->dg_test, I * 2 * M_PI * f, &dr);
        }
        store_detail_free(det);
    }
    console_say(c, TUI_OK, "diagnosis of session %lld: %s", sid, d->verdict);
}

/* Store the proposed model as a new version (parent: the one in force) and
 * adopt it; the console's curves use it from now on. */
void console_diag_adopt(console *c)
{
    if (!c->have_rep || console_review_store(c) != 0)
        return;
    ml_err ae = {0};
    if (diagnose_adoptable(&c->rep, &ae) != ML_OK) { /* none: nothing to adopt; unexplained: refused */
        console_say(c, TUI_WARN, "%s", ae.msg);
        return;
    }
    mount_params p;
    effect_set ef;
    diagnose_extended_model(&c->rep, &p, &ef);
    ml_err e = {0};
    int64_t id = 0;
    if (store_add_model(c->st, c->job.model_id, &p, &ef, "diagnose", c->job.session, &id, &e) != ML_OK ||
        store_adopt_model(c->st, id, &e) != ML_OK) {
        console_say(c, TUI_ERR, "adopt: %s", e.msg);
        return;
    }
    c->params = p;
    c->effects = ef;
    c->dg.adopted = 1;
    shell_set_model(c->sh, &p, &ef, id);
    console_say(c, TUI_OK, "model version %lld adopted: predictions use it from now on", (long long)id);
}
