/*
 * store_records.c - the store's records beside the samples (see store.h):
 * session listings and details for review, per-step results, events, model
 * versions and reports.  All small rows; simple statements, prepared per
 * call.
 */
#include "db/store.h"

#include <math.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "db/store_impl.h"

/* ---- listing ----------------------------------------------------------- */

#define SESSION_COLS                                                                              \
    "s.id, s.started, strftime('%Y-%m-%dT%H:%M:%SZ', s.started, 'unixepoch'),"                    \
    " coalesce(s.ended, 0), s.operator, s.note,"                                                  \
    " (SELECT group_concat(test) FROM (SELECT test FROM runs WHERE session_id = s.id"             \
    "   GROUP BY test ORDER BY min(run_no))),"                                                    \
    " (SELECT count(*) FROM runs WHERE session_id = s.id),"                                       \
    " (SELECT count(*) FROM steps JOIN runs r ON steps.run_id = r.id WHERE r.session_id = s.id)," \
    " (SELECT coalesce(sum(c.n), 0) FROM samples c JOIN steps p ON c.step_id = p.id"              \
    "   JOIN runs r ON p.run_id = r.id WHERE r.session_id = s.id),"                               \
    " coalesce(s.rig_id, 0), coalesce(s.model_id, 0)"

static void read_session(sqlite3_stmt *q, store_session *o)
{
    memset(o, 0, sizeof *o);
    o->id = sqlite3_column_int64(q, 0);
    o->started = sqlite3_column_int64(q, 1);
    store_copy_col(o->started_iso, sizeof o->started_iso, q, 2);
    o->ended = sqlite3_column_int64(q, 3);
    store_copy_col(o->operator_, sizeof o->operator_, q, 4);
    store_copy_col(o->note, sizeof o->note, q, 5);
    store_copy_col(o->tests, sizeof o->tests, q, 6);
    o->nruns = sqlite3_column_int(q, 7);
    o->nsteps = (size_t)sqlite3_column_int64(q, 8);
    o->nsamples = (size_t)sqlite3_column_int64(q, 9);
    o->rig_id = sqlite3_column_int64(q, 10);
    o->model_id = sqlite3_column_int64(q, 11);
}

ml_status store_list_sessions(store *st, const store_filter *f, store_session **out, size_t *n, ml_err *e)
{
    static const store_filter all = {0};
    if (!f)
        f = &all;
    *out = NULL;
    *n = 0;
    sqlite3_stmt *q;
    if (store_prep(st,
                   "SELECT " SESSION_COLS " FROM sessions s"
                   " WHERE (?1 = 0 OR s.started >= ?1) AND (?2 = 0 OR s.started < ?2)"
                   " AND (?3 IS NULL OR s.operator = ?3)"
                   " AND (?4 IS NULL OR EXISTS (SELECT 1 FROM runs WHERE session_id = s.id AND test = ?4))"
                   " AND (?5 IS NULL OR instr(lower(s.note), lower(?5)) > 0"
                   "  OR instr(lower(s.meta), lower(?5)) > 0"
                   "  OR EXISTS (SELECT 1 FROM events WHERE session_id = s.id"
                   "   AND instr(lower(text), lower(?5)) > 0))"
                   " ORDER BY s.started, s.id",
                   &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, f->since);
    sqlite3_bind_int64(q, 2, f->until);
    store_bind_text(q, 3, f->operator_);
    store_bind_text(q, 4, f->test);
    store_bind_text(q, 5, f->search && *f->search ? f->search : NULL);
    size_t cap = 0;
    int rc;
    ml_status s = ML_OK;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        if (*n == cap) {
            size_t ncap = cap ? 2 * cap : 16;
            store_session *p = realloc(*out, ncap * sizeof *p);
            if (!p) {
                s = ml_err_set(e, ML_ENOMEM, "list sessions: out of memory");
                break;
            }
            *out = p;
            cap = ncap;
        }
        read_session(q, &(*out)[(*n)++]);
    }
    if (s == ML_OK && rc != SQLITE_DONE)
        s = store_fail_db(st, e, "list sessions");
    sqlite3_finalize(q);
    if (s != ML_OK) {
        free(*out);
        *out = NULL;
        *n = 0;
    }
    return s;
}

ml_status store_set_operator(store *st, int64_t session, const char *name, ml_err *e)
{
    if (!name || !*name)
        return ml_err_set(e, ML_EINVAL, "set operator: no name");
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st, "UPDATE sessions SET operator = substr(?2, 1, 63) WHERE id = ?1", &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        store_bind_text(q, 2, name);
        s = store_done(st, q, "set operator", e);
        if (s == ML_OK && sqlite3_changes(st->db) == 0)
            s = ml_err_set(e, ML_ENOTFOUND, "no session %lld", (long long)session);
        sqlite3_finalize(q);
    }
    if (s == ML_OK) {
        char text[96];
        snprintf(text, sizeof text, "operator: %.63s", name);
        s = store_add_event(st, session, STORE_EV_NOTE, NAN, text, e);
    }
    return store_end_auto(st, began, s, e);
}

