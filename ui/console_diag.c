/*
 * console_diag.c - the diagnosis view's work: core/diagnose on a worker
 * thread with its own read-only store connection (seconds of fitting must
 * not stop the loop), the report into the view, and asking the shell to
 * store the report and to adopt the model it found (the shell's writer
 * stores both; the view learns the outcome from the shell's answer).
 *
 * `:effect FILE` adds a written effect (ui/efile.h) to the candidates: the
 * file is compiled into the console's keeper (c->diag.written, alive as
 * long as the console, since reports and an adopted model borrow it) and
 * registered, switched off, on the model in force of every diagnosis from
 * then on, as `mountlab diagnose --effect FILE` does (ui/cli_diagnose.c).
 *
 * The same job proposes the next experiment on the data it prepared
 * (ui/console_next.c), so the loop never designs either.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/diagnose.h"
#include "core/phasor.h"
#include "db/store.h"
#include "ui/cli.h"
#include "ui/console_state.h"
#include "ui/efile.h"

/* ---- diagnosis: core/diagnose on a worker thread ---------------------- */

/* The worker: its own store connection (SQLite connections are not shared
 * across threads), the session's samples, the workflow; then one byte on
 * the pipe wakes the loop.  It touches nothing but c->diag.job. */
static void *diag_worker(void *arg)
{
    console *c = arg;
    store *st = NULL;
    dataset *ds = NULL;
    diag_data *dd = NULL;
    ml_err *e = &c->diag.job.e;
    c->diag.job.st = store_open(&st, c->diag.job.db_path, STORE_READONLY, e);
    if (c->diag.job.st == ML_OK)
        c->diag.job.st = store_load_session(st, c->diag.job.session, &ds, e);
    int threads = 1;
    if (c->diag.job.st == ML_OK)
        c->diag.job.st = cli_threads(1, &threads, e) /* a processor left to the loop */;
    if (c->diag.job.st == ML_OK)
        c->diag.job.st = diagnose_prepare(ds, &dd, e);
    if (c->diag.job.st == ML_OK) {
        diagnose_set_threads(dd, threads);
        c->diag.job.st = diagnose_run(dd, &c->diag.job.p, &c->diag.job.eff, NULL, &c->diag.job.rep, e);
    }
    if (c->diag.job.st == ML_OK) /* the next experiment, on the data prepared (console_next.c) */
        console_next_design(dd, &c->diag.job.rep, &c->diag.job.next);
    /* The session's points, where model and data disagree most visibly. */
    store_detail *det = NULL;
    ml_err de = {0};
    c->diag.job.pts = NULL;
    c->diag.job.npts = 0;
    c->diag.job.bias_a = 1;
    c->diag.job.lo = c->diag.job.hi = 0; /* no range: the curves span 1..100 Hz */
    if (c->diag.job.st == ML_OK && store_get_detail(st, c->diag.job.session, &det, &de) == ML_OK) {
        const diag_report *r = &c->diag.job.rep;
        console_run_sel sel = {.run = -1,
                               .want = r->nwhere > 0 ? (int)r->where[0].test : -1,
                               .bias_a = r->nwhere > 0 ? r->where[0].b_lo : NAN};
        c->diag.job.npts = console_detail_points(st, det, &sel, &c->diag.job.pts);
        c->diag.job.test = sel.nruns ? sel.test : TEST_STIFFNESS;
        c->diag.job.bias_a = sel.nruns ? sel.bias_a : 1;
        c->diag.job.lo = sel.lo, c->diag.job.hi = sel.hi;
        store_detail_free(det);
    }
    diagnose_free(dd);
    ds_free(ds);
    store_close(st);
    char b = 'd';
    if (write(c->diag.job.pipe[1], &b, 1) < 0) {
        /* the loop also polls job.running; nothing else to do */
    }
    return NULL;
}

