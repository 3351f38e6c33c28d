/*
 * diagnose.c - gap, refit, the search over the catalogue, verdict
 * (effects.md; docs/diagnose.md).  The words (where, residual descriptions,
 * summaries, JSON) are in diagnose_text.c.
 *
 * The data are analysed once (diagnose_prepare: a phasor_step per step, its
 * harmonics rotated to the input's phase so they compare with predict.h's;
 * the samples searched for a fixed-frequency line first, core/interfere);
 * everything after is model evaluation on those numbers.  The closed forms
 * cost a microsecond a step, the balance tens, the end stop's time
 * integration about a millisecond.
 *
 * Residual components: Re and Im of (measured - predicted)/se for the
 * fundamental and harmonics 2..5 of every step; their sum of squares is a
 * chi-square (BIC, fits).  The reported gap is sqrt(sum |d|^2/(2 se^2) / m)
 * over the fundamentals and the harmonics the data resolve (a fixed set per
 * session, so gaps of different models compare).
 *
 * Why every candidate frees the same gains (G_s with actuator runs, K_r and
 * B_r with stiffness runs) and is compared with the model that frees those
 * gains and nothing else: a candidate that were compared with the full refit
 * could win by carrying a refit of its gains with fewer parameters (issue
 * 17: bottom_out at a gap it never touches, named for a 20% K_r).
 */
#include "core/diagnose.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdatomic.h>
#include <threads.h>

#include "core/diagnose_priv.h"
#include "core/fit.h"
#include "core/mount.h"
#include "core/phasor.h"
#include "core/predict.h"
#include "core/steady.h"

#define MAX_COMBOS 128
/* coulomb_friction's prediction (a sign of the velocity for the tanh, no
 * dwell at the turnarounds) errs by up to ~4e-4 of the fundamental where the
 * friction is a few per cent of the drive (tests/test_predict.c): about 2%
 * of F_c, which the statistical interval alone would not hold. */
#define COULOMB_MODEL_ERR 0.03
#define LINE_BIT (1u << EFF_INTERFERENCE)

unsigned diag_test_bit(mount_test t)
{
    switch (t) {
    case TEST_STIFFNESS:
        return EFF_SHOWS_STIFFNESS;
    case TEST_ACTUATOR:
        return EFF_SHOWS_ACTUATOR;
    case TEST_TUNING:
        return EFF_SHOWS_TUNING;
    case TEST_PLUNGER:
        return EFF_SHOWS_PLUNGER;
    case TEST_TRANSMISSIBILITY: /* extension: the rubber carries the engine (K_r, B_r are its
                                   gains, as in stiffness), and a current law on it shows what
                                   tuning shows */
        return EFF_SHOWS_STIFFNESS | EFF_SHOWS_TUNING;
    default:
        return 0;
    }
}

const char *diagnose_predictor_name(diag_predictor p)
{
    switch (p) {
    case DIAG_PRED_CLOSED:
        return "closed form";
    case DIAG_PRED_TIME:
        return "time domain";
    default:
        return "harmonic balance";
    }
}

const char *diagnose_verdict_name(diag_verdict v)
{
    switch (v) {
    case DIAG_EFFECT:
        return "effect";
    case DIAG_REFIT:
        return "refit";
    case DIAG_UNEXPLAINED:
        return "unexplained";
    case DIAG_AMBIGUOUS:
        return "ambiguous";
    default:
        return "none";
    }
}

ml_status diagnose_adoptable(const diag_report *r, ml_err *e)
{
    if (r->verdict == DIAG_NONE)
        return ml_err_set(e, ML_EINVAL, "nothing to adopt: the model in force explains the data");
    if (r->verdict == DIAG_UNEXPLAINED)
        return ml_err_set(e, ML_EINVAL,
                          "not adopted: the verdict is unexplained (no refit and no combination of catalogue "
                          "effects brings the gap to the noise: best %.3g), so no model here explains the data",
                          r->gap_best);
    if (r->verdict == DIAG_AMBIGUOUS)
        return ml_err_set(e, ML_EINVAL,
                          "not adopted: the verdict is ambiguous (%d explanations reach the noise and the data "
                          "cannot tell them apart); run the experiment `mountlab design` proposes first",
                          r->nalt);
    return ML_OK;
}

size_t diagnose_nsteps(const diag_data *dd) { return dd->n; }
size_t diagnose_nskipped(const diag_data *dd) { return dd->nskipped; }

void diagnose_free(diag_data *dd)
{
    if (!dd)
        return;
    free(dd->s);
    free(dd->bak);
    free(dd);
}

/* ---- preparation ------------------------------------------------------- */

/* The share of a unit line basis (sin or cos of 2 pi f t) in a step's
 * output phasors, referred as the measured phasors are. */
static ml_status line_share(const ds_step *st, double f, int use_cos, const phasor_step *ps, double *buf,
                            double complex out[NH])
{
    for (size_t m = 0; m < st->n; m++) {
        double x = 2 * M_PI * f * st->t[m];
        buf[m] = use_cos ? cos(x) : sin(x);
    }
    sine_fit sf;
    ml_err e = {0};
    ml_status rc = sine_fit_channel(st->t, buf, st->n, st->freq_hz, NH, &sf, &e);
    if (rc != ML_OK)
        return rc;
    double complex d = ps->in.ph[0], u = d / cabs(d);
    for (int k = 0; k < NH; k++)
        out[k] = sf.ph[k] / d * cpow(conj(u), k);
    return ML_OK;
}

