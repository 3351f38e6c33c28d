/*
 * recorder.c - the window protocol of the live recording (see recorder.h).
 *
 * The in-memory window is five growing arrays (t, i, x, f, accel), of which
 * the first `sent` samples have been handed to the writer; a step "open" in
 * the writer carries its numbers and set-points so that step_done can tell
 * whether the window streamed is the one the engine completed.
 */
#include "app/recorder.h"

#include <stdlib.h>
#include <string.h>

struct recorder {
    ingest *g;              /* not owned; NULL: memory only */
    int accel;              /* the session records accel_ms2 */
    int rec_fe;             /* the session records fe_n */
    int run_open;           /* a run is begun in the writer */
    sweep_setpoints run_sp; /* its set-points (its steps vary freq_hz) */
    int step_open;          /* a step is begun in the writer, not ended: */
    int win_run, win_step;  /*  its numbers and set-points */
    sweep_setpoints win_sp;
    double *t, *i, *x, *f, *a, *fe; /* the window */
    size_t n, cap, sent;
};

static ml_status grow(recorder *r, ml_err *e)
{
    size_t cap = r->cap ? 2 * r->cap : 16384;
    double **arrs[6] = {&r->t, &r->i, &r->x, &r->f, &r->a, &r->fe};
    for (int k = 0; k < 6; k++) {
        double *p = realloc(*arrs[k], cap * sizeof **arrs[k]);
        if (!p)
            return ml_err_set(e, ML_ENOMEM, "out of memory for a step's samples");
        *arrs[k] = p;
    }
    r->cap = cap;
    return ML_OK;
}

recorder *recorder_new(ingest *g, ml_err *e)
{
    recorder *r = calloc(1, sizeof *r);
    if (!r || grow(r, e) != ML_OK) {
        recorder_free(r);
        ml_err_set(e, ML_ENOMEM, "out of memory for the recorder");
        return NULL;
    }
    r->g = g;
    return r;
}

void recorder_free(recorder *r)
{
    if (!r)
        return;
    free(r->t), free(r->i), free(r->x), free(r->f), free(r->a), free(r->fe);
    free(r);
}

void recorder_set_accel(recorder *r, int on) { r->accel = on != 0; }
void recorder_set_fe(recorder *r, int on) { r->rec_fe = on != 0; }

int recorder_step_open(const recorder *r) { return r->step_open; }

ml_status recorder_abort(recorder *r, ml_err *e)
{
    if (!r->step_open)
        return ML_OK;
    r->step_open = 0;
    return ingest_abort_step(r->g, e);
}

/* Begin the writer's step with these numbers and set-points. */
static ml_status open_step(recorder *r, int run_no, int step_no, const sweep_setpoints *sp, ml_err *e)
{
    ml_status st = recorder_abort(r, e);
    if (st == ML_OK)
        st = ingest_begin_step(r->g, step_no, sp->freq_hz, sp->bias_a, sp->osc_a, sp->amp_mm, sp->force_n, e);
    if (st != ML_OK)
        return st;
    r->step_open = 1;
    r->win_run = run_no;
    r->win_step = step_no;
    r->win_sp = *sp;
    r->sent = 0;
    return ML_OK;
}

ml_status recorder_begin_run(recorder *r, int run_no, const sweep_setpoints *sp, const char *plan, ml_err *e)
{
    r->run_sp = *sp;
    r->run_open = 0;
    if (!r->g)
        return ML_OK;
    ml_status st = recorder_abort(r, e); /* none is open between runs; a guard */
    if (st == ML_OK)
        st = ingest_begin_run(r->g, run_no, sp->test, plan, e);
    r->run_open = st == ML_OK;
    return st;
}

ml_status recorder_first_sample(recorder *r, int run_no, int step_no, double freq_hz, ml_err *e)
{
    r->n = 0;
    r->sent = 0;
    if (!r->g || !r->run_open)
        return ML_OK;
    sweep_setpoints sp = r->run_sp;
    sp.freq_hz = freq_hz;
    return open_step(r, run_no, step_no, &sp, e);
}

ml_status recorder_add_sample(recorder *r, const sweep_sample *s, double accel_ms2, ml_err *e)
{
    if (r->n == r->cap && grow(r, e) != ML_OK)
        return ML_ENOMEM;
    r->t[r->n] = s->t;
    r->i[r->n] = s->current_a;
    r->x[r->n] = s->disp_mm;
    r->f[r->n] = s->force_n;
    r->a[r->n] = accel_ms2;
    r->fe[r->n] = s->fe_n;
    r->n++;
    return ML_OK;
}

ml_status recorder_flush(recorder *r, ml_err *e)
{
    if (!r->step_open || r->sent >= r->n)
        return ML_OK;
    size_t k = r->sent, n = r->n - k;
    const double *extra[2];
    int nx = 0;
    if (r->accel)
        extra[nx++] = r->a + k;
    if (r->rec_fe)
        extra[nx++] = r->fe + k;
    ml_status st = ingest_samples(r->g, r->t + k, r->i + k, r->x + k, r->f + k, nx ? extra : NULL, n, e);
    if (st == ML_OK)
        r->sent = r->n;
    return st;
}

recorder_window recorder_get_window(const recorder *r)
{
    return (recorder_window){r->t, r->i, r->x, r->f, r->a, r->fe, r->n};
}

static int same_setpoints(const sweep_setpoints *a, const sweep_setpoints *b)
{
    return a->freq_hz == b->freq_hz && a->bias_a == b->bias_a && a->osc_a == b->osc_a && a->amp_mm == b->amp_mm &&
           a->force_n == b->force_n;
}

ml_status recorder_step_done(recorder *r, int run_no, int step_no, const sweep_setpoints *sp,
                             const store_result *res, ml_err *e)
{
    ml_status st = ML_OK;
    if (r->g && r->run_open) {
        if (!r->step_open || r->win_run != run_no || r->win_step != step_no || !same_setpoints(&r->win_sp, sp))
            st = open_step(r, run_no, step_no, sp, e);
        if (st == ML_OK)
            st = recorder_flush(r, e);
        if (st == ML_OK) {
            r->step_open = 0;
            st = ingest_end_step(r->g, res, e);
        }
    }
    r->n = r->sent = 0;
    return st;
}