ml_status store_add_note(store *st, int64_t session, const char *text, ml_err *e)
{
    if (!text)
        return ml_err_set(e, ML_EINVAL, "add note: no text");
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st,
                   "UPDATE sessions SET note = CASE WHEN note = '' THEN ?2 ELSE note || char(10) || ?2 END"
                   " WHERE id = ?1",
                   &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        store_bind_text(q, 2, text);
        s = store_done(st, q, "add note", e);
        if (s == ML_OK && sqlite3_changes(st->db) == 0)
            s = ml_err_set(e, ML_ENOTFOUND, "no session %lld", (long long)session);
        sqlite3_finalize(q);
    }
    if (s == ML_OK)
        s = store_add_event(st, session, STORE_EV_NOTE, NAN, text, e);
    return store_end_auto(st, began, s, e);
}

/* ---- results ----------------------------------------------------------- */

enum { FIT_DOUBLES = 3 + 3 * SINE_MAX_HARM + 2, FITS_BYTES = 3 * FIT_DOUBLES * 8 };

static void fit_pack(const sine_fit *f, unsigned char *p)
{
    double v[FIT_DOUBLES];
    int k = 0;
    v[k++] = f->nharm;
    v[k++] = f->offset;
    for (int h = 0; h < SINE_MAX_HARM; h++)
        v[k++] = creal(f->ph[h]);
    for (int h = 0; h < SINE_MAX_HARM; h++)
        v[k++] = cimag(f->ph[h]);
    for (int h = 0; h < SINE_MAX_HARM; h++)
        v[k++] = f->se[h];
    v[k++] = f->sigma;
    v[k++] = f->thd;
    v[k++] = (double)f->n;
    for (int i = 0; i < FIT_DOUBLES; i++) {
        uint64_t u;
        memcpy(&u, &v[i], 8);
        store_put_le(p + 8 * i, u, 8);
    }
}

static void fit_unpack(const unsigned char *p, sine_fit *f)
{
    double v[FIT_DOUBLES];
    for (int i = 0; i < FIT_DOUBLES; i++) {
        uint64_t u = store_get_le(p + 8 * i, 8);
        memcpy(&v[i], &u, 8);
    }
    int k = 0;
    memset(f, 0, sizeof *f);
    f->nharm = (int)v[k++];
    f->offset = v[k++];
    for (int h = 0; h < SINE_MAX_HARM; h++)
        f->ph[h] = v[k + h] + I * v[k + SINE_MAX_HARM + h];
    k += 2 * SINE_MAX_HARM;
    for (int h = 0; h < SINE_MAX_HARM; h++)
        f->se[h] = v[k++];
    f->sigma = v[k++];
    f->thd = v[k++];
    f->n = (size_t)v[k++];
}

ml_status store_put_result(store *st, int64_t step, const store_result *r, ml_err *e)
{
    unsigned char fits[FITS_BYTES];
    fit_pack(&r->current, fits);
    fit_pack(&r->disp, fits + FITS_BYTES / 3);
    fit_pack(&r->force, fits + 2 * FITS_BYTES / 3);
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st,
                   "INSERT OR REPLACE INTO results(step_id, tf_re, tf_im, tf_se, derived, nharm,"
                   " fits, computed, thd, law_re, law_im, zeta_re, zeta_im, zeta_model_re, zeta_model_im)"
                   " VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)",
                   &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, step);
        sqlite3_bind_double(q, 2, creal(r->tf));
        sqlite3_bind_double(q, 3, cimag(r->tf));
        sqlite3_bind_double(q, 4, r->tf_se);
        sqlite3_bind_double(q, 5, r->derived);
        sqlite3_bind_int(q, 6, r->force.nharm);
        sqlite3_bind_blob(q, 7, fits, sizeof fits, SQLITE_STATIC);
        sqlite3_bind_int64(q, 8, (int64_t)store_now());
        if (isfinite(r->thd))
            sqlite3_bind_double(q, 9, r->thd);
        else
            sqlite3_bind_null(q, 9);
        if (r->has_law) { /* NULL otherwise, and for anything not finite */
            const double v[6] = {creal(r->law),  cimag(r->law),        creal(r->zeta),
                                 cimag(r->zeta), creal(r->zeta_model), cimag(r->zeta_model)};
            for (int k = 0; k < 6; k++)
                if (isfinite(v[k]))
                    sqlite3_bind_double(q, 10 + k, v[k]);
        }
        s = store_done(st, q, "store result", e);
        if (s == ML_EDB && sqlite3_extended_errcode(st->db) == SQLITE_CONSTRAINT_FOREIGNKEY)
            s = ml_err_set(e, ML_ENOTFOUND, "store result: no step %lld", (long long)step);
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