ml_status diagnose_prepare(const dataset *d, diag_data **out, ml_err *e)
{
    *out = NULL;
    size_t cap = ds_count_steps(d), nmax = 1;
    for (size_t r = 0; r < d->nruns; r++)
        for (size_t i = 0; i < d->runs[r].nsteps; i++)
            nmax = d->runs[r].steps[i].n > nmax ? d->runs[r].steps[i].n : nmax;
    diag_data *dd = calloc(1, sizeof *dd);
    double *clean = malloc(sizeof(double) * nmax), *buf = malloc(sizeof(double) * nmax);
    if (!dd || !clean || !buf || !(dd->s = calloc(cap ? cap : 1, sizeof *dd->s))) {
        free(dd);
        free(clean);
        free(buf);
        return ml_err_set(e, ML_ENOMEM, "diagnose: out of memory for %zu steps", cap);
    }
    ml_err ie = {0};
    if (interfere_find(d, NH, &dd->line, &ie) == ML_ENOMEM) {
        free(clean);
        free(buf);
        diagnose_free(dd);
        return ml_err_set(e, ML_ENOMEM, "diagnose: %s", ie.msg);
    }
    const interfere_line *ln = &dd->line;
    double la = ln->amp * cos(ln->phase), lb = ln->amp * sin(ln->phase); /* a sin + b cos */
    dd->t_first = INFINITY;
    dd->t_last = -INFINITY;
    for (size_t r = 0; r < d->nruns; r++) {
        const ds_run *run = &d->runs[r];
        if (run->test != TEST_STIFFNESS && run->test != TEST_ACTUATOR && run->test != TEST_TRANSMISSIBILITY)
            continue;
        for (size_t i = 0; i < run->nsteps; i++) {
            const ds_step *st = &run->steps[i];
            phasor_step ps, pc;
            ml_err pe = {0};
            ml_status as = phasor_analyse(d, run, st, NH, &ps, &pe);
            if (as == ML_EINVAL) { /* a step with no usable input (a dropped window): leave it out */
                dd->nskipped++;
                snprintf(dd->skip_msg, sizeof dd->skip_msg, "%s", pe.msg);
                continue;
            }
            if (as != ML_OK) {
                free(clean);
                free(buf);
                diagnose_free(dd);
                return ml_err_set(e, pe.code, "diagnose: %s", pe.msg);
            }
            dstep *s = &dd->s[dd->n++];
            memset(s, 0, sizeof *s);
            pc = ps;
            if (ln->found) { /* the same analysis with the line taken out of the force */
                ds_step cs = *st;
                for (size_t m = 0; m < st->n; m++)
                    clean[m] = st->force_n[m] - interfere_value(ln->amp, ln->f_hz, ln->phase, st->t[m]);
                cs.force_n = clean;
                if (phasor_analyse(d, run, &cs, NH, &pc, &pe) != ML_OK ||
                    line_share(st, ln->f_hz, 0, &ps, buf, s->ls) != ML_OK ||
                    line_share(st, ln->f_hz, 1, &ps, buf, s->lc) != ML_OK)
                    pc = ps;
            }
            s->test = run->test;
            s->run_no = run->run_no;
            s->step_no = st->step_no;
            /* every other step compared, in the session's order: the even
             * step numbers of runs of an even length (the example plan), and
             * a share of the one-step runs an appended experiment makes */
            s->held = (int)((dd->n - 1) % 2);
            s->freq_hz = st->freq_hz;
            s->bias_a = st->bias_a;
            s->osc_a = st->osc_a;
            s->disp_mm = st->disp_amp_mm;
            s->t_mid = st->n ? 0.5 * (st->t[0] + st->t[st->n - 1]) : 0;
            dd->t_first = fmin(dd->t_first, s->t_mid);
            dd->t_last = fmax(dd->t_last, s->t_mid);
            s->pt = (predict_point){
                run->test, st->freq_hz, st->bias_a, ps.in_amp, run->test == TEST_TRANSMISSIBILITY ? ps.ctrl.v : 0,
                s->t_mid};
            if (st->n > 1) { /* the window, for the time-domain predictor (core/steady) */
                s->pt.win_t0 = st->t[0];
                s->pt.win_dt = (st->t[st->n - 1] - st->t[0]) / (double)(st->n - 1);
                s->pt.win_n = (int)st->n;
                s->pt.in_phase = carg(ps.in.ph[0]);
            }
            /* phasor.h divides harmonic k by the input's fundamental; predict.h
             * puts the input's phase at 0: rotate harmonic k+1 by k times the
             * input's phase as well (se is invariant under rotation). */
            double complex u = ps.in.ph[0] / cabs(ps.in.ph[0]);
            for (int k = 0; k < NH; k++) {
                s->raw[k] = ps.h[k].v * cpow(conj(u), k);
                double complex cl = s->raw[k] - la * s->ls[k] - lb * s->lc[k];
                s->meas[k] = s->raw[k];
                s->se[k] = pc.h[k].se;
                s->use[k] = k == 0 || cabs(s->raw[k]) >= RESOLVED * s->se[k] || cabs(cl) >= RESOLVED * s->se[k];
                dd->nterms += (size_t)s->use[k];
            }
            s->se_out0 = pc.h[0].se_out;
            s->sig_out = pc.out.sigma;
            s->sig_in = pc.in.sigma;
            s->nsamp = st->n;
            s->dt = s->pt.win_dt;
            s->sig_other = NAN;
            const double *oth = run->test == TEST_STIFFNESS  ? st->current_a
                                : run->test == TEST_ACTUATOR ? st->disp_mm
                                                             : NULL;
            if (oth && st->n > 2) {
                double m1 = 0, m2 = 0;
                for (size_t m = 0; m < st->n; m++)
                    m1 += oth[m];
                m1 /= (double)st->n;
                for (size_t m = 0; m < st->n; m++)
                    m2 += (oth[m] - m1) * (oth[m] - m1);
                s->sig_other = sqrt(m2 / (double)(st->n - 1));
            }
            dd->tests |= diag_test_bit(run->test);
        }
    }
    free(clean);
    free(buf);
    if (dd->n == 0) {
        ml_err_set(e, ML_EINVAL,
                   "diagnose: the session has no stiffness, actuator or transmissibility step to compare%s%s",
                   dd->nskipped ? ": " : "", dd->nskipped ? dd->skip_msg : "");
        diagnose_free(dd);
        return ML_EINVAL;
    }
    *out = dd;
    return ML_OK;
}

/* The measured phasors with the line (amp, f, phase) taken out: the
 * detected line's shares scaled to it (a line at another frequency than the
 * one found has no share here: docs/diagnose.md). */
static void set_line(diag_data *dd, int on, double amp, double phase)
{
    double a = on ? amp * cos(phase) : 0, b = on ? amp * sin(phase) : 0;
    for (size_t i = 0; i < dd->n; i++)
        for (int k = 0; k < NH; k++)
            dd->s[i].meas[k] = dd->s[i].raw[k] - a * dd->s[i].ls[k] - b * dd->s[i].lc[k];
}

/* ---- model evaluation -------------------------------------------------- */

static int in_subset(const dstep *s, int sub) { return sub == SUB_ALL || (sub == SUB_TRAIN ? !s->held : s->held); }

/* What a step was before a threaded prediction, restored when an earlier
 * step fails (a single thread never reaches it). */
struct diag_bak {
    predict_warm warm;
    double complex pred[NH];
    int done;
};

/* One thread's share of predict_steps: every nw-th step of the subset from
 * its w-th (adjacent steps cost alike; the subsets interleave), in order,
 * until one fails or a step before the next is known to have failed. */
typedef struct plane {
    diag_data *dd;
    const mount_params *p;
    const effect_set *eff;
    int sub, w, nw;
    atomic_size_t *first; /* the first failing step found by any lane, dd->n if none */
    size_t fail;          /* this lane's failing step, dd->n if none */
    ml_status st;
    ml_err e;
} plane;

static int predict_lane(void *arg)
{
    plane *l = arg;
    diag_data *dd = l->dd;
    l->fail = dd->n;
    l->st = ML_OK;
    size_t k = 0; /* members of the subset before step i */
    for (size_t i = 0; i < dd->n; i++) {
        dstep *s = &dd->s[i];
        if (!in_subset(s, l->sub) || k++ % (size_t)l->nw != (size_t)l->w)
            continue;
        if (i > atomic_load(l->first))
            break;
        if (dd->bak) {
            dd->bak[i].warm = s->warm;
            memcpy(dd->bak[i].pred, s->pred, sizeof s->pred);
            dd->bak[i].done = 1;
        }
        ml_status st = predict_point_response(l->p, l->eff, &s->pt, &s->warm, s->pred, &l->e);
        if (st != ML_OK) {
            l->fail = i;
            l->st = st;
            size_t cur = atomic_load(l->first);
            while (i < cur && !atomic_compare_exchange_weak(l->first, &cur, i))
                ;
            break;
        }
    }
    return 0;
}

/* Steps from `from` on that a lane predicted are put back as they were
 * before it (warm start and prediction); every step's copy is dropped. */
static void put_back(diag_data *dd, size_t from)
{
    for (size_t i = 0; i < dd->n; i++) {
        if (dd->bak[i].done && i >= from) {
            dd->s[i].warm = dd->bak[i].warm;
            memcpy(dd->s[i].pred, dd->bak[i].pred, sizeof dd->s[i].pred);
        }
        dd->bak[i].done = 0;
    }
}

/* The subset's steps in order, on dd->threads threads, stopping at the
 * first that fails.  A step after it that another thread had predicted is
 * put back as it was, so that the steps' warm starts, and with them every
 * later answer, are the same for any number of threads. */