/* Register the files in use on eff (the model in force), switched off: the
 * diagnosis's written candidates.  A file whose name the model in force
 * has already (adopted from another file) is left out, and said so.
 * Returns the written effects eff has switched off (the candidates). */
static int register_files(console *c, effect_set *eff)
{
    for (int i = 0; i < c->diag.nfiles; i++) {
        int id;
        ml_err e = {0};
        if (effects_add_user(eff, c->diag.files[i].u, &id, &e) != ML_OK)
            console_say(c, TUI_WARN, "effect not tried: %s", e.msg);
    }
    int n = 0;
    for (int id = EFF_COUNT; id < EFF_ALL; id++)
        n += effects_exists(eff, id) && !effects_is_on(eff, (effect_id)id);
    return n;
}

void console_diag_start(console *c, long long session)
{
    if (c->diag.job.running) {
        console_say(c, TUI_WARN, "a diagnosis is already running");
        return;
    }
    if (session <= 0) {
        shell_status ss;
        shell_get_status(c->sh, &ss);
        session = c->review.view.open_id > 0 ? c->review.view.open_id : ss.session_id;
    }
    if (session <= 0) {
        console_say(c, TUI_ERR, "diagnose: no session to diagnose (open one in review, or record one)");
        return;
    }
    shell_get_model(c->sh, &c->diag.job.p, &c->diag.job.eff, &c->diag.job.model_id); /* the model in force */
    int nwritten = register_files(c, &c->diag.job.eff);
    c->diag.job.session = session;
    c->diag.job.next.budget_s = c->diag.next.budget_s > 0 ? c->diag.next.budget_s : NX_BUDGET_S;
    shell_get_settings(c->sh, &c->diag.job.next.start); /* what the appended script will start from */
    c->diag.job.next.st = ml_err_set(&c->diag.job.next.e, ML_EINVAL, "no proposal: the diagnosis did not end");
    if (c->diag.next.phase == VIEW_NEXT_DONE) /* a new diagnosis: the before/after was the last one's */
        c->diag.next.phase = VIEW_NEXT_IDLE;
    snprintf(c->diag.job.db_path, sizeof c->diag.job.db_path, "%s", c->db_path ? c->db_path : "");
    memset(&c->diag.job.e, 0, sizeof c->diag.job.e);
    if (pthread_create(&c->diag.job.th, NULL, diag_worker, c) != 0) {
        console_say(c, TUI_ERR, "diagnose: cannot start a worker thread");
        return;
    }
    c->diag.job.running = 1;
    c->page = PAGE_DIAG;
    c->diag.view.session_id = session;
    c->diag.view.have = 0;
    if (nwritten)
        snprintf(c->diag.status, sizeof c->diag.status,
                 "diagnosing session %lld: fitting every effect of the catalogue and %d written one%s (the "
                 "console stays live) ...",
                 session, nwritten, nwritten > 1 ? "s" : "");
    else
        snprintf(c->diag.status, sizeof c->diag.status,
                 "diagnosing session %lld: fitting every effect of the catalogue (the console stays live) ...",
                 session);
    c->diag.view.status = c->diag.status;
    c->dirty = 1;
}

/* The description of effect id in the report (catalogue or written). */
static const effect_desc *rep_desc(const diag_report *r, int id)
{
    const effect_desc *d = effects_desc(&r->eff_after, id);
    return d ? d : effects_desc(&r->eff_before, id);
}