/* Columns tf_re, tf_im, tf_se, derived, fits, thd starting at col. */
static int read_result(sqlite3_stmt *q, int col, store_result *r)
{
    memset(r, 0, sizeof *r);
    if (sqlite3_column_type(q, col) == SQLITE_NULL || sqlite3_column_bytes(q, col + 4) != FITS_BYTES)
        return 0;
    r->tf = sqlite3_column_double(q, col) + I * sqlite3_column_double(q, col + 1);
    r->tf_se = sqlite3_column_double(q, col + 2);
    r->derived = sqlite3_column_double(q, col + 3);
    r->thd = sqlite3_column_type(q, col + 5) == SQLITE_NULL ? NAN : sqlite3_column_double(q, col + 5);
    if (sqlite3_column_type(q, col + 6) != SQLITE_NULL) { /* the law columns follow the THD */
        r->has_law = 1;
        r->law = sqlite3_column_double(q, col + 6) + I * sqlite3_column_double(q, col + 7);
        r->zeta = sqlite3_column_double(q, col + 8) + I * sqlite3_column_double(q, col + 9);
        r->zeta_model = sqlite3_column_double(q, col + 10) + I * sqlite3_column_double(q, col + 11);
    }
    const unsigned char *p = sqlite3_column_blob(q, col + 4);
    fit_unpack(p, &r->current);
    fit_unpack(p + FITS_BYTES / 3, &r->disp);
    fit_unpack(p + 2 * FITS_BYTES / 3, &r->force);
    return 1;
}