static ml_status predict_steps(diag_data *dd, const mount_params *p, const effect_set *eff, int sub, ml_err *e)
{
    plane lane[DIAG_MAX_THREADS];
    thrd_t th[DIAG_MAX_THREADS];
    atomic_size_t first;
    atomic_init(&first, dd->n);
    int nw = dd->bak ? dd->threads : 1, started = 1;
    for (int w = 0; w < nw; w++)
        lane[w] = (plane){dd, p, eff, sub, w, nw, &first, 0, ML_OK, {0}};
    for (int w = 1; w < nw; w++, started++)
        if (thrd_create(&th[w], predict_lane, &lane[w]) != thrd_success)
            break;
    if (started < nw) { /* no thread to be had: the rest on this one */
        atomic_store(&first, 0);
        for (int w = 1; w < started; w++)
            thrd_join(th[w], NULL);
        put_back(dd, 0);
        atomic_store(&first, dd->n);
        lane[0] = (plane){dd, p, eff, sub, 0, 1, &first, 0, ML_OK, {0}};
        nw = started = 1;
    }
    predict_lane(&lane[0]);
    for (int w = 1; w < started; w++)
        thrd_join(th[w], NULL);
    size_t f = atomic_load(&first);
    if (dd->bak)
        put_back(dd, f + 1);
    for (int w = 0; w < nw; w++)
        if (lane[w].fail == f && lane[w].st != ML_OK) {
            if (e)
                *e = lane[w].e;
            return lane[w].st;
        }
    return ML_OK;
}

void diagnose_set_threads(diag_data *dd, int n)
{
    n = n < 1 ? 1 : n > DIAG_MAX_THREADS ? DIAG_MAX_THREADS : n;
    if ((size_t)n > dd->n)
        n = dd->n > 1 ? (int)dd->n : 1;
    free(dd->bak);
    dd->bak = n > 1 ? calloc(dd->n, sizeof *dd->bak) : NULL; /* none to be had: one thread */
    dd->threads = dd->bak ? n : 1;
}

ml_status diag_predict_all(diag_data *dd, const mount_params *p, const effect_set *eff, ml_err *e)
{
    return predict_steps(dd, p, eff, SUB_ALL, e);
}

typedef struct sums {
    double chi2; /* every component, (d/se)^2 */
    size_t ncomp;
    double g2; /* reported terms, |d|^2 / (2 se^2) */
    size_t nterm;
} sums;

static sums sum_steps(const diag_data *dd, int sub)
{
    sums z = {0, 0, 0, 0};
    for (size_t i = 0; i < dd->n; i++) {
        const dstep *s = &dd->s[i];
        if (!in_subset(s, sub))
            continue;
        for (int k = 0; k < NH; k++) {
            double complex d = s->meas[k] - s->pred[k];
            double a2 = (creal(d) * creal(d) + cimag(d) * cimag(d)) / (s->se[k] * s->se[k]);
            z.chi2 += a2;
            z.ncomp += 2;
            if (s->use[k]) {
                z.g2 += 0.5 * a2;
                z.nterm++;
            }
        }
    }
    return z;
}

static double sums_gap(sums z) { return z.nterm ? sqrt(z.g2 / (double)z.nterm) : NAN; }

ml_status diagnose_gap(diag_data *dd, const mount_params *p, const effect_set *eff, int fund_only, double *gap,
                       ml_err *e)
{
    ml_status st = predict_steps(dd, p, eff, SUB_ALL, e);
    if (st != ML_OK)
        return st;
    if (!fund_only) {
        *gap = sums_gap(sum_steps(dd, SUB_ALL));
        return ML_OK;
    }
    double s2 = 0;
    for (size_t i = 0; i < dd->n; i++) {
        const dstep *s = &dd->s[i];
        s2 += phasor_nres2(s->meas[0], s->se_out0, s->pred[0]);
    }
    *gap = sqrt(s2 / (double)dd->n);
    return ML_OK;
}

/* ---- fits: a parameter vector mapped onto (mount_params, effect_set) ----- */

typedef struct fslot {
    int effect; /* -1: nominal parameter `idx`; else effect id, parameter idx */
    int idx;
} fslot;

typedef struct fctx {
    diag_data *dd;
    mount_params p;
    effect_set eff;
    int np;
    fslot slot[FIT_MAX_P];
    int sub;
} fctx;

static void fctx_apply(const fctx *c, const double *x, mount_params *p, effect_set *eff)
{
    *p = c->p;
    *eff = c->eff;
    for (int k = 0; k < c->np; k++) {
        if (c->slot[k].effect < 0)
            params_set(p, c->slot[k].idx, x[k]);
        else
            eff->v[c->slot[k].effect][c->slot[k].idx] = x[k];
    }
}

static ml_status fctx_resid(const double *x, double *r, void *ctx, ml_err *e)
{
    fctx *c = ctx;
    mount_params p;
    effect_set eff;
    fctx_apply(c, x, &p, &eff);
    ml_status st = predict_steps(c->dd, &p, &eff, c->sub, e);
    if (st != ML_OK)
        return st;
    size_t j = 0;
    for (size_t i = 0; i < c->dd->n; i++) {
        const dstep *s = &c->dd->s[i];
        if (!in_subset(s, c->sub))
            continue;
        for (int k = 0; k < NH; k++) {
            double complex d = (s->meas[k] - s->pred[k]) / s->se[k];
            r[j++] = creal(d);
            r[j++] = cimag(d);
        }
    }
    return ML_OK;
}

static size_t fctx_nresid(const fctx *c)
{
    size_t n = 0;
    for (size_t i = 0; i < c->dd->n; i++)
        n += (size_t)in_subset(&c->dd->s[i], c->sub) * 2 * NH;
    return n;
}

static void slot_param(const fctx *c, int k, fit_param *fp)
{
    const fslot *s = &c->slot[k];
    if (s->effect < 0) {
        const param_desc *d = &params_table[s->idx];
        *fp = (fit_param){d->name, params_get(&c->p, s->idx), d->lo, d->hi, 1};
    } else {
        const effect_param_desc *d = &effects_desc(&c->eff, s->effect)->p[s->idx];
        *fp = (fit_param){d->name, c->eff.v[s->effect][s->idx], d->lo, d->hi, d->log_scale};
    }
    fp->x0 = fmin(fmax(fp->x0, fp->lo), fp->hi);
}

static void add_slot(fctx *c, int effect, int idx)
{
    for (int k = 0; k < c->np; k++)
        if (c->slot[k].effect == effect && c->slot[k].idx == idx)
            return;
    if (c->np < FIT_MAX_P)
        c->slot[c->np++] = (fslot){effect, idx};
}

/* Fit c's slots on its subset; on success c->p / c->eff hold the result. */
static ml_status fctx_fit(fctx *c, fit_result *fr, ml_err *e)
{
    fit_param fp[FIT_MAX_P];
    for (int k = 0; k < c->np; k++)
        slot_param(c, k, &fp[k]);
    size_t n = fctx_nresid(c);
    if (n <= (size_t)c->np)
        return ml_err_set(e, ML_EINVAL, "diagnose: too few steps to fit %d parameters", c->np);
    /* the time-domain predictor is smooth in the parameters to about 1e-6
     * (a stick-slip orbit's transitions): the Jacobian's steps are larger */
    int td = steady_needed(&c->eff) || effects_is_on(&c->eff, EFF_COULOMB_FRICTION);
    fit_opts o = {40, 1e-7, td ? 1e-4 : 0};
    ml_status st = fit_run(fp, c->np, n, fctx_resid, c, &o, fr, e);
    if (st != ML_OK)
        return st;
    fctx_apply(c, fr->x, &c->p, &c->eff);
    return ML_OK;
}

/* A model scored on all steps: gap (reported terms), chi2, BIC with k free
 * parameters, and the held-out gap. */
typedef struct score {
    double gap, gap_held, chi2, bic;
} score;

static ml_status score_model(diag_data *dd, const mount_params *p, const effect_set *eff, int k, score *sc,
                             ml_err *e)
{
    ml_status st = predict_steps(dd, p, eff, SUB_ALL, e);
    if (st != ML_OK)
        return st;
    sums all = sum_steps(dd, SUB_ALL), held = sum_steps(dd, SUB_HELD);
    sc->gap = sums_gap(all);
    sc->gap_held = sums_gap(held);
    sc->chi2 = all.chi2;
    sc->bic = all.chi2 + k * log((double)all.ncomp);
    return ML_OK;
}