static void fmt_effect(const diag_report *r, const diag_effect *ef, char *buf, size_t len)
{
    const effect_desc *d = rep_desc(r, ef->id);
    size_t n = 0;
    buf[0] = 0;
    for (int k = 0; d && k < d->nparams && n < len; k++)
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

/* An `:effect` file loaded while a diagnosis ran: diagnose again with it. */
static void rerun_pending(console *c, long long sid)
{
    if (!c->diag.rerun)
        return;
    c->diag.rerun = 0;
    console_diag_start(c, sid);
}

/* The worker is done: join it and turn the report into the view. */
void console_diag_finish(console *c)
{
    char b[8];
    if (read(c->diag.job.pipe[0], b, sizeof b) <= 0 || !c->diag.job.running)
        return;
    pthread_join(c->diag.job.th, NULL);
    c->diag.job.running = 0;
    view_diag *d = &c->diag.view;
    long long sid = c->diag.job.session;
    memset(d, 0, sizeof *d);
    d->session_id = sid;
    if (c->diag.job.st != ML_OK) {
        snprintf(c->diag.status, sizeof c->diag.status, "diagnosis failed: %s", c->diag.job.e.msg);
        d->status = c->diag.status;
        console_next_take(c, 0);
        if (!console_next_after(c))
            rerun_pending(c, sid);
        return;
    }
    c->diag.rep = c->diag.job.rep;
    c->diag.have_rep = 1;
    const diag_report *r = &c->diag.rep;
    d->have = 1;
    d->status = r->summary; /* whole: status[] is shorter than a summary may be */
    /* The verdict in words from its enum, whatever it is (a verdict added
     * to core/diagnose.h shows by name here).  Hook: once diag_report
     * carries the description of an unexplained residual (branch diag,
     * DIAG_UNEXPLAINED), point d->detail at it; view_diag wraps it below
     * the verdict.  Until then the report's summary (status) says it. */
    snprintf(d->verdict, sizeof d->verdict, "%s", diagnose_verdict_name(r->verdict));
    d->detail = NULL;
    ml_err ae = {0};
    d->adoptable = diagnose_adoptable(r, &ae) == ML_OK;
    if (!d->adoptable && (r->verdict == DIAG_UNEXPLAINED || r->verdict == DIAG_AMBIGUOUS))
        copy_str(d->not_adoptable, sizeof d->not_adoptable, ae.msg);
    if (r->verdict == DIAG_EFFECT && r->neffects > 0) {
        size_t n = 0;
        for (int i = 0; i < r->neffects; i++)
            n += (size_t)snprintf(d->effect + n, sizeof d->effect - n, "%s%s", i ? "+" : "",
                                  rep_desc(r, r->effects[i].id)->name);
        fmt_effect(r, &r->effects[0], d->effect_params, sizeof d->effect_params);
    }
    size_t n = 0;
    for (int i = 0; i < r->nrefit && n < sizeof d->refit; i++)
        n += (size_t)snprintf(d->refit + n, sizeof d->refit - n, "%s%s=%.4g", i ? ", " : "",
                              params_table[r->refit_idx[i]].name, r->refit_val[i]);
    d->gap_before = r->gap_before;
    /* unexplained: the report's gap_after is gap_before (no model is
       proposed); the best gap reached is what its summary and JSON give */
    d->gap_is_best = r->verdict == DIAG_UNEXPLAINED;
    d->gap_after = d->gap_is_best ? r->gap_best : r->gap_after;
    d->nwritten = r->nwritten; /* the gap without the files and with them */
    d->gap_catalogue = r->gap_catalogue;
    d->gap_written = r->verdict == DIAG_UNEXPLAINED ? r->gap_best : r->gap_after;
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
        const effect_desc *ed = rep_desc(r, k->id);
        if (!ed)
            continue;
        snprintf(v->name, sizeof v->name, "%s", ed->name);
        snprintf(v->predictor, sizeof v->predictor, "%s", diagnose_predictor_name(k->predictor));
        v->written = k->id >= EFF_COUNT;
        v->gap = k->ok ? k->gap : INFINITY;
        v->bic = k->ok ? k->bic : INFINITY;
        size_t m = 0;
        for (int p = 0; p < ed->nparams && m < sizeof v->params; p++)
            m += (size_t)snprintf(v->params + m, sizeof v->params - m, "%s%s=%.3g", p ? " " : "", ed->p[p].name,
                                  k->v[p]);
    }
    /* The report goes on the session, as `mountlab diagnose` stores it. */
    char json[16384];
    if (diagnose_json(r, json, sizeof json) < (int)sizeof json) {
        ml_err e = {0};
        if (shell_add_report(c->sh, sid, "diagnose", json, &e) != ML_OK)
            console_say(c, TUI_WARN, "diagnosis not stored: %s", e.msg);
    }
    /* Curves: the session's points, the model before and the proposed one. */
    free(c->diag.pts);
    c->diag.pts = c->diag.job.pts;
    c->diag.npts = c->diag.job.npts;
    c->diag.job.pts = NULL;
    c->diag.test = c->diag.job.test;
    const double bias = c->diag.job.bias_a, lo = c->diag.job.lo, hi = c->diag.job.hi;
    console_model_curve(&r->p_before, &r->eff_before, c->diag.test, bias, lo, hi, c->diag.f, c->diag.h[0]);
    console_model_curve(&r->p_after, &r->eff_after, c->diag.test, bias, lo, hi, c->diag.f, c->diag.h[1]);
    d->sel = 0;
    console_diag_select(c);
    console_say(c, TUI_OK, "diagnosis of session %lld: %s", sid, d->verdict);
    console_next_take(c, 1); /* the proposal beside it; after an experiment, before and after */
    if (d->next.phase == VIEW_NEXT_DONE)
        console_say(c, TUI_OK, "diagnosis of session %lld after the next experiment: %s (it was %s)", sid,
                    d->verdict, d->next.verdict[0]);
    if (!console_next_after(c))
        rerun_pending(c, sid);
}