ml_status store_get_result(store *st, int64_t step, store_result *r, ml_err *e)
{
    sqlite3_stmt *q;
    if (store_prep(st,
                   "SELECT tf_re, tf_im, tf_se, derived, fits, thd, law_re, law_im, zeta_re, zeta_im,"
                   " zeta_model_re, zeta_model_im FROM results WHERE step_id = ?1",
                   &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, step);
    int rc = sqlite3_step(q);
    ml_status s = ML_OK;
    if (rc == SQLITE_ROW) {
        if (!read_result(q, 0, r))
            s = ml_err_set(e, ML_EDB, "step %lld: corrupt result", (long long)step);
    } else {
        s = rc == SQLITE_DONE ? ml_err_set(e, ML_ENOTFOUND, "step %lld has no result", (long long)step)
                              : store_fail_db(st, e, "read result");
    }
    sqlite3_finalize(q);
    return s;
}

/* ---- detail ------------------------------------------------------------ */

static ml_status load_steps(store *st, store_run_info *r, ml_err *e)
{
    sqlite3_stmt *q;
    if (store_prep(
            st,
            "SELECT p.id, p.step_no, p.freq_hz, p.bias_a, p.osc_a, p.disp_amp_mm,"
            " coalesce(p.t0, 'nan'), coalesce(p.t1, 'nan'),"
            " (SELECT coalesce(sum(n), 0) FROM samples WHERE step_id = p.id),"
            " x.tf_re, x.tf_im, x.tf_se, x.derived, x.fits, x.thd, x.law_re, x.law_im, x.zeta_re, x.zeta_im,"
            " x.zeta_model_re, x.zeta_model_im, p.force_amp_n"
            " FROM steps p LEFT JOIN results x ON x.step_id = p.id"
            " WHERE p.run_id = ?1 ORDER BY p.step_no, p.id",
            &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, r->id);
    size_t cap = 0;
    int rc;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        if (r->nsteps == cap) {
            cap = cap ? 2 * cap : 16;
            store_step_info *p = realloc(r->steps, cap * sizeof *p);
            if (!p) {
                sqlite3_finalize(q);
                return ml_err_set(e, ML_ENOMEM, "session detail: out of memory");
            }
            r->steps = p;
        }
        store_step_info *s = &r->steps[r->nsteps++];
        s->id = sqlite3_column_int64(q, 0);
        s->step_no = sqlite3_column_int(q, 1);
        s->freq_hz = sqlite3_column_double(q, 2);
        s->bias_a = sqlite3_column_double(q, 3);
        s->osc_a = sqlite3_column_double(q, 4);
        s->disp_amp_mm = sqlite3_column_double(q, 5);
        s->force_amp_n = sqlite3_column_double(q, 21);
        s->t0 = sqlite3_column_type(q, 6) == SQLITE_FLOAT ? sqlite3_column_double(q, 6) : NAN;
        s->t1 = sqlite3_column_type(q, 7) == SQLITE_FLOAT ? sqlite3_column_double(q, 7) : NAN;
        s->nsamples = (size_t)sqlite3_column_int64(q, 8);
        s->has_result = read_result(q, 9, &s->result);
    }
    sqlite3_finalize(q);
    return rc == SQLITE_DONE ? ML_OK : store_fail_db(st, e, "session detail");
}

static ml_status read_effects(store *st, int64_t mid, const char *ef, effect_set *eff, ueffs *w, ml_err *e);

static ml_status load_detail(store *st, int64_t session, store_detail **out, ml_err *e)
{
    *out = NULL;
    store_detail *d = calloc(1, sizeof *d);
    if (!d)
        return ml_err_set(e, ML_ENOMEM, "session detail: out of memory");
    sqlite3_stmt *q;
    ml_status s = store_prep(st,
                             "SELECT " SESSION_COLS ", s.note, s.sample_rate_hz, s.params, s.effects"
                             " FROM sessions s WHERE s.id = ?1",
                             &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        int rc = sqlite3_step(q);
        if (rc == SQLITE_ROW) {
            read_session(q, &d->s);
            d->notes = strdup((const char *)sqlite3_column_text(q, 12));
            d->sample_rate_hz = sqlite3_column_double(q, 13);
            d->params = params_nominal();
            d->effects = effects_none();
            if (sqlite3_column_type(q, 14) != SQLITE_NULL) {
                d->has_params = store_params_from_json((const char *)sqlite3_column_text(q, 14), &d->params) == 0;
                /* the written effects in force are the session's model version's */
                s = read_effects(st, d->s.model_id, (const char *)sqlite3_column_text(q, 15), &d->effects,
                                 &d->written, e);
            }
            if (!d->notes)
                s = ml_err_set(e, ML_ENOMEM, "session detail: out of memory");
        } else {
            s = rc == SQLITE_DONE ? ml_err_set(e, ML_ENOTFOUND, "no session %lld", (long long)session)
                                  : store_fail_db(st, e, "session detail");
        }
        sqlite3_finalize(q);
    }
    if (s == ML_OK)
        s = store_prep(st,
                       "SELECT id, run_no, test, plan, coalesce(started, 0),"
                       " coalesce(strftime('%Y-%m-%dT%H:%M:%SZ', started, 'unixepoch'), ''),"
                       " coalesce(rig_id, 0), appended FROM runs WHERE session_id = ?1"
                       " ORDER BY run_no, id",
                       &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        size_t cap = 0;
        int rc;
        while (s == ML_OK && (rc = sqlite3_step(q)) == SQLITE_ROW) {
            if (d->nruns == cap) {
                cap = cap ? 2 * cap : 8;
                store_run_info *p = realloc(d->runs, cap * sizeof *p);
                if (!p) {
                    s = ml_err_set(e, ML_ENOMEM, "session detail: out of memory");
                    break;
                }
                d->runs = p;
            }
            store_run_info *r = &d->runs[d->nruns++];
            memset(r, 0, sizeof *r);
            r->id = sqlite3_column_int64(q, 0);
            r->run_no = sqlite3_column_int(q, 1);
            int t = mount_test_parse((const char *)sqlite3_column_text(q, 2), 0);
            r->test = t < 0 ? TEST_STIFFNESS : (mount_test)t;
            store_copy_col(r->plan, sizeof r->plan, q, 3);
            r->started = sqlite3_column_int64(q, 4);
            store_copy_col(r->started_iso, sizeof r->started_iso, q, 5);
            r->rig_id = sqlite3_column_int64(q, 6);
            r->appended = sqlite3_column_int(q, 7);
            s = load_steps(st, r, e);
        }
        sqlite3_finalize(q);
    }
    if (s != ML_OK) {
        store_detail_free(d);
        return s;
    }
    *out = d;
    return ML_OK;
}

ml_status store_get_detail(store *st, int64_t session, store_detail **out, ml_err *e)
{
    int snap = !st->in_tx;
    if (snap && store_exec(st, "BEGIN", e) != ML_OK)
        return ML_EDB;
    ml_status s = load_detail(st, session, out, e);
    if (snap)
        sqlite3_exec(st->db, "COMMIT", NULL, NULL, NULL);
    return s;
}

ml_status store_get_pair(store *st, int64_t a, int64_t b, store_detail **da, store_detail **db, ml_err *e)
{
    *da = *db = NULL;
    int snap = !st->in_tx;
    if (snap && store_exec(st, "BEGIN", e) != ML_OK)
        return ML_EDB;
    ml_status s = load_detail(st, a, da, e);
    if (s == ML_OK && (s = load_detail(st, b, db, e)) != ML_OK) {
        store_detail_free(*da);
        *da = NULL;
    }
    if (snap)
        sqlite3_exec(st->db, "COMMIT", NULL, NULL, NULL);
    return s;
}

void store_detail_free(store_detail *d)
{
    if (!d)
        return;
    for (size_t i = 0; i < d->nruns; i++)
        free(d->runs[i].steps);
    free(d->runs);
    free(d->notes);
    ueffs_free(&d->written);
    free(d);
}

/* ---- events ------------------------------------------------------------ */

static const char *const event_names[STORE_EV_COUNT] = {"note", "limit", "fault", "link", "info"};

const char *store_event_name(store_event_kind k)
{
    return (int)k >= 0 && k < STORE_EV_COUNT ? event_names[k] : "?";
}

ml_status store_add_event(store *st, int64_t session, store_event_kind kind, double t_s, const char *text,
                          ml_err *e)
{
    if ((int)kind < 0 || kind >= STORE_EV_COUNT)
        return ml_err_set(e, ML_EINVAL, "add event: unknown kind %d", (int)kind);
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st, "INSERT INTO events(session_id, at, t_s, kind, text) VALUES(?1, ?2, ?3, ?4, ?5)", &q, e);
    if (s == ML_OK) {
        if (session)
            sqlite3_bind_int64(q, 1, session);
        sqlite3_bind_double(q, 2, floor(store_now() * 1e3) / 1e3);
        if (isfinite(t_s))
            sqlite3_bind_double(q, 3, t_s);
        store_bind_text(q, 4, event_names[kind]);
        store_bind_text(q, 5, text ? text : "");
        s = store_done(st, q, "add event", e);
        if (s == ML_EDB && sqlite3_extended_errcode(st->db) == SQLITE_CONSTRAINT_FOREIGNKEY)
            s = ml_err_set(e, ML_ENOTFOUND, "add event: no session %lld", (long long)session);
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

ml_status store_list_events(store *st, int64_t session, store_event **out, size_t *n, ml_err *e)
{
    *out = NULL;
    *n = 0;
    sqlite3_stmt *q;
    if (store_prep(st,
                   "SELECT id, at, coalesce(t_s, 'nan'), kind, text FROM events"
                   " WHERE session_id IS ?1 ORDER BY at, id",
                   &q, e) != ML_OK)
        return ML_EDB;
    if (session)
        sqlite3_bind_int64(q, 1, session);
    size_t cap = 0;
    int rc;
    ml_status s = ML_OK;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        if (*n == cap) {
            cap = cap ? 2 * cap : 16;
            store_event *p = realloc(*out, cap * sizeof *p);
            if (!p) {
                s = ml_err_set(e, ML_ENOMEM, "list events: out of memory");
                break;
            }
            *out = p;
        }
        store_event *v = &(*out)[(*n)++];
        v->id = sqlite3_column_int64(q, 0);
        v->at = sqlite3_column_double(q, 1);
        v->t_s = sqlite3_column_type(q, 2) == SQLITE_FLOAT ? sqlite3_column_double(q, 2) : NAN;
        v->kind = STORE_EV_INFO;
        const char *k = (const char *)sqlite3_column_text(q, 3);
        for (int i = 0; k && i < STORE_EV_COUNT; i++)
            if (strcmp(k, event_names[i]) == 0)
                v->kind = (store_event_kind)i;
        store_copy_col(v->text, sizeof v->text, q, 4);
    }
    if (s == ML_OK && rc != SQLITE_DONE)
        s = store_fail_db(st, e, "list events");
    sqlite3_finalize(q);
    if (s != ML_OK) {
        free(*out);
        *out = NULL;
        *n = 0;
    }
    return s;
}

/* ---- models ------------------------------------------------------------ */

/* The texts of eff's written effects switched on, as version mid's. */
static ml_status add_written(store *st, int64_t mid, const effect_set *eff, ml_err *e)
{
    ml_status s = ML_OK;
    for (int j = 0; s == ML_OK && j < EFF_USER_MAX; j++) {
        const ueff *u = eff->user[j];
        if (!u || !effects_is_on(eff, (effect_id)(EFF_COUNT + j)))
            continue;
        sqlite3_stmt *q;
        s = store_prep(st, "INSERT INTO model_effects(model_id, name, file, text) VALUES(?1, ?2, ?3, ?4)", &q, e);
        if (s != ML_OK)
            break;
        sqlite3_bind_int64(q, 1, mid);
        store_bind_text(q, 2, ueff_name(u));
        store_bind_text(q, 3, ueff_file(u));
        store_bind_text(q, 4, ueff_text(u));
        s = store_done(st, q, "add model: its written effects", e);
        sqlite3_finalize(q);
    }
    return s;
}

/* Version mid's written effects, compiled into w and registered on eff
 * (switched off: its effects text switches them on). */
static ml_status load_written(store *st, int64_t mid, effect_set *eff, ueffs *w, ml_err *e)
{
    sqlite3_stmt *q;
    if (store_prep(st, "SELECT name, file, text FROM model_effects WHERE model_id = ?1 ORDER BY rowid", &q, e) !=
        ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, mid);
    ml_status s = ML_OK;
    int rc;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        const char *name = (const char *)sqlite3_column_text(q, 0),
                   *file = (const char *)sqlite3_column_text(q, 1);
        const char *text = (const char *)sqlite3_column_text(q, 2);
        size_t len = (size_t)sqlite3_column_bytes(q, 2);
        if (!w) {
            s = ml_err_set(e, ML_EINVAL,
                           "model version %lld uses the written effect %s (%s): its reader keeps none",
                           (long long)mid, name ? name : "?", file ? file : "?");
            break;
        }
        ml_err ce = {0};
        int id;
        if (ueffs_add_text(w, file ? file : "(stored)", text ? text : "", text ? len : 0, eff, &id, &ce) !=
            ML_OK) {
            s = ml_err_set(e, ML_EDB, "model version %lld: its written effect %s: %s", (long long)mid,
                           name ? name : "?", ce.msg);
            break;
        }
    }
    if (s == ML_OK && rc != SQLITE_DONE)
        s = store_fail_db(st, e, "read written effects");
    sqlite3_finalize(q);
    return s;
}