/* ---- the nominal parameters freed ---------------------------------------- */

/* Nominal parameters a rig test identifies: A_r never (physics.md), the
 * engine mass and the bare plunger not in these tests, G_s only with the
 * actuator driven. */
static int refit_param(int i, unsigned tests)
{
    const char *n = params_table[i].name;
    if (!strcmp(n, "A_r") || !strcmp(n, "M_e") || !strcmp(n, "m_s_bare"))
        return 0;
    if (!strcmp(n, "G_s"))
        return (tests & EFF_SHOWS_ACTUATOR) != 0;
    return 1;
}

/* The gains every candidate and its baseline free: the scale of each test
 * in the session (G_s for the actuator, K_r and B_r for stiffness); not G_s
 * when square_law, which replaces it, is on. */
static void add_gains(fctx *c, unsigned tests)
{
    if ((tests & EFF_SHOWS_ACTUATOR) && !effects_is_on(&c->eff, EFF_SQUARE_LAW))
        add_slot(c, -1, params_find("G_s"));
    if (tests & EFF_SHOWS_STIFFNESS) {
        add_slot(c, -1, params_find("K_r"));
        add_slot(c, -1, params_find("B_r"));
    }
}

int diag_gain_params(unsigned tests, const effect_set *eff, int idx[3])
{
    fctx c;
    memset(&c, 0, sizeof c);
    c.eff = *eff;
    add_gains(&c, tests);
    for (int k = 0; k < c.np; k++)
        idx[k] = c.slot[k].idx;
    return c.np;
}

static void add_refit(fctx *c, unsigned tests)
{
    for (int i = 0; i < PARAM_COUNT; i++)
        if (refit_param(i, tests) && !(i == params_find("G_s") && effects_is_on(&c->eff, EFF_SQUARE_LAW)))
            add_slot(c, -1, i);
}

int diag_refit_params(unsigned tests, const effect_set *eff, int idx[PARAM_COUNT])
{
    fctx c;
    memset(&c, 0, sizeof c);
    c.eff = *eff;
    add_refit(&c, tests);
    for (int k = 0; k < c.np; k++)
        idx[k] = c.slot[k].idx;
    return c.np;
}

/* ---- pinned parameters --------------------------------------------------- */

/* An interval that says the data pin a parameter down: off its bounds,
 * narrower than half its range in the fitted scale, and excluding zero for
 * a parameter whose range holds it (zero: the effect does nothing). */
static int pinned(const fit_param *fp, double x, double lo, double hi, int at_bound)
{
    if (at_bound || !isfinite(lo) || !isfinite(hi))
        return 0;
    double w = fp->log_scale ? log10(hi / lo) : hi - lo;
    double range = fp->log_scale ? log10(fp->hi / fp->lo) : fp->hi - fp->lo;
    if (!(w < 0.5 * range))
        return 0;
    if (!fp->log_scale && fp->lo < 0 && fp->hi > 0 && lo <= 0 && hi >= 0)
        return 0;
    (void)x;
    return 1;
}

/* Nominal parameters of the fit that moved significantly from p0, pinned
 * down and off their bounds. */
static void note_moved(diag_report *r, const fctx *c, const fit_result *fr, const mount_params *p0)
{
    r->nrefit = 0;
    for (int k = 0; k < c->np; k++) {
        if (c->slot[k].effect >= 0)
            continue;
        int i = c->slot[k].idx;
        double x0 = params_get(p0, i), x = fr->x[k];
        double dl = fabs(log10(x / x0));
        fit_param fp;
        slot_param(c, k, &fp);
        fp.x0 = x;
        if (dl > 3 * fr->se[k] && dl > log10(1 + DIAG_MOVED_MIN) &&
            pinned(&fp, x, fr->ci_lo[k], fr->ci_hi[k], fr->at_bound[k])) {
            int j = r->nrefit++;
            r->refit_idx[j] = i;
            r->refit_val[j] = x;
            r->refit_lo[j] = fr->ci_lo[k];
            r->refit_hi[j] = fr->ci_hi[k];
        }
    }
}

/* ---- combinations -------------------------------------------------------- */

/* One model of the search: the effects of `mask` added to the model in
 * force, their parameters and the gains fitted on the training steps, scored
 * on all. */
typedef struct combo {
    unsigned mask;
    int ok, np;
    int pinned; /* every added effect's parameters pinned down */
    score sc;
    mount_params p;
    effect_set eff;
} combo;

typedef struct search {
    diag_data *dd;
    const mount_params *p0;
    const effect_set *e0;
    int n;
    combo c[MAX_COMBOS];
    int fits;
} search;

static combo *find_combo(search *S, unsigned mask)
{
    for (int i = 0; i < S->n; i++)
        if (S->c[i].mask == mask)
            return &S->c[i];
    return NULL;
}

/* A parameter's value at fraction f of its range (log or linear). */
static double range_at(const effect_param_desc *pd, double f)
{
    return pd->log_scale ? pow(10, log10(pd->lo) + f * (log10(pd->hi) - log10(pd->lo)))
                         : pd->lo + f * (pd->hi - pd->lo);
}

/* chi2 of c's model with effect id's parameters v on c's subset (INFINITY
 * when the model cannot be evaluated there). */
static double scan_chi2(fctx *c, effect_id id, const double *v)
{
    effect_set eff = c->eff;
    memcpy(eff.v[id], v, sizeof eff.v[id]);
    ml_err e = {0};
    if (predict_steps(c->dd, &c->p, &eff, c->sub, &e) != ML_OK)
        return INFINITY;
    return sum_steps(c->dd, c->sub).chi2;
}

/* Coarse scan of effect id's parameters (others as in c) on c's subset;
 * leaves the best point in c->eff.  A catalogue effect: a grid over its
 * first two parameters.  A written one, whose steps cost a time-domain
 * prediction each: its starting values, then a 5 x 5 grid when it has two
 * parameters (a band and the stiffness beyond it interact), else a line
 * through each parameter's range in turn.  Returns the best chi2. */
static double scan_effect_(fctx *c, effect_id id);

/* The scan of a catalogue effect is coarse: a sticking plunger there is
 * the balance's describing function's, and whether the fit that follows
 * needs the time-domain predictor is the fit's to find. */
static double scan_effect(fctx *c, effect_id id)
{
    for (size_t i = 0; i < c->dd->n; i++) {
        c->dd->s[i].warm.td_coarse = id < EFF_COUNT;
        c->dd->s[i].warm.td_sticky = 0;
    }
    double best = scan_effect_(c, id);
    for (size_t i = 0; i < c->dd->n; i++)
        c->dd->s[i].warm.td_coarse = c->dd->s[i].warm.td_sticky = 0;
    return best;
}

static double scan_effect_(fctx *c, effect_id id)
{
    const effect_desc *d = effects_desc(&c->eff, id);
    double best = INFINITY, v0[EFFECT_MAX_PARAMS], bv[EFFECT_MAX_PARAMS];
    memcpy(v0, c->eff.v[id], sizeof v0);
    memcpy(bv, v0, sizeof bv);
    const int written = id >= EFF_COUNT;
    /* a grid of ng a side over the first np parameters (from the start's
     * others), or, for a written effect of other than two, a line of ng
     * through each parameter in turn (from the best point so far) */
    const int line = written && d->nparams != 2;
    const int np = line || d->nparams <= 2 ? d->nparams : 2;
    const int ng = written ? (d->nparams == 1 ? 7 : 5) : (np == 1 ? 9 : 6);
    const int total = line ? np * ng : np == 1 ? ng : ng * ng;
    if (written) /* its own starting values first */
        best = scan_chi2(c, id, v0);
    for (int g = 0; g < total; g++) {
        double v[EFFECT_MAX_PARAMS];
        if (line) {
            memcpy(v, bv, sizeof v);
            v[g / ng] = range_at(&d->p[g / ng], (g % ng + 0.5) / ng);
        } else {
            memcpy(v, v0, sizeof v);
            for (int k = 0; k < np; k++)
                v[k] = range_at(&d->p[k], ((k == 0 ? g % ng : g / ng) + 0.5) / ng);
        }
        double chi2 = scan_chi2(c, id, v);
        if (chi2 < best) {
            best = chi2;
            memcpy(bv, v, sizeof bv);
        }
    }
    memcpy(c->eff.v[id], bv, sizeof bv);
    return best;
}

