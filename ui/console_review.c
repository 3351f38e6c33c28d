/*
 * console_review.c - session review: list, search, open, compare, notes.
 *
 * A read-only connection to the store the shell records in (WAL: review
 * works while a session is being recorded) lists the sessions; opening one
 * reads and, for an import, analyses it on a worker thread with a
 * read-only connection of its own; a note is a request to the shell.
 */
#include <complex.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/diagnose.h"
#include "core/phasor.h"
#include "db/store.h"
#include "ui/console_state.h"

/* ---- review: the store ----------------------------------------------- */

int console_review_store(console *c)
{
    if (c->review.st)
        return 0;
    ml_err e = {0};
    if (store_open(&c->review.st, c->db_path, STORE_READONLY, &e) != ML_OK) {
        snprintf(c->review.error, sizeof c->review.error, "store: %s", e.msg);
        c->review.view.error = c->review.error;
        c->review.st = NULL;
        return -1;
    }
    return 0;
}

void console_review_load(console *c)
{
    c->review.stale = 0;
    if (console_review_store(c) != 0)
        return;
    store_filter f = {.search = c->review.search[0] ? c->review.search : NULL};
    store_session *ss = NULL;
    size_t n = 0;
    ml_err e = {0};
    if (store_list_sessions(c->review.st, &f, &ss, &n, &e) != ML_OK) {
        snprintf(c->review.error, sizeof c->review.error, "store: %s", e.msg);
        c->review.view.error = c->review.error;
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
    free(c->review.sessions);
    c->review.sessions = v;
    c->review.view.s = v;
    c->review.view.n = n;
    c->review.view.error = NULL;
}

/* The model's value beside each point, and the normalised residual. */
static void add_model(view_point *pts, size_t n, const mount_params *p, const effect_set *eff, mount_test t,
                      double bias_a)
{
    mount_drive dr = {.bias_a = bias_a, .amp = 0, .h = 0};
    for (size_t i = 0; i < n; i++) {
        pts[i].model = mount_response(p, eff, t, I * 2 * M_PI * pts[i].freq_hz, &dr);
        pts[i].resid = pts[i].se > 0 ? cabs(pts[i].h - pts[i].model) / pts[i].se : NAN;
        pts[i].has_model = 1;
    }
}

/* "  + NAME (FILE)" for each written effect switched on in eff (the file's
 * last component), into buf. */
static void written_in_force(const effect_set *eff, char *buf, size_t len)
{
    size_t w = 0;
    buf[0] = 0;
    for (int id = EFF_COUNT; id < EFF_ALL && w < len; id++) {
        const ueff *u = effects_user(eff, id);
        if (!u || !effects_is_on(eff, (effect_id)id))
            continue;
        const char *f = strrchr(ueff_file(u), '/');
        w += (size_t)snprintf(buf + w, len - w, "  + %s (%s)", ueff_name(u), f ? f + 1 : ueff_file(u));
    }
}

/* The worker: its own read-only connection, the session (or the pair) and
 * its points; one byte on the pipe wakes the loop.  It touches nothing but
 * c->review.job. */
static void *review_worker(void *arg)
{
    struct console_review_job *j = &((console *)arg)->review.job;
    store *st = NULL;
    store_detail *d[2] = {NULL, NULL};
    long long *ids = j->ids;
    j->st = store_open(&st, j->db_path, STORE_READONLY, &j->e);
    if (j->st == ML_OK)
        j->st = ids[1] > 0 ? store_get_pair(st, ids[0], ids[1], &d[0], &d[1], &j->e)
                           : store_get_detail(st, ids[0], &d[0], &j->e);
    if (j->st == ML_OK) {
        console_run_sel s0 = {.run = j->run, .want = -1, .bias_a = NAN};
        j->npts[0] = console_detail_points(st, d[0], &s0, &j->pts[0]);
        j->test = s0.test;
        j->nruns = s0.nruns;
        j->lo = s0.lo, j->hi = s0.hi;
        j->bias_a = s0.nruns ? s0.bias_a : 1;
        j->p = d[0]->has_params ? d[0]->params : params_nominal();
        j->eff = d[0]->has_params ? d[0]->effects : effects_none();
        ueffs_free(&j->written);    /* the last job's: its finish has drawn with them */
        j->written = d[0]->written; /* j->eff borrows them past the detail's free */
        d[0]->written = (ueffs){0};
        char wr[96] = "";
        written_in_force(&j->eff, wr, sizeof wr);
        add_model(j->pts[0], j->npts[0], &j->p, &j->eff, j->test, j->bias_a);
        snprintf(j->label[0], sizeof j->label[0], "s%lld run %d/%d bias %.3g A", ids[0], s0.run + 1, s0.nruns,
                 s0.bias_a);
        snprintf(j->title, sizeof j->title, "session %lld run %d/%d %s bias %.3g A%s%s%s", ids[0], s0.run + 1,
                 s0.nruns, mount_test_name(s0.test), s0.bias_a, s0.appended[0] ? ", appended " : "", s0.appended,
                 wr);
        if (d[1]) { /* the other session's run of the same test, at the nearest bias */
            console_run_sel s1 = {.run = -1, .want = (int)j->test, .bias_a = j->bias_a};
            j->npts[1] = console_detail_points(st, d[1], &s1, &j->pts[1]);
            if (j->npts[1])
                snprintf(j->label[1], sizeof j->label[1], "s%lld run %d/%d bias %.3g A", ids[1], s1.run + 1,
                         s1.nruns, s1.bias_a);
            else
                snprintf(j->label[1], sizeof j->label[1], "s%lld: no %s run", ids[1], mount_test_name(j->test));
        }
        j->notes = d[0]->notes ? strdup(d[0]->notes) : NULL;
    }
    store_detail_free(d[0]);
    store_detail_free(d[1]);
    store_close(st);
    char b = 'r';
    if (write(j->pipe[1], &b, 1) < 0) {
        /* the loop also polls job.running; nothing else to do */
    }
    return NULL;
}

/* Open session open_id (slot 0) and, if another is marked, overlay it
 * (slot 1): on the worker; console_review_finish shows it. */
void console_review_open(console *c)
{
    if (console_review_store(c) != 0 || c->review.view.open_id <= 0)
        return;
    if (c->review.job.running) { /* the newest request wins, once this one is done */
        c->review.reopen = 1;
        return;
    }
    c->review.reopen = 0;
    const view_review *v = &c->review.view;
    long long ids[2] = {v->open_id, v->mark_id != v->open_id ? v->mark_id : 0};
    memset(&c->review.job.e, 0, sizeof c->review.job.e);
    c->review.job.ids[0] = ids[0];
    c->review.job.ids[1] = ids[1];
    c->review.job.run = c->review.run;
    c->review.job.pts[0] = c->review.job.pts[1] = NULL;
    c->review.job.npts[0] = c->review.job.npts[1] = 0;
    c->review.job.notes = NULL;
    snprintf(c->review.job.db_path, sizeof c->review.job.db_path, "%s", c->db_path);
    if (pthread_create(&c->review.job.th, NULL, review_worker, c) != 0) {
        console_say(c, TUI_ERR, "open session %lld: cannot start a worker thread", ids[0]);
        return;
    }
    c->review.job.running = 1;
}

void console_review_finish(console *c)
{
    char b[8];
    if (read(c->review.job.pipe[0], b, sizeof b) <= 0 || !c->review.job.running)
        return;
    pthread_join(c->review.job.th, NULL);
    c->review.job.running = 0;
    c->dirty = 1;
    for (int k = 0; k < 2; k++) {
        free(c->review.pts[k]);
        c->review.pts[k] = c->review.job.pts[k];
        c->review.npts[k] = c->review.job.npts[k];
        c->review.job.pts[k] = NULL;
    }
    free(c->review.notes);
    c->review.notes = c->review.job.notes;
    c->review.job.notes = NULL;
    c->review.view.notes = c->review.notes;
    long long *ids = c->review.job.ids;
    if (c->review.job.st != ML_OK) {
        console_say(c, TUI_ERR, "open session %lld: %s", ids[0], c->review.job.e.msg);
    } else {
        c->review.test = c->review.job.test;
        c->review.nruns = c->review.job.nruns;
        /* alone: the title says which run, the legend "measured"; compared:
         * each legend says its session's run and bias */
        snprintf(c->review.label[0], sizeof c->review.label[0], "%s",
                 ids[1] > 0 ? c->review.job.label[0] : "measured");
        snprintf(c->review.label[1], sizeof c->review.label[1], "%s", ids[1] > 0 ? c->review.job.label[1] : "");
        /* The model in force when it was recorded, over the measured range. */
        const struct console_review_job *j = &c->review.job;
        console_model_curve(&j->p, &j->eff, c->review.test, j->bias_a, j->lo, j->hi, c->review.model_f,
                            c->review.model_h);
        snprintf(c->review.title, sizeof c->review.title, "%s%s", c->review.job.title, ids[1] > 0 ? " vs" : "");
    }
    if (c->review.reopen)
        console_review_open(c);
}

/* A note on the selected session: a request to the shell, whose writer
 * stores it; console_diag_stored hears the answer. */
void console_review_note(console *c, const char *text)
{
    if (!c->review.view.n || !*text)
        return;
    ml_err e = {0};
    long long id = c->review.view.s[c->review.view.sel].id;
    if (shell_add_note(c->sh, id, text, &e) != ML_OK)
        console_say(c, TUI_ERR, "note: %s", e.msg);
}