/* Version mid's effects text ef (effects_format) into *eff, its written
 * effects compiled into w first.  ef NULL: none. */
static ml_status read_effects(store *st, int64_t mid, const char *ef, effect_set *eff, ueffs *w, ml_err *e)
{
    *eff = effects_none();
    ml_status s = mid ? load_written(st, mid, eff, w, e) : ML_OK;
    ml_err pe = {0};
    if (s == ML_OK && ef && effects_parse_list(eff, ef, &pe) != ML_OK)
        s = ml_err_set(e, ML_EDB, "model version %lld: its stored effects '%.200s': %s", (long long)mid, ef,
                       pe.msg);
    return s;
}

ml_status store_add_model(store *st, int64_t parent, const mount_params *p, const effect_set *eff,
                          const char *origin, int64_t session, int64_t *id, ml_err *e)
{
    if (!p)
        return ml_err_set(e, ML_EINVAL, "add model: no parameters");
    char params[PARAM_COUNT * 48 + 4], effects[2048] = "";
    store_params_json(p, params, sizeof params);
    if (eff)
        effects_format(eff, effects, sizeof effects);
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st,
                   "INSERT INTO models(parent_id, created, origin, session_id, params, effects)"
                   " VALUES(?1, ?2, ?3, ?4, ?5, ?6)",
                   &q, e);
    if (s == ML_OK) {
        if (parent)
            sqlite3_bind_int64(q, 1, parent);
        sqlite3_bind_int64(q, 2, (int64_t)store_now());
        store_bind_text(q, 3, origin ? origin : "");
        if (session)
            sqlite3_bind_int64(q, 4, session);
        store_bind_text(q, 5, params);
        store_bind_text(q, 6, effects);
        s = store_done(st, q, "add model", e);
        if (s == ML_EDB && sqlite3_extended_errcode(st->db) == SQLITE_CONSTRAINT_FOREIGNKEY)
            s = ml_err_set(e, ML_ENOTFOUND, "add model: no parent model %lld or session %lld", (long long)parent,
                           (long long)session);
        int64_t mid = sqlite3_last_insert_rowid(st->db);
        if (s == ML_OK && id)
            *id = mid;
        sqlite3_finalize(q);
        if (s == ML_OK && eff)
            s = add_written(st, mid, eff, e);
    }
    return store_end_auto(st, began, s, e);
}