static void fctx_init(fctx *c, diag_data *dd, const mount_params *p, const effect_set *eff, int sub)
{
    memset(c, 0, sizeof *c);
    c->dd = dd;
    c->p = *p;
    c->eff = *eff;
    c->sub = sub;
}

/* Add the effects of mask (their parameters, as slots) to c. */
static void add_effects(fctx *c, unsigned mask)
{
    for (int i = 0; i < EFF_ALL; i++)
        if ((mask >> i & 1u) && effects_exists(&c->eff, i)) {
            effects_enable(&c->eff, (effect_id)i);
            for (int k = 0; k < effects_desc(&c->eff, i)->nparams; k++)
                add_slot(c, i, k);
        }
}

/* Whether every effect parameter slot of the fit is pinned down. */
static int fit_pinned(const fctx *c, const fit_result *fr)
{
    for (int k = 0; k < c->np; k++) {
        if (c->slot[k].effect < 0)
            continue;
        fit_param fp;
        slot_param(c, k, &fp);
        if (!pinned(&fp, fr->x[k], fr->ci_lo[k], fr->ci_hi[k], fr->at_bound[k]))
            return 0;
    }
    return 1;
}

/* The combination mask, fitted from the combination `from` (a subset of it
 * already fitted; NULL: the model in force), the newcomers scanned first. */
static combo *fit_combo(search *S, unsigned mask, const combo *from)
{
    combo *have = find_combo(S, mask);
    if (have)
        return have;
    if (S->n >= MAX_COMBOS)
        return NULL;
    combo *cb = &S->c[S->n++];
    memset(cb, 0, sizeof *cb);
    cb->mask = mask;
    fctx c;
    fctx_init(&c, S->dd, from ? &from->p : S->p0, from ? &from->eff : S->e0, SUB_TRAIN);
    unsigned fresh = mask & ~(from ? from->mask : 0u);
    add_effects(&c, mask);
    add_gains(&c, S->dd->tests);
    /* the newcomers scanned at the gains of `from`, and, when one of them
     * moved by more than DIAG_STANDIN, at those of the model in force too: a
     * mechanism that mimics a gain (free play lowers the force per ampere)
     * has had the baseline's gains move to stand in for it, and beside them
     * its true values can look worse than none (free play: G_s 6.4 -> 4.54;
     * a hardening rubber moves them by a fraction of a percent) */
    fctx c2 = c;
    double moved = 0;
    for (int k = 0; k < c2.np; k++)
        if (c2.slot[k].effect < 0) {
            double x0 = params_get(S->p0, c2.slot[k].idx);
            double x = params_get(&c.p, c2.slot[k].idx);
            moved = fmax(moved, x0 != 0 ? fabs(x / x0 - 1) : fabs(x));
            params_set(&c2.p, c2.slot[k].idx, x0);
        }
    double best = INFINITY, best2 = INFINITY;
    for (int i = 0; i < EFF_ALL; i++)
        if (fresh >> i & 1u)
            best = scan_effect(&c, (effect_id)i);
    if (from && fresh && moved > DIAG_STANDIN) {
        for (int i = 0; i < EFF_ALL; i++)
            if (fresh >> i & 1u)
                best2 = scan_effect(&c2, (effect_id)i);
        if (best2 < best)
            c = c2;
    }
    fit_result fr;
    ml_err e = {0};
    S->fits++;
    if (fctx_fit(&c, &fr, &e) != ML_OK || score_model(S->dd, &c.p, &c.eff, c.np, &cb->sc, &e) != ML_OK)
        return cb;
    cb->ok = 1;
    cb->np = c.np;
    cb->p = c.p;
    cb->eff = c.eff;
    cb->pinned = fit_pinned(&c, &fr);
    return cb;
}

static int nbits(unsigned m)
{
    int n = 0;
    for (; m; m &= m - 1)
        n++;
    return n;
}

/* mask earns its place over every combination one effect smaller (each
 * effect against the same model with it off and the same gains freed). */
static int earns(search *S, const combo *cb)
{
    if (!cb->ok || !cb->pinned)
        return 0;
    for (int i = 0; i < EFF_ALL; i++) {
        if (!(cb->mask >> i & 1u))
            continue;
        unsigned sub = cb->mask & ~(1u << i);
        const combo *lo = find_combo(S, sub);
        if (!lo) { /* start from the largest fitted subset of it */
            const combo *from = NULL;
            for (int j = 0; j < S->n; j++)
                if (S->c[j].ok && (S->c[j].mask & ~sub) == 0 && (!from || nbits(S->c[j].mask) > nbits(from->mask)))
                    from = &S->c[j];
            lo = fit_combo(S, sub, from);
        }
        if (!lo || !lo->ok)
            return 0;
        if (!(cb->sc.bic + DIAG_DBIC < lo->sc.bic))
            return 0;
    }
    return 1;
}

static int cand_cmp(const void *a, const void *b)
{
    const diag_candidate *x = a, *y = b;
    return (x->bic > y->bic) - (x->bic < y->bic);
}

static void path_add(diag_report *r, unsigned mask, int refit, double gap, double bic, double dbic)
{
    if (r->npath >= DIAG_MAX_PATH)
        return;
    r->path[r->npath++] = (diag_path){mask, refit, gap, bic, dbic};
}

/* Periods the time-domain predictor has integrated on dd's steps so far. */
static long td_work(const diag_data *dd)
{
    long n = 0;
    for (size_t i = 0; i < dd->n; i++)
        n += steady_periods(&dd->s[i].warm);
    return n;
}

/* The beam search: single effects against the gains-only model, then
 * combinations grown from the best few, each newcomer earning its place.
 * Returns the best combination that earned (lowest BIC), or NULL. */