/* Ask the shell to adopt the proposed model (a new version, parent: the
 * one in force); its answer comes back through console_diag_stored. */
void console_diag_adopt(console *c)
{
    if (!c->diag.have_rep)
        return;
    ml_err ae = {0};
    if (diagnose_adoptable(&c->diag.rep, &ae) != ML_OK) { /* none: nothing to adopt; unexplained: refused */
        console_say(c, TUI_WARN, "%s", ae.msg);
        return;
    }
    ml_err e = {0};
    if (shell_adopt_diagnosis(c->sh, &c->diag.rep, c->diag.job.session, &e) != ML_OK)
        console_say(c, TUI_ERR, "adopt: %s", e.msg);
    else
        console_say(c, TUI_OK, "adopting the diagnosed model ...");
}

/* The shell's writer answered a report or an adoption. */
void console_diag_stored(console *c, const shell_write *w)
{
    if (w->kind == SHELL_WRITE_REPORT && w->status != ML_OK) {
        console_say(c, TUI_WARN, "diagnosis not stored: %s", w->error);
    } else if (w->kind == SHELL_WRITE_MODEL) {
        if (w->status != ML_OK) {
            console_say(c, TUI_ERR, "adopt: %s", w->error);
            return;
        }
        shell_get_model(c->sh, &c->live.params, &c->live.effects, NULL);
        c->diag.view.adopted = 1;
        console_say(c, TUI_OK, "model version %lld adopted: predictions use it from now on", w->id);
    }
}

/* The selected candidate's curve: the model before with that one effect
 * switched on at its fitted parameters, on the same grid as the others. */
void console_diag_select(console *c)
{
    const diag_report *r = &c->diag.rep;
    size_t i = c->diag.view.sel;
    c->diag.cand_label[0] = 0;
    if (!c->diag.have_rep || i >= (size_t)r->ncand || i >= c->diag.view.ncand)
        return;
    const diag_candidate *k = &r->cand[i];
    const effect_desc *ed = effects_desc(&r->eff_before, k->id);
    if (!k->ok || !ed)
        return;
    effect_set eff = r->eff_before;
    effects_enable(&eff, k->id);
    for (int p = 0; p < ed->nparams; p++)
        eff.v[k->id][p] = k->v[p];
    const struct console_diag_job *j = &c->diag.job;
    console_model_curve(&r->p_before, &eff, c->diag.test, j->bias_a, j->lo, j->hi, c->diag.f, c->diag.h[2]);
    snprintf(c->diag.cand_label, sizeof c->diag.cand_label, "%s", ed->name);
}

