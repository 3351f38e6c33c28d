/*
 * results.c - per-step results of a stored session with the model beside
 * them (see results.h for the contract).  One pass over the session's runs:
 * the stored result or the samples' analysis, then the model at the
 * set-points.
 */
#include "ui/results.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/phasor.h"
#include "core/predict.h"

const char *results_source_name(results_source s)
{
    return s == RESULTS_STORED ? "stored" : s == RESULTS_ANALYSED ? "analysed" : "none";
}

double complex results_model_at(const mount_params *p, const effect_set *eff, mount_test t, double freq_hz,
                                const mount_drive *d)
{
    double complex out = CMPLX(NAN, NAN);
    ml_err e = {0};
    if (!(freq_hz > 0) || predict_response(p, eff, t, freq_hz, d, &out, &e) != ML_OK)
        return CMPLX(NAN, NAN);
    return out;
}

mount_drive results_drive(const results_row *r, double complex h)
{
    int shaker = r->test == TEST_STIFFNESS || r->test == TEST_TUNING, tr = r->test == TEST_TRANSMISSIBILITY;
    mount_drive d = {r->bias_a,
                     tr       ? r->force_n
                     : shaker ? r->amp_mm
                              : r->osc_a,
                     r->test == TEST_TUNING || tr ? h : 0};
    return d;
}

static const ds_run *find_run(const dataset *d, int run_no)
{
    for (size_t i = 0; d && i < d->nruns; i++)
        if (d->runs[i].run_no == run_no)
            return &d->runs[i];
    return NULL;
}

static const ds_step *find_step(const ds_run *r, int step_no)
{
    for (size_t i = 0; r && i < r->nsteps; i++)
        if (r->steps[i].step_no == step_no)
            return &r->steps[i];
    return NULL;
}

/* Everything derived from the measured phasor and its standard error, to
 * first order (docs/analysis.md). */
static void derive(results_row *r)
{
    double complex h = r->meas;
    r->mag = cabs(h);
    r->mag_se = r->se;
    r->phase_deg = carg(h) * 180 / M_PI;
    r->phase_se_deg = r->mag > 0 ? r->se / r->mag * 180 / M_PI : NAN;
    r->k_re = r->k_im = r->loss = r->loss_se = NAN;
    if (r->test == TEST_STIFFNESS || r->test == TEST_TUNING) {
        double kr = creal(h), ki = cimag(h);
        r->k_re = kr;
        r->k_im = ki;
        if (kr != 0) {
            r->loss = ki / kr;
            r->loss_se = r->se * hypot(1 / kr, ki / (kr * kr));
        }
    }
}

static void fill_row(results_table *t, results_row *r, const store_step_info *si, const ds_run *dr,
                     const dataset *d)
{
    r->freq_hz = si->freq_hz;
    r->bias_a = si->bias_a;
    r->osc_a = si->osc_a;
    r->amp_mm = si->disp_amp_mm;
    r->force_n = si->force_amp_n;
    r->nsamples = si->nsamples;
    r->meas = CMPLX(NAN, NAN);
    r->se = r->thd = r->resid = NAN;
    r->source = RESULTS_NONE;
    phasor_step ps;
    ml_err e = {0};
    const ds_step *ds = find_step(dr, si->step_no);
    int analysed = ds && ds->n > 0 && phasor_analyse(d, dr, ds, SINE_MAX_HARM, &ps, &e) == ML_OK;
    if (si->has_result) {
        r->meas = si->result.tf;
        r->se = si->result.tf_se;
        r->source = RESULTS_STORED;
    } else if (analysed) {
        r->meas = ps.h[0].v;
        r->se = ps.h[0].se;
        r->source = RESULTS_ANALYSED;
    }
    if (analysed)
        r->thd = ps.thd;
    else if (si->has_result)
        r->thd = si->result.thd; /* NAN when stored before schema version 4 */
    derive(r);
    mount_drive dv = results_drive(r, analysed ? ps.ctrl.v : 0);
    r->model = results_model_at(&t->params, &t->eff, r->test, r->freq_hz, &dv);
    if (r->source != RESULTS_NONE && isfinite(creal(r->model)))
        r->resid = sqrt(phasor_nres2(r->meas, r->se, r->model));
    r->law = analysed ? ps.ctrl.v : CMPLX(NAN, NAN);
    r->zeta = r->zeta_model = CMPLX(NAN, NAN);
    if (r->test == TEST_TRANSMISSIBILITY && si->has_result && si->result.has_law) {
        /* as recorded: the model's reduction for the law as the rig ran it */
        r->law = si->result.law;
        r->zeta = si->result.zeta;
        r->zeta_model = si->result.zeta_model;
    } else if (r->test == TEST_TRANSMISSIBILITY) {
        mount_drive d0 = results_drive(r, 0);
        double complex tr0 = results_model_at(&t->params, &t->eff, r->test, r->freq_hz, &d0);
        r->zeta = r->meas / tr0;
        r->zeta_model = r->model / tr0;
    }
}