static const combo *run_search(search *S, const combo *g0, int maxe, double gap_go_on, double gap_stop,
                               diag_report *r)
{
    diag_data *dd = S->dd;
    unsigned promising = 0;
    const combo *beam[DIAG_BEAM];
    int nb = 0;
    const combo *best = NULL;
    r->ncand = 0;
    for (int i = 0; i < EFF_ALL; i++) {
        const effect_desc *ed = effects_desc(S->e0, i);
        if (!ed || i == EFF_INTERFERENCE || effects_is_on(S->e0, (effect_id)i) || !(ed->shows & dd->tests))
            continue;
        long td0 = td_work(dd);
        const combo *cb = fit_combo(S, 1u << i, g0);
        if (!cb)
            continue;
        diag_candidate *cd = &r->cand[r->ncand++];
        memset(cd, 0, sizeof *cd);
        cd->id = (effect_id)i;
        cd->predictor = td_work(dd) > td0                   ? DIAG_PRED_TIME
                        : ed->closed_form && !ed->harmonics ? DIAG_PRED_CLOSED
                                                            : DIAG_PRED_BALANCE;
        r->nwritten += i >= EFF_COUNT;
        cd->ok = cb->ok;
        cd->gap = cb->ok ? cb->sc.gap : INFINITY;
        cd->gap_held = cb->ok ? cb->sc.gap_held : INFINITY;
        cd->bic = cb->ok ? cb->sc.bic : INFINITY;
        cd->dbic = cb->ok ? cb->sc.bic - g0->sc.bic : INFINITY;
        cd->pinned = cb->pinned;
        memcpy(cd->v, cb->eff.v[i], sizeof cd->v);
        if (cb->ok && cd->dbic < -DIAG_DBIC)
            promising |= 1u << i;
    }
    qsort(r->cand, (size_t)r->ncand, sizeof r->cand[0], cand_cmp);
    for (int j = 0; j < r->ncand && nb < DIAG_BEAM; j++) {
        const combo *cb = find_combo(S, 1u << r->cand[j].id);
        if (cb && earns(S, cb) && cb->sc.gap_held < g0->sc.gap_held)
            beam[nb++] = cb;
    }
    if (nb)
        best = beam[0];
    if (best)
        path_add(r, best->mask, 0, best->sc.gap, best->sc.bic, best->sc.bic - g0->sc.bic);
    /* further rounds while the best combination is still far from the noise,
     * but within reach of the gap_stop (beyond it a refit that closes the
     * gap wins anyway: no combination that far off can beat it) */
    for (int round = 1; round < maxe && nb > 0 && best && best->sc.gap > gap_go_on && best->sc.gap < gap_stop;
         round++) {
        const combo *next[DIAG_BEAM * EFF_ALL];
        int nn = 0;
        for (int b = 0; b < nb; b++)
            for (int i = 0; i < EFF_ALL; i++) {
                if (!(promising >> i & 1u) || (beam[b]->mask >> i & 1u))
                    continue;
                unsigned m = beam[b]->mask | 1u << i;
                int seen = 0;
                for (int q = 0; q < nn; q++)
                    seen |= next[q]->mask == m;
                if (seen)
                    continue;
                const combo *cb = fit_combo(S, m, beam[b]);
                if (cb && earns(S, cb))
                    next[nn++] = cb;
            }
        if (nn == 0)
            break;
        for (int a = 0; a < nn; a++) /* best first */
            for (int b = a + 1; b < nn; b++)
                if (next[b]->sc.bic < next[a]->sc.bic) {
                    const combo *t = next[a];
                    next[a] = next[b];
                    next[b] = t;
                }
        const combo *prev = best;
        nb = nn < DIAG_BEAM ? nn : DIAG_BEAM;
        for (int b = 0; b < nb; b++)
            beam[b] = next[b];
        if (beam[0]->sc.bic < best->sc.bic)
            best = beam[0];
        if (best != prev)
            path_add(r, best->mask, 0, best->sc.gap, best->sc.bic, best->sc.bic - prev->sc.bic);
        else
            break;
    }
    return best;
}

/* The model (p0, e0) + effects of mask, fitted on every step with the gains
 * (or, with refit, every nominal parameter a rig test identifies): for the
 * report's values and intervals. */
static ml_status final_fit(diag_data *dd, const mount_params *p0, const effect_set *e0, const combo *from,
                           unsigned mask, int refit, fctx *c, fit_result *fr, score *sc, ml_err *e)
{
    fctx_init(c, dd, from ? &from->p : p0, from ? &from->eff : e0, SUB_ALL);
    add_effects(c, mask);
    add_gains(c, dd->tests);
    if (refit)
        add_refit(c, dd->tests);
    ml_status st = fctx_fit(c, fr, e);
    if (st == ML_OK)
        st = score_model(dd, &c->p, &c->eff, c->np, sc, e);
    return st;
}

static void report_effects(diag_report *r, const fctx *c, const fit_result *fr, unsigned mask)
{
    for (int i = 0; i < EFF_ALL && r->neffects < DIAG_MAX_EFFECTS + 1; i++) {
        if (!(mask >> i & 1u))
            continue;
        diag_effect *de = &r->effects[r->neffects++];
        memset(de, 0, sizeof *de);
        de->id = (effect_id)i;
        for (int k = 0; k < c->np; k++)
            if (c->slot[k].effect == i) {
                int j = c->slot[k].idx;
                de->v[j] = fr->x[k];
                de->ci_lo[j] = fr->ci_lo[k];
                de->ci_hi[j] = fr->ci_hi[k];
                if (i == EFF_COULOMB_FRICTION) { /* the square wave's own approximation (docs/diagnose.md) */
                    de->ci_lo[j] /= 1 + COULOMB_MODEL_ERR;
                    de->ci_hi[j] *= 1 + COULOMB_MODEL_ERR;
                }
            }
    }
}

/* An explanation fitted on every step (c, fr, sc) into a: its effects with
 * their intervals, the nominal parameters that moved (refit). */
static void alt_fill(diag_alt *a, diag_report *r, const fctx *c, const fit_result *fr, const score *sc,
                     unsigned mask, int refit, const mount_params *p0)
{
    memset(a, 0, sizeof *a);
    a->mask = mask;
    a->refit = refit;
    a->gap = sc->gap;
    a->bic = sc->bic;
    a->p = c->p;
    a->eff = c->eff;
    int ne = r->neffects, nr = r->nrefit;
    report_effects(r, c, fr, mask);
    for (int i = ne; i < r->neffects && a->neffects < DIAG_MAX_EFFECTS; i++)
        a->effects[a->neffects++] = r->effects[i];
    r->neffects = ne;
    if (refit) {
        note_moved(r, c, fr, p0);
        for (int i = nr; i < r->nrefit; i++) {
            a->refit_idx[a->nrefit] = r->refit_idx[i];
            a->refit_val[a->nrefit++] = r->refit_val[i];
        }
        r->nrefit = nr;
    }
}

/* Masks neither of which holds the other: rival explanations (a superset
 * that adds an effect doing nothing, or a subset, is the same explanation). */
static int rival_masks(unsigned a, unsigned b) { return (a & ~b) && (b & ~a); }

/* ---- the workflow ------------------------------------------------------ */

static void line_report(diag_data *dd, diag_report *r, int named)
{
    const interfere_line *l = &dd->line;
    diag_line *o = &r->line;
    o->found = l->found;
    o->named = named;
    o->amp = l->amp;
    o->f_hz = l->f_hz;
    o->phase = l->phase;
    double se[3] = {l->se_amp, l->se_f, l->se_phase}, v[3] = {l->amp, l->f_hz, l->phase};
    for (int k = 0; k < 3; k++) {
        o->ci_lo[k] = v[k] - 1.96 * se[k];
        o->ci_hi[k] = v[k] + 1.96 * se[k];
    }
    o->dchi2 = l->dchi2;
    o->threshold = l->threshold;
    o->amp_limit = l->amp_limit;
    o->sigma_raw = l->sigma_raw;
    o->sigma_clean = l->sigma_clean;
}