ml_status store_adopt_model(store *st, int64_t id, ml_err *e)
{
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st, "SELECT 1 FROM models WHERE id = ?1", &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, id);
        if (sqlite3_step(q) != SQLITE_ROW)
            s = ml_err_set(e, ML_ENOTFOUND, "no model version %lld", (long long)id);
        sqlite3_finalize(q);
    }
    if (s == ML_OK)
        s = store_exec(st, "UPDATE models SET adopted = 0 WHERE adopted = 1", e);
    if (s == ML_OK && (s = store_prep(st, "UPDATE models SET adopted = 1 WHERE id = ?1", &q, e)) == ML_OK) {
        sqlite3_bind_int64(q, 1, id);
        s = store_done(st, q, "adopt model", e);
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

#define MODEL_COLS "id, coalesce(parent_id, 0), coalesce(session_id, 0), created, origin, adopted, params, effects"

static ml_status read_model(store *st, sqlite3_stmt *q, store_model *m, int with_effects, ueffs *w, ml_err *e)
{
    memset(m, 0, sizeof *m);
    m->id = sqlite3_column_int64(q, 0);
    m->parent = sqlite3_column_int64(q, 1);
    m->session = sqlite3_column_int64(q, 2);
    m->created = sqlite3_column_int64(q, 3);
    store_copy_col(m->origin, sizeof m->origin, q, 4);
    m->adopted = sqlite3_column_int(q, 5);
    store_params_from_json((const char *)sqlite3_column_text(q, 6), &m->params);
    m->effects = effects_none();
    if (!with_effects)
        return ML_OK;
    return read_effects(st, m->id, (const char *)sqlite3_column_text(q, 7), &m->effects, w, e);
}

static ml_status one_model(store *st, const char *where, int64_t id, store_model *m, int *found, int with_effects,
                           ueffs *w, ml_err *e)
{
    char sql[256];
    snprintf(sql, sizeof sql, "SELECT " MODEL_COLS " FROM models WHERE %s", where);
    sqlite3_stmt *q;
    if (store_prep(st, sql, &q, e) != ML_OK)
        return ML_EDB;
    if (id)
        sqlite3_bind_int64(q, 1, id);
    int rc = sqlite3_step(q);
    *found = rc == SQLITE_ROW;
    ml_status s = rc == SQLITE_ROW || rc == SQLITE_DONE ? ML_OK : store_fail_db(st, e, "read model");
    if (*found)
        s = read_model(st, q, m, with_effects, w, e);
    sqlite3_finalize(q);
    return s;
}

ml_status store_get_adopted_model(store *st, mount_params *p, effect_set *eff, int64_t *id, ueffs *written,
                                  ml_err *e)
{
    store_model m;
    int found;
    ml_status s = one_model(st, "adopted = 1", 0, &m, &found, eff != NULL, written, e);
    if (s != ML_OK)
        return s;
    if (p)
        *p = found ? m.params : params_nominal();
    if (eff)
        *eff = found ? m.effects : effects_none();
    if (id)
        *id = found ? m.id : 0;
    return ML_OK;
}

ml_status store_get_model(store *st, int64_t id, store_model *out, ueffs *written, ml_err *e)
{
    int found;
    ml_status s = one_model(st, "id = ?1", id ? id : -1, out, &found, written != NULL, written, e);
    if (s == ML_OK && !found)
        s = ml_err_set(e, ML_ENOTFOUND, "no model version %lld", (long long)id);
    return s;
}

ml_status store_list_models(store *st, store_model **out, size_t *n, ueffs *written, ml_err *e)
{
    *out = NULL;
    *n = 0;
    sqlite3_stmt *q;
    if (store_prep(st, "SELECT " MODEL_COLS " FROM models ORDER BY id", &q, e) != ML_OK)
        return ML_EDB;
    size_t cap = 0;
    int rc;
    ml_status s = ML_OK;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        if (*n == cap) {
            cap = cap ? 2 * cap : 8;
            store_model *p = realloc(*out, cap * sizeof *p);
            if (!p) {
                s = ml_err_set(e, ML_ENOMEM, "list models: out of memory");
                break;
            }
            *out = p;
        }
        if ((s = read_model(st, q, &(*out)[(*n)++], written != NULL, written, e)) != ML_OK)
            break;
    }
    if (s == ML_OK && rc != SQLITE_DONE)
        s = store_fail_db(st, e, "list models");
    sqlite3_finalize(q);
    if (s != ML_OK) {
        free(*out);
        *out = NULL;
        *n = 0;
    }
    return s;
}