static ml_status choose_model(store *st, results_table *t, ml_err *e)
{
    const store_detail *dt = t->detail;
    if (dt->has_params) {
        t->params = dt->params;
        t->eff = dt->effects;
        t->model_id = dt->s.model_id;
        t->model_source = "recorded with the session";
        return ML_OK;
    }
    if (store_get_adopted_model(st, &t->params, &t->eff, &t->model_id, &t->written, e) != ML_OK)
        return e->code;
    t->model_source = t->model_id ? "adopted version" : "nominal (none adopted)";
    return ML_OK;
}

ml_status results_load(store *st, int64_t session, results_table **out, ml_err *e)
{
    *out = NULL;
    results_table *t = calloc(1, sizeof *t);
    if (!t)
        return ml_err_set(e, ML_ENOMEM, "results: out of memory");
    dataset *d = NULL;
    ml_status s = store_get_detail(st, session, &t->detail, e);
    if (s == ML_OK)
        s = choose_model(st, t, e);
    if (s == ML_OK) {
        for (size_t i = 0; i < t->detail->nruns; i++)
            t->nrows += t->detail->runs[i].nsteps;
        if (t->nrows == 0)
            s = ml_err_set(e, ML_EINVAL, "session %lld has no steps: nothing to report or export",
                           (long long)session);
    }
    if (s == ML_OK)
        s = store_load_session(st, session, &d, e);
    if (s == ML_OK) {
        t->rows = calloc(t->nrows, sizeof *t->rows);
        t->runs = calloc(t->detail->nruns, sizeof *t->runs);
        if (!t->rows || !t->runs)
            s = ml_err_set(e, ML_ENOMEM, "results: out of memory");
    }
    size_t k = 0;
    for (size_t i = 0; s == ML_OK && i < t->detail->nruns; i++) {
        const store_run_info *ri = &t->detail->runs[i];
        if (ri->nsteps == 0)
            continue;
        const ds_run *dr = find_run(d, ri->run_no);
        results_run *run = &t->runs[t->nruns++];
        run->run_no = ri->run_no;
        run->test = ri->test;
        run->first = k;
        run->n = ri->nsteps;
        run->bias_a = ri->steps[0].bias_a;
        run->osc_a = ri->steps[0].osc_a;
        run->amp_mm = ri->steps[0].disp_amp_mm;
        run->force_n = ri->steps[0].force_amp_n;
        snprintf(run->plan, sizeof run->plan, "%s", ri->plan);
        run->appended = ri->appended;
        snprintf(run->started_iso, sizeof run->started_iso, "%s", ri->started_iso);
        run->rig_id = ri->rig_id && ri->rig_id != t->detail->s.rig_id ? ri->rig_id : 0;
        for (size_t j = 0; j < ri->nsteps; j++, k++) {
            results_row *r = &t->rows[k];
            r->run_no = ri->run_no;
            r->step_no = ri->steps[j].step_no;
            r->test = ri->test;
            fill_row(t, r, &ri->steps[j], dr, d);
        }
    }
    ds_free(d);
    if (s != ML_OK) {
        results_free(t);
        return s;
    }
    *out = t;
    return ML_OK;
}

void results_free(results_table *t)
{
    if (!t)
        return;
    store_detail_free(t->detail);
    ueffs_free(&t->written);
    free(t->rows);
    free(t->runs);
    free(t);
}