ml_status diagnose_run(diag_data *dd, const mount_params *p0, const effect_set *e0, const diag_opts *opts,
                       diag_report *r, ml_err *e)
{
    memset(r, 0, sizeof *r);
    r->p_before = r->p_after = *p0;
    r->eff_before = r->eff_after = *e0;
    r->nsteps = dd->n;
    r->nterms = dd->nterms;
    r->nskipped = dd->nskipped;
    r->tests_seen = (int)dd->tests;
    r->gap_sd = 1 / (2 * sqrt((double)dd->nterms));
    for (size_t i = 0; i < dd->n; i++)
        memset(&dd->s[i].warm, 0, sizeof dd->s[i].warm);
    /* the line the model in force has, if it is the one in the data */
    const interfere_line *ln = &dd->line;
    int model_line = effects_is_on(e0, EFF_INTERFERENCE);
    const double *mv = e0->v[EFF_INTERFERENCE];
    int line_match = model_line && ln->found && fabs(mv[1] - ln->f_hz) <= fmax(5 * ln->se_f, 1e-3);
    set_line(dd, line_match, mv[0], mv[2]);
    score s0;
    ml_status st = score_model(dd, p0, e0, 0, &s0, e);
    if (st != ML_OK)
        return ml_err_prefix(e, "diagnose: the model in force: ");
    r->gap_before = r->gap_after = r->gap_best = s0.gap;
    r->bic_before = s0.bic;
    diagnose_gap(dd, p0, e0, 1, &r->gap_fund_before, e);
    diag_describe(dd, p0, e0, r);
    /* interference: found in the samples, taken out of everything that follows */
    int line_named = ln->found && !line_match;
    line_report(dd, r, line_named);
    effect_set e1 = *e0;
    if (line_named) {
        r->line.gap_raw = s0.gap;
        set_line(dd, 1, ln->amp, ln->phase);
        effects_enable(&e1, EFF_INTERFERENCE);
        e1.v[EFF_INTERFERENCE][0] =
            fmin(fmax(ln->amp, effects_table[EFF_INTERFERENCE].p[0].lo), effects_table[EFF_INTERFERENCE].p[0].hi);
        e1.v[EFF_INTERFERENCE][1] = ln->f_hz;
        e1.v[EFF_INTERFERENCE][2] = ln->phase;
        if (score_model(dd, p0, &e1, 0, &s0, e) != ML_OK)
            return ml_err_prefix(e, "diagnose: the model in force: ");
        path_add(r, LINE_BIT, 0, s0.gap, NAN, -(ln->dchi2 - 3 * log((double)ln->nsteps)));
    }
    /* every written candidate must evaluate at its starting values: a term
     * that divides by zero or blows up is the file's error, said as such */
    for (int id = EFF_COUNT; id < EFF_ALL; id++) {
        if (!effects_user(&e1, id) || effects_is_on(&e1, (effect_id)id))
            continue;
        effect_set et = e1;
        effects_enable(&et, (effect_id)id);
        ml_err we = {0};
        if (diag_predict_all(dd, p0, &et, &we) != ML_OK)
            return ml_err_set(e, we.code == ML_EINVAL ? ML_EINVAL : ML_ENUMERIC,
                              "diagnose: written effect %s at its starting values: %s",
                              effects_desc(&e1, id)->name, we.msg);
    }
    r->gap_refit = s0.gap;
    r->bic_refit = s0.bic;
    /* no search at all only when asked (opts->no_candidates): an effect can
     * earn its place (BIC) while the gap, an average over every term, still
     * sits within its own scatter */
    if (opts && opts->no_candidates && s0.gap <= DIAG_GAP_NOISE) {
        if (line_named) {
            r->verdict = DIAG_EFFECT;
            r->eff_after = e1;
            r->gap_after = s0.gap;
            r->neffects = 1;
            r->effects[0] = (diag_effect){EFF_INTERFERENCE,
                                          {ln->amp, ln->f_hz, ln->phase},
                                          {r->line.ci_lo[0], r->line.ci_lo[1], r->line.ci_lo[2]},
                                          {r->line.ci_hi[0], r->line.ci_hi[1], r->line.ci_hi[2]}};
        } else {
            r->verdict = DIAG_NONE;
        }
        diag_summarise(r);
        return ML_OK;
    }
    search *S = calloc(1, sizeof *S);
    if (!S)
        return ml_err_set(e, ML_ENOMEM, "diagnose: out of memory");
    S->dd = dd;
    S->p0 = p0;
    S->e0 = &e1;
    /* the refit: every nominal parameter, on the training steps (for the
     * held-out score), then on all */
    fctx rc, rca;
    fit_result rfr, rfra;
    score sref = {INFINITY, INFINITY, INFINITY, INFINITY}, sref_all = sref;
    ml_err fe = {0};
    fctx_init(&rc, dd, p0, &e1, SUB_TRAIN);
    add_refit(&rc, dd->tests);
    if (fctx_fit(&rc, &rfr, &fe) == ML_OK)
        score_model(dd, &rc.p, &rc.eff, rc.np, &sref, &fe);
    fctx_init(&rca, dd, &rc.p, &e1, SUB_ALL);
    add_refit(&rca, dd->tests);
    int refit_ok =
        fctx_fit(&rca, &rfra, &fe) == ML_OK && score_model(dd, &rca.p, &rca.eff, rca.np, &sref_all, &fe) == ML_OK;
    if (refit_ok) {
        r->gap_refit = sref_all.gap;
        r->bic_refit = sref_all.bic;
    }
    /* the gains alone: every candidate's baseline */
    const combo *g0 = fit_combo(S, 0, NULL);
    const combo *best = NULL;
    int maxe = opts && opts->max_effects > 0 ? opts->max_effects : DIAG_MAX_EFFECTS;
    if (g0 && g0->ok && !(opts && opts->no_candidates))
        best = run_search(S, g0, maxe, fmax(1.3, 1 + 8 * r->gap_sd),
                          refit_ok && sref_all.gap <= DIAG_GAP_CLOSE ? 3.0 : INFINITY, r);
    /* the verdict */
    fctx cf;
    fit_result ffr;
    score sfin;
    int have_c = 0, closes_c = 0, closes_r = refit_ok && sref_all.gap <= DIAG_GAP_CLOSE;
    if (best) {
        ml_err ee = {0};
        have_c =
            final_fit(dd, p0, &e1, best, best->mask, 0, &cf, &ffr, &sfin, &ee) == ML_OK && fit_pinned(&cf, &ffr);
        closes_c = have_c && sfin.gap <= DIAG_GAP_CLOSE;
    }
    r->gap_best = fmin(s0.gap, refit_ok ? sref_all.gap : INFINITY);
    r->best_refit = refit_ok && sref_all.gap < s0.gap;
    if (have_c && sfin.gap < r->gap_best) {
        r->gap_best = sfin.gap;
        r->best_mask = best->mask;
        r->best_refit = 0;
    }
    int beats_r = 1;
    if (closes_c && closes_r) { /* both close: the effects must beat the refit, and hold on top of it */
        fctx cr;
        fit_result crr;
        score scr;
        ml_err ee = {0};
        beats_r = best->sc.bic + DIAG_DBIC < sref.bic && best->sc.gap_held < sref.gap_held &&
                  final_fit(dd, p0, &e1, best, best->mask, 1, &cr, &crr, &scr, &ee) == ML_OK &&
                  scr.bic + DIAG_DBIC < sref_all.bic;
    }
    /* a refit that pins none of the parameters it moved fits the noise with
     * its freedom, not a mechanism: it is no rival to effects that close */
    int refit_moves = 0;
    if (closes_r) {
        int nr = r->nrefit;
        note_moved(r, &rca, &rfra, p0);
        refit_moves = r->nrefit > nr;
        r->nrefit = nr;
    }
    if (closes_c && !beats_r && !refit_moves)
        beats_r = 1;
    /* the rivals of the best combination: others that earn their place, close
     * the gap and come within the naming margin of its BIC */
    if (closes_c && beats_r) {
        alt_fill(&r->alt[0], r, &cf, &ffr, &sfin, best->mask, 0, p0);
        r->nalt = 1;
        for (int i = 0; i < S->n && r->nalt < DIAG_MAX_ALT; i++) {
            combo *cb = &S->c[i];
            if (!cb->ok || !cb->mask || !rival_masks(cb->mask, best->mask) || !(cb->sc.gap <= DIAG_GAP_CLOSE) ||
                !(cb->sc.bic < best->sc.bic + DIAG_DBIC) || !(cb->sc.gap_held < g0->sc.gap_held) || !earns(S, cb))
                continue;
            int dup = 0;
            for (int a = 1; a < r->nalt; a++)
                dup |= !rival_masks(r->alt[a].mask, cb->mask);
            fctx ca;
            fit_result car;
            score sca;
            ml_err ee = {0};
            S->fits++;
            if (dup || final_fit(dd, p0, &e1, cb, cb->mask, 0, &ca, &car, &sca, &ee) != ML_OK ||
                !fit_pinned(&ca, &car) || !(sca.gap <= DIAG_GAP_CLOSE) || !(sca.bic < sfin.bic + DIAG_DBIC))
                continue;
            alt_fill(&r->alt[r->nalt++], r, &ca, &car, &sca, cb->mask, 0, p0);
        }
        /* and the refit, when it pins what it moved and the effects do not beat it clearly */
        if (closes_r && refit_moves && !(sfin.bic + DIAG_DBIC < sref_all.bic) && r->nalt < DIAG_MAX_ALT)
            alt_fill(&r->alt[r->nalt++], r, &rca, &rfra, &sref_all, 0, 1, p0);
    } else if (closes_c && closes_r && refit_moves && !(sref_all.bic + DIAG_DBIC < sfin.bic) &&
               sref_all.bic + DIAG_DBIC < s0.bic) {
        /* the refit does not beat the effects clearly either: both explain */
        alt_fill(&r->alt[0], r, &rca, &rfra, &sref_all, 0, 1, p0);
        alt_fill(&r->alt[1], r, &cf, &ffr, &sfin, best->mask, 0, p0);
        r->nalt = 2;
    }
    S->fits += 2;
    if (r->nalt >= 2) {
        for (int a = 0; a < r->nalt; a++) /* best first */
            for (int b = a + 1; b < r->nalt; b++)
                if (r->alt[b].bic < r->alt[a].bic) {
                    diag_alt t = r->alt[a];
                    r->alt[a] = r->alt[b];
                    r->alt[b] = t;
                }
        r->verdict = DIAG_AMBIGUOUS;
        r->p_after = *p0;
        r->eff_after = e1;
        r->gap_after = r->alt[0].gap;
        r->gap_best = r->alt[0].gap;
        r->best_mask = r->alt[0].mask;
        r->best_refit = r->alt[0].refit;
        diag_separation(dd, r);
    } else if (closes_c && beats_r) {
        r->nalt = 0;
        r->verdict = DIAG_EFFECT;
        r->p_after = cf.p;
        r->eff_after = cf.eff;
        r->gap_after = sfin.gap;
        report_effects(r, &cf, &ffr, best->mask);
        note_moved(r, &cf, &ffr, p0);
    } else {
        /* the effects with the refit together, when neither alone closes */
        int done = 0;
        if (have_c && !closes_c && !closes_r) {
            fctx cr;
            fit_result crr;
            score scr;
            ml_err ee = {0};
            if (final_fit(dd, p0, &e1, best, best->mask, 1, &cr, &crr, &scr, &ee) == ML_OK) {
                S->fits++;
                if (scr.gap < r->gap_best) {
                    r->gap_best = scr.gap;
                    r->best_mask = best->mask;
                    r->best_refit = 1;
                }
                if (scr.gap <= DIAG_GAP_CLOSE && scr.bic + DIAG_DBIC < sref_all.bic && fit_pinned(&cr, &crr)) {
                    r->verdict = DIAG_EFFECT;
                    r->p_after = cr.p;
                    r->eff_after = cr.eff;
                    r->gap_after = scr.gap;
                    report_effects(r, &cr, &crr, best->mask);
                    note_moved(r, &cr, &crr, p0);
                    path_add(r, best->mask, 1, scr.gap, scr.bic, scr.bic - sref_all.bic);
                    done = 1;
                }
            }
        }
        if (!done && closes_r && sref_all.bic + DIAG_DBIC < s0.bic) {
            note_moved(r, &rca, &rfra, p0);
            if (r->nrefit > 0) {
                r->verdict = DIAG_REFIT;
                r->p_after = rca.p;
                r->eff_after = e1;
                r->gap_after = sref_all.gap;
                done = 1;
            }
        }
        if (!done) {
            r->nrefit = 0;
            r->verdict = s0.gap <= DIAG_GAP_NOISE ? DIAG_NONE : DIAG_UNEXPLAINED;
            r->p_after = *p0;
            r->eff_after = e1;
            r->gap_after = s0.gap;
        }
    }
    if (line_named) { /* the line is an effect named whatever else the verdict says */
        if (r->verdict == DIAG_NONE || r->verdict == DIAG_REFIT)
            r->verdict = DIAG_EFFECT;
        if (r->verdict == DIAG_EFFECT && r->neffects < DIAG_MAX_EFFECTS + 1) {
            memmove(&r->effects[1], &r->effects[0], sizeof r->effects[0] * (size_t)r->neffects);
            r->effects[0] = (diag_effect){EFF_INTERFERENCE,
                                          {ln->amp, ln->f_hz, ln->phase},
                                          {r->line.ci_lo[0], r->line.ci_lo[1], r->line.ci_lo[2]},
                                          {r->line.ci_hi[0], r->line.ci_hi[1], r->line.ci_hi[2]}};
            r->neffects++;
            effects_enable(&r->eff_after, EFF_INTERFERENCE);
            memcpy(r->eff_after.v[EFF_INTERFERENCE], e1.v[EFF_INTERFERENCE], sizeof e1.v[0]);
        }
    }
    if (r->verdict == DIAG_NONE)
        diag_detection_limits(dd, p0, e0, r);
    /* none or unexplained with the first round's two best candidates each
     * earning something and within the naming margin of each other: the two
     * hypotheses an experiment should separate (core/nextexp) */
    if ((r->verdict == DIAG_NONE || r->verdict == DIAG_UNEXPLAINED) && r->ncand >= 2 && r->cand[0].ok &&
        r->cand[1].ok && r->cand[0].dbic < -DIAG_DBIC && r->cand[1].dbic < -DIAG_DBIC &&
        r->cand[1].bic < r->cand[0].bic + DIAG_DBIC) {
        r->nalt = 0;
        for (int k = 0; k < 2; k++) {
            const combo *cb = find_combo(S, 1u << r->cand[k].id);
            if (!cb || !cb->ok)
                break;
            diag_alt *a = &r->alt[r->nalt++];
            memset(a, 0, sizeof *a);
            a->mask = cb->mask;
            a->gap = cb->sc.gap;
            a->bic = cb->sc.bic;
            a->p = cb->p;
            a->eff = cb->eff;
            a->neffects = 1;
            a->effects[0].id = r->cand[k].id;
            memcpy(a->effects[0].v, cb->eff.v[r->cand[k].id], sizeof a->effects[0].v);
        }
        if (r->nalt < 2)
            r->nalt = 0;
    }
    if (r->verdict == DIAG_UNEXPLAINED) { /* what the best model still misses */
        mount_params pb = *p0;
        effect_set eb = e1;
        if (r->best_mask && have_c) {
            pb = cf.p;
            eb = cf.eff;
        } else if (r->best_refit) {
            pb = rca.p;
        }
        r->nwhere = 0;
        diag_describe(dd, &pb, &eb, r);
    }
    if (r->nwritten > 0) { /* what the catalogue alone reached, for "with and without" */
        const unsigned written = ~((1u << EFF_COUNT) - 1u);
        r->gap_catalogue = fmin(s0.gap, refit_ok ? sref_all.gap : INFINITY);
        for (int i = 0; i < S->n; i++)
            if (S->c[i].ok && !(S->c[i].mask & written))
                r->gap_catalogue = fmin(r->gap_catalogue, S->c[i].sc.gap);
        if (r->verdict == DIAG_EFFECT && !(effects_user_on(&r->eff_after) & written))
            r->gap_catalogue = fmin(r->gap_catalogue, r->gap_after);
    }
    r->fits = S->fits + 2;
    free(S);
    diag_summarise(r);
    return ML_OK;
}

ml_status diagnose_session(const dataset *d, const mount_params *p, const effect_set *eff, diag_report *r,
                           ml_err *e)
{
    diag_data *dd = NULL;
    ml_status st = diagnose_prepare(d, &dd, e);
    if (st == ML_OK)
        st = diagnose_run(dd, p, eff, NULL, r, e);
    diagnose_free(dd);
    return st;
}

void diagnose_extended_model(const diag_report *r, mount_params *p, effect_set *eff)
{
    *p = r->p_after;
    *eff = r->eff_after;
}