/* ---- `:effect FILE`: written effects as candidates ----------------------- */

static void list_files(console *c)
{
    if (!c->diag.nfiles) {
        console_say(c, TUI_OK, "effect: no file loaded (:effect FILE tries one in the diagnosis)");
        return;
    }
    char b[ML_ERR_MSG];
    size_t n = 0;
    b[0] = 0;
    for (int i = 0; i < c->diag.nfiles && n < sizeof b; i++)
        n += (size_t)snprintf(b + n, sizeof b - n, "%s%s (%s)", i ? ", " : "", ueff_name(c->diag.files[i].u),
                              c->diag.files[i].path);
    console_say(c, TUI_OK, "effect files tried: %s", b);
}

void console_diag_effect(console *c, const char *arg)
{
    c->page = PAGE_DIAG;
    c->dirty = 1;
    if (!arg[0]) {
        list_files(c);
        return;
    }
    if (!strcmp(arg, "-")) {
        /* The compiled effects stay in the keeper: the report shown and an
         * adopted model may still borrow them. */
        int n = c->diag.nfiles;
        c->diag.nfiles = 0;
        c->diag.rerun = 0; /* a re-run asked for the files is no longer wanted */
        console_say(c, TUI_OK, "effect: %d file%s forgotten; the next diagnosis tries the catalogue alone", n,
                    n == 1 ? "" : "s");
        return;
    }
    /* Compile and check it against the model in force alone: the catalogue
     * and the model's written effects are clashes; a file already in use
     * under the same name is this file again (edited): it is replaced. */
    effect_set eff;
    shell_get_model(c->sh, NULL, &eff, NULL);
    ml_err e = {0};
    int id;
    if (efile_add(&c->diag.written, arg, &eff, &id, &e) != ML_OK) {
        console_say(c, TUI_ERR, "effect refused: %s", e.msg);
        return;
    }
    const ueff *u = effects_user(&eff, id);
    int slot = c->diag.nfiles, inmodel = 0;
    for (int i = 0; i < c->diag.nfiles; i++)
        if (!strcmp(ueff_name(c->diag.files[i].u), ueff_name(u)))
            slot = i;
    for (int j = EFF_COUNT; j < EFF_ALL; j++)
        inmodel += effects_user(&eff, j) != NULL && j != id;
    if (slot == c->diag.nfiles && c->diag.nfiles + inmodel >= EFF_USER_MAX) {
        console_say(c, TUI_ERR,
                    "effect refused: %s: at most %d written effects in one model (%d in use, %d in the "
                    "model in force); :effect - forgets the files",
                    arg, EFF_USER_MAX, c->diag.nfiles, inmodel);
        return;
    }
    int replaced = slot < c->diag.nfiles;
    c->diag.files[slot].u = u;
    snprintf(c->diag.files[slot].path, sizeof c->diag.files[slot].path, "%s", arg);
    if (!replaced)
        c->diag.nfiles++;
    long long sid = c->diag.view.session_id;
    if (c->diag.job.running) {
        c->diag.rerun = 1;
        console_say(c, TUI_OK, "effect %s %s from %s: the diagnosis re-runs with it once the one running is done",
                    ueff_name(u), replaced ? "reloaded" : "loaded", arg);
        return;
    }
    console_diag_start(c, sid);
    if (c->diag.job.running)
        console_say(c, TUI_OK, "effect %s %s from %s: diagnosing session %lld again with it ...", ueff_name(u),
                    replaced ? "reloaded" : "loaded", arg, c->diag.job.session);
}