/* ---- reports ----------------------------------------------------------- */

ml_status store_add_report(store *st, int64_t session, const char *kind, const char *json, ml_err *e)
{
    if (!kind || !json)
        return ml_err_set(e, ML_EINVAL, "add report: no kind or body");
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st, "INSERT INTO reports(session_id, kind, created, body) VALUES(?1, ?2, ?3, ?4)", &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        store_bind_text(q, 2, kind);
        sqlite3_bind_int64(q, 3, (int64_t)store_now());
        store_bind_text(q, 4, json);
        s = store_done(st, q, "add report", e);
        int x = sqlite3_extended_errcode(st->db);
        if (s == ML_EDB && x == SQLITE_CONSTRAINT_CHECK)
            s = ml_err_set(e, ML_EINVAL, "add report: the %s report is not valid JSON", kind);
        else if (s == ML_EDB && x == SQLITE_CONSTRAINT_FOREIGNKEY)
            s = ml_err_set(e, ML_ENOTFOUND, "add report: no session %lld", (long long)session);
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

ml_status store_get_report(store *st, int64_t session, const char *kind, char **json, ml_err *e)
{
    *json = NULL;
    sqlite3_stmt *q;
    if (store_prep(st,
                   "SELECT body FROM reports WHERE session_id = ?1 AND kind = ?2"
                   " ORDER BY id DESC LIMIT 1",
                   &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, session);
    store_bind_text(q, 2, kind ? kind : "");
    int rc = sqlite3_step(q);
    ml_status s = ML_OK;
    if (rc == SQLITE_ROW) {
        *json = strdup((const char *)sqlite3_column_text(q, 0));
        if (!*json)
            s = ml_err_set(e, ML_ENOMEM, "read report: out of memory");
    } else {
        s = rc == SQLITE_DONE ? ml_err_set(e, ML_ENOTFOUND, "session %lld has no %s report", (long long)session,
                                           kind ? kind : "")
                              : store_fail_db(st, e, "read report");
    }
    sqlite3_finalize(q);
    return s;
}

/* ---- reading stored JSON back (report rendering) ------------------------ */

ml_status store_get_rig(store *st, int64_t rig_id, char name[STORE_TEXT], char **descriptor, ml_err *e)
{
    *descriptor = NULL;
    name[0] = 0;
    sqlite3_stmt *q;
    if (store_prep(st, "SELECT name, descriptor FROM rigs WHERE id = ?1", &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, rig_id);
    int rc = sqlite3_step(q);
    ml_status s = ML_OK;
    if (rc == SQLITE_ROW) {
        store_copy_col(name, STORE_TEXT, q, 0);
        const unsigned char *d = sqlite3_column_text(q, 1);
        *descriptor = strdup(d ? (const char *)d : "{}");
        if (!*descriptor)
            s = ml_err_set(e, ML_ENOMEM, "read rig: out of memory");
    } else {
        s = rc == SQLITE_DONE ? ml_err_set(e, ML_ENOTFOUND, "no rig %lld", (long long)rig_id)
                              : store_fail_db(st, e, "read rig");
    }
    sqlite3_finalize(q);
    return s;
}

void store_json_free(store_json_node *nodes, size_t n)
{
    for (size_t i = 0; nodes && i < n; i++)
        free(nodes[i].text);
    free(nodes);
}

static store_json_type json_type_of(const char *t)
{
    static const char *names[] = {"null", "true", "false", "integer", "real", "text", "array", "object"};
    static const store_json_type types[] = {STORE_JSON_NULL,   STORE_JSON_TRUE,   STORE_JSON_FALSE,
                                            STORE_JSON_NUMBER, STORE_JSON_NUMBER, STORE_JSON_TEXT,
                                            STORE_JSON_ARRAY,  STORE_JSON_OBJECT};
    for (size_t i = 0; t && i < sizeof names / sizeof names[0]; i++)
        if (strcmp(t, names[i]) == 0)
            return types[i];
    return STORE_JSON_NULL;
}

ml_status store_json_tree(store *st, const char *json, store_json_node **out, size_t *n, ml_err *e)
{
    *out = NULL;
    *n = 0;
    sqlite3_stmt *q;
    /* json_tree walks depth first, parents before children, siblings in
     * document order; ids are offsets into the text, so renumber them. */
    if (store_prep(st, "SELECT id, parent, key, type, atom FROM json_tree(?1) ORDER BY id", &q, e) != ML_OK)
        return ML_EDB;
    store_bind_text(q, 1, json);
    size_t cap = 0;
    int rc;
    ml_status s = ML_OK;
    int64_t *ids = NULL;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        if (*n == cap) {
            cap = cap ? 2 * cap : 64;
            store_json_node *p = realloc(*out, cap * sizeof *p);
            int64_t *pi = realloc(ids, cap * sizeof *pi);
            if (pi)
                ids = pi;
            if (p)
                *out = p;
            if (!p || !pi) {
                s = ml_err_set(e, ML_ENOMEM, "read JSON: out of memory");
                break;
            }
        }
        store_json_node *nd = &(*out)[*n];
        memset(nd, 0, sizeof *nd);
        ids[*n] = sqlite3_column_int64(q, 0);
        int64_t parent = sqlite3_column_type(q, 1) == SQLITE_NULL ? -1 : sqlite3_column_int64(q, 1);
        nd->parent = -1;
        for (size_t k = *n; k-- > 0;)
            if (ids[k] == parent) {
                nd->parent = (int)k;
                break;
            }
        if (sqlite3_column_type(q, 2) == SQLITE_INTEGER) {
            nd->index = sqlite3_column_int(q, 2);
        } else {
            nd->index = -1;
            store_copy_col(nd->key, sizeof nd->key, q, 2);
        }
        nd->type = json_type_of((const char *)sqlite3_column_text(q, 3));
        if (nd->type == STORE_JSON_NUMBER)
            nd->num = sqlite3_column_double(q, 4);
        if (nd->type == STORE_JSON_TEXT || nd->type == STORE_JSON_NUMBER) {
            const unsigned char *t = sqlite3_column_text(q, 4);
            nd->text = strdup(t ? (const char *)t : "");
            if (!nd->text) {
                s = ml_err_set(e, ML_ENOMEM, "read JSON: out of memory");
                (*n)++;
                break;
            }
        }
        (*n)++;
    }
    if (s == ML_OK && rc != SQLITE_DONE)
        s = rc == SQLITE_ERROR ? ml_err_set(e, ML_EPARSE, "not valid JSON: %s", sqlite3_errmsg(st->db))
                               : store_fail_db(st, e, "read JSON");
    sqlite3_finalize(q);
    free(ids);
    if (s != ML_OK) {
        store_json_free(*out, *n);
        *out = NULL;
        *n = 0;
    }
    return s;
}
