/*
 * diagnose.c - gap, where, refit, candidates, verdict (effects.md; docs/diagnose.md).
 *
 * The data are analysed once (diagnose_prepare: a phasor_step per step, its
 * harmonics rotated to the input's phase so they compare with predict.h's);
 * everything after is model evaluation on those numbers.  A model is
 * evaluated only on the steps of the tests it can change (effects_table's
 * `shows`), and with a per-step warm start for the harmonic balance; the
 * closed forms cost a microsecond a step, the balance tens, the end stop's
 * time integration about a millisecond, so the catalogue costs seconds.
 *
 * Residual components: Re and Im of (measured - predicted)/se for the
 * fundamental and harmonics 2..5 of every step; their sum of squares is a
 * chi-square (BIC, fits).  The reported gap is sqrt(sum |d|^2/(2 se^2) / m)
 * over the fundamentals and the harmonics the data resolve (a fixed set per
 * session, so gaps of different models compare).
 */
#include "core/diagnose.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/fit.h"
#include "core/mount.h"
#include "core/phasor.h"
#include "core/predict.h"

#define NH PREDICT_NHARM

typedef struct dstep {
    mount_test test;
    int run_no, step_no, held;   /* held: odd step numbers, kept out of the fits */
    double freq_hz, bias_a, osc_a, disp_mm;
    predict_point pt;
    double complex meas[NH];     /* harmonic k+1 per input amplitude, input phase 0 */
    double se[NH], se_out0;      /* per component; se_out0: output-only, fundamental */
    int use[NH];                 /* in the reported gap */
    double complex pred[NH];     /* scratch: the model under evaluation */
    predict_warm warm;
} dstep;

struct diag_data {
    size_t n;
    dstep *s;
    unsigned tests;              /* EFF_SHOWS_* bits present */
    size_t nterms;               /* reported-gap terms */
    size_t nskipped;             /* steps the analysis refused */
    char skip_msg[200];          /* why, for the last of them */
};

static unsigned test_bit(mount_test t)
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
    default:
        return 0;
    }
}

const char *diagnose_verdict_name(diag_verdict v)
{
    return v == DIAG_EFFECT ? "effect" : v == DIAG_REFIT ? "refit" : "none";
}

size_t diagnose_nsteps(const diag_data *dd) { return dd->n; }
size_t diagnose_nskipped(const diag_data *dd) { return dd->nskipped; }

void diagnose_free(diag_data *dd)
{
    if (!dd)
        return;
    free(dd->s);
    free(dd);
}

ml_status diagnose_prepare(const dataset *d, diag_data **out, ml_err *e)
{
    *out = NULL;
    size_t cap = ds_count_steps(d);
    diag_data *dd = calloc(1, sizeof *dd);
    if (!dd || !(dd->s = calloc(cap ? cap : 1, sizeof *dd->s))) {
        free(dd);
        return ml_err_set(e, ML_ENOMEM, "diagnose: out of memory for %zu steps", cap);
    }
    for (size_t r = 0; r < d->nruns; r++) {
        const ds_run *run = &d->runs[r];
        if (run->test != TEST_STIFFNESS && run->test != TEST_ACTUATOR)
            continue;
        for (size_t i = 0; i < run->nsteps; i++) {
            const ds_step *st = &run->steps[i];
            phasor_step ps;
            ml_err pe = {0};
            ml_status as = phasor_analyse(d, run, st, NH, &ps, &pe);
            if (as == ML_EINVAL) { /* a step with no usable input (a dropped window): leave it out */
                dd->nskipped++;
                snprintf(dd->skip_msg, sizeof dd->skip_msg, "%s", pe.msg);
                continue;
            }
            if (as != ML_OK) {
                diagnose_free(dd);
                return ml_err_set(e, pe.code, "diagnose: %s", pe.msg);
            }
            dstep *s = &dd->s[dd->n++];
            memset(s, 0, sizeof *s);
            s->test = run->test;
            s->run_no = run->run_no;
            s->step_no = st->step_no;
            s->held = st->step_no % 2 == 0;
            s->freq_hz = st->freq_hz;
            s->bias_a = st->bias_a;
            s->osc_a = st->osc_a;
            s->disp_mm = st->disp_amp_mm;
            s->pt = (predict_point){run->test, st->freq_hz, st->bias_a, ps.in_amp, 0};
            /* phasor.h divides harmonic k by the input's fundamental; predict.h
             * puts the input's phase at 0: rotate harmonic k+1 by k times the
             * input's phase as well (se is invariant under rotation). */
            double complex u = ps.in.ph[0] / cabs(ps.in.ph[0]);
            for (int k = 0; k < NH; k++) {
                s->meas[k] = ps.h[k].v * cpow(conj(u), k);
                s->se[k] = ps.h[k].se;
                s->use[k] = k == 0 || cabs(s->meas[k]) >= PHASOR_RESOLVED * s->se[k];
                dd->nterms += (size_t)s->use[k];
            }
            s->se_out0 = ps.h[0].se_out;
            dd->tests |= test_bit(run->test);
        }
    }
    if (dd->n == 0) {
        ml_err_set(e, ML_EINVAL, "diagnose: the session has no stiffness or actuator step to compare%s%s",
                   dd->nskipped ? ": " : "", dd->nskipped ? dd->skip_msg : "");
        diagnose_free(dd);
        return ML_EINVAL;
    }
    *out = dd;
    return ML_OK;
}

/* ---- model evaluation -------------------------------------------------- */

enum { SUB_ALL, SUB_TRAIN, SUB_HELD };

static int in_subset(const dstep *s, unsigned mask, int sub)
{
    if (!(test_bit(s->test) & mask))
        return 0;
    return sub == SUB_ALL || (sub == SUB_TRAIN ? !s->held : s->held);
}

/* Predictions into s->pred for the steps in (mask, sub). */
static ml_status predict_steps(diag_data *dd, const mount_params *p, const effect_set *eff, unsigned mask,
                               int sub, ml_err *e)
{
    for (size_t i = 0; i < dd->n; i++) {
        dstep *s = &dd->s[i];
        if (!in_subset(s, mask, sub))
            continue;
        ml_status st = predict_point_response(p, eff, &s->pt, &s->warm, s->pred, e);
        if (st != ML_OK)
            return st;
    }
    return ML_OK;
}

/* Sums over the steps in (mask, sub) of the current s->pred. */
typedef struct sums {
    double chi2;     /* every component, (d/se)^2 */
    size_t ncomp;
    double g2;       /* reported terms, |d|^2 / (2 se^2) */
    size_t nterm;
} sums;

static sums sum_steps(const diag_data *dd, unsigned mask, int sub)
{
    sums z = {0, 0, 0, 0};
    for (size_t i = 0; i < dd->n; i++) {
        const dstep *s = &dd->s[i];
        if (!in_subset(s, mask, sub))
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
    ml_status st = predict_steps(dd, p, eff, EFF_SHOWS_ALL, SUB_ALL, e);
    if (st != ML_OK)
        return st;
    if (!fund_only) {
        *gap = sums_gap(sum_steps(dd, EFF_SHOWS_ALL, SUB_ALL));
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
    int effect;        /* -1: nominal parameter `idx`; else effect id, parameter idx */
    int idx;
} fslot;

typedef struct fctx {
    diag_data *dd;
    mount_params p;
    effect_set eff;
    int np;
    fslot slot[FIT_MAX_P];
    unsigned mask;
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
    ml_status st = predict_steps(c->dd, &p, &eff, c->mask, c->sub, e);
    if (st != ML_OK)
        return st;
    size_t j = 0;
    for (size_t i = 0; i < c->dd->n; i++) {
        const dstep *s = &c->dd->s[i];
        if (!in_subset(s, c->mask, c->sub))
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
        n += (size_t)in_subset(&c->dd->s[i], c->mask, c->sub) * 2 * NH;
    return n;
}

static void slot_param(const fctx *c, int k, fit_param *fp)
{
    const fslot *s = &c->slot[k];
    if (s->effect < 0) {
        const param_desc *d = &params_table[s->idx];
        *fp = (fit_param){d->name, params_get(&c->p, s->idx), d->lo, d->hi, 1};
    } else {
        const effect_param_desc *d = &effects_table[s->effect].p[s->idx];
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
    fit_opts o = {40, 1e-7};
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
    ml_status st = predict_steps(dd, p, eff, EFF_SHOWS_ALL, SUB_ALL, e);
    if (st != ML_OK)
        return st;
    sums all = sum_steps(dd, EFF_SHOWS_ALL, SUB_ALL), held = sum_steps(dd, EFF_SHOWS_ALL, SUB_HELD);
    sc->gap = sums_gap(all);
    sc->gap_held = sums_gap(held);
    sc->chi2 = all.chi2;
    sc->bic = all.chi2 + k * log((double)all.ncomp);
    return ML_OK;
}

/* ---- refit ------------------------------------------------------------- */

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

static ml_status do_refit(diag_data *dd, const mount_params *p0, const effect_set *e0, int sub, fctx *c,
                          fit_result *fr, ml_err *e)
{
    memset(c, 0, sizeof *c);
    c->dd = dd;
    c->p = *p0;
    c->eff = *e0;
    c->mask = EFF_SHOWS_ALL;
    c->sub = sub;
    for (int i = 0; i < PARAM_COUNT; i++)
        if (refit_param(i, dd->tests))
            add_slot(c, -1, i);
    return fctx_fit(c, fr, e);
}

/* ---- candidates -------------------------------------------------------- */

/* The nominal parameters an effect's fit frees with it: the gain of the
 * tests it shows in (G_s for the actuator, K_r and B_r for stiffness), so
 * that an effect is not penalised for a scale error it would otherwise have
 * to fake.  square_law replaces G_s, so G_s stays out there. */
static void add_interacting(fctx *c, effect_id id, unsigned tests)
{
    unsigned sh = effects_table[id].shows & tests;
    if ((sh & EFF_SHOWS_ACTUATOR) && id != EFF_SQUARE_LAW && !effects_is_on(&c->eff, EFF_SQUARE_LAW))
        add_slot(c, -1, params_find("G_s"));
    if (sh & EFF_SHOWS_STIFFNESS) {
        add_slot(c, -1, params_find("K_r"));
        add_slot(c, -1, params_find("B_r"));
    }
}

/* Coarse scan of effect id's parameters (others as in c) on c's subset;
 * leaves the best point in c->eff. */
static void scan_effect(fctx *c, effect_id id)
{
    const effect_desc *d = &effects_table[id];
    int ng = d->nparams == 1 ? 9 : 6;
    double best = INFINITY, bv[EFFECT_MAX_PARAMS];
    memcpy(bv, c->eff.v[id], sizeof bv);
    int total = d->nparams == 1 ? ng : ng * ng;
    for (int g = 0; g < total; g++) {
        effect_set eff = c->eff;
        for (int k = 0; k < d->nparams; k++) {
            int gi = k == 0 ? g % ng : g / ng;
            double f = (gi + 0.5) / ng;
            const effect_param_desc *pd = &d->p[k];
            eff.v[id][k] = pd->log_scale ? pow(10, log10(pd->lo) + f * (log10(pd->hi) - log10(pd->lo)))
                                         : pd->lo + f * (pd->hi - pd->lo);
        }
        ml_err e = {0};
        if (predict_steps(c->dd, &c->p, &eff, c->mask, c->sub, &e) != ML_OK)
            continue;
        double chi2 = sum_steps(c->dd, c->mask, c->sub).chi2;
        if (chi2 < best) {
            best = chi2;
            memcpy(bv, eff.v[id], sizeof bv);
        }
    }
    memcpy(c->eff.v[id], bv, sizeof bv);
}

/* Fit effect id on top of (p, eff) (whose switched-on effects are refitted
 * too) on the training steps and score it. */
static void try_candidate(diag_data *dd, const mount_params *p, const effect_set *eff, effect_id id,
                          diag_candidate *cd, fctx *out)
{
    memset(cd, 0, sizeof *cd);
    cd->id = id;
    cd->gap = cd->gap_held = cd->bic = INFINITY;
    fctx c;
    memset(&c, 0, sizeof c);
    c.dd = dd;
    c.p = *p;
    c.eff = *eff;
    effects_enable(&c.eff, id);
    c.sub = SUB_TRAIN;
    /* every step, not only those of the tests effects_table says the effect
     * shows in: that column says where it is visible, not where the
     * equations act (bottom_out's plunger also travels, about 1.1 mm per mm
     * of shaker, in a stiffness test), and a model scored on steps it was
     * not fitted on would be judged unfairly.  The closed forms make the
     * extra steps nearly free. */
    c.mask = EFF_SHOWS_ALL;
    for (int i = 0; i < EFF_COUNT; i++)
        if (effects_is_on(&c.eff, (effect_id)i)) {
            for (int k = 0; k < effects_table[i].nparams; k++)
                add_slot(&c, i, k);
            add_interacting(&c, (effect_id)i, dd->tests);
        }
    scan_effect(&c, id);
    fit_result fr;
    ml_err e = {0};
    if (fctx_fit(&c, &fr, &e) != ML_OK)
        return;
    score sc;
    if (score_model(dd, &c.p, &c.eff, c.np, &sc, &e) != ML_OK)
        return;
    cd->ok = 1;
    cd->gap = sc.gap;
    cd->gap_held = sc.gap_held;
    cd->bic = sc.bic;
    memcpy(cd->v, c.eff.v[id], sizeof cd->v);
    if (out)
        *out = c;
}

static int cand_cmp(const void *a, const void *b)
{
    const diag_candidate *x = a, *y = b;
    return (x->bic > y->bic) - (x->bic < y->bic);
}

/* ---- where ------------------------------------------------------------- */

static const char *ordinal(int k) { return k == 1 ? "2nd" : k == 2 ? "3rd" : k == 3 ? "4th" : "5th"; }

static void where_add(diag_report *r, mount_test t, double f0, double f1, double b0, double b1, const char *what)
{
    if (r->nwhere >= DIAG_MAX_WHERE)
        return;
    diag_where *w = &r->where[r->nwhere++];
    w->test = t;
    w->f_lo = f0;
    w->f_hi = f1;
    w->b_lo = b0;
    w->b_hi = b1;
    snprintf(w->what, sizeof w->what, "%s", what);
}

/* Describe the fundamental's significant residuals of one test, and the
 * harmonics the model misses, from s->pred of the model in force. */
static void where_test(const diag_data *dd, mount_test t, diag_report *r)
{
    const char *tn = mount_test_name(t);
    const char *qty = t == TEST_STIFFNESS ? "stiffness" : "force per ampere";
    double f0 = INFINITY, f1 = 0, b0 = INFINITY, b1 = 0;
    int nsig = 0, nlag = 0, nlead = 0, nlow = 0, nhigh = 0, nall = 0;
    double sx = 0, sy = 0, sxx = 0, sxy = 0; /* phase error vs log f */
    int runs_sig[64] = {0}, runs_all[64] = {0};
    for (size_t i = 0; i < dd->n; i++) {
        const dstep *s = &dd->s[i];
        if (s->test != t)
            continue;
        nall++;
        int rn = s->run_no & 63;
        runs_all[rn] = 1;
        double nr = sqrt(phasor_nres2(s->meas[0], s->se[0], s->pred[0]));
        if (!(nr > 3.0))
            continue;
        nsig++;
        runs_sig[rn] = 1;
        f0 = fmin(f0, s->freq_hz);
        f1 = fmax(f1, s->freq_hz);
        b0 = fmin(b0, s->bias_a);
        b1 = fmax(b1, s->bias_a);
        double complex rel = s->meas[0] / s->pred[0];
        double dph = carg(rel), dmag = cabs(rel) - 1;
        /* which part of the residual dominates, in standard errors */
        double se_ph = s->se[0] / cabs(s->pred[0]), se_mag = se_ph;
        if (fabs(dph) / se_ph > 3)
            dph < 0 ? nlag++ : nlead++;
        if (fabs(dmag) / se_mag > 3)
            dmag < 0 ? nlow++ : nhigh++;
        double x = log(s->freq_hz), y = fabs(dph);
        sx += x, sy += y, sxx += x * x, sxy += x * y;
    }
    if (nsig >= 2 && nsig * 5 >= nall) {
        int every = 1, nr_all = 0;
        for (int k = 0; k < 64; k++) {
            nr_all += runs_all[k];
            if (runs_all[k] && !runs_sig[k])
                every = 0;
        }
        double slope = (nsig * sxy - sx * sy) / fmax(nsig * sxx - sx * sx, 1e-30);
        char what[DIAG_TEXT], part[96] = "";
        if (nlag + nlead >= nlow + nhigh)
            snprintf(part, sizeof part, "force %s more than predicted", nlag >= nlead ? "lags" : "leads");
        else
            snprintf(part, sizeof part, "%s %s than predicted", qty, nlow >= nhigh ? "lower" : "higher");
        snprintf(what, sizeof what, "%s%s%s", part, slope > 0 && nsig >= 3 ? ", growing with frequency" : "",
                 every && nr_all > 1 ? (t == TEST_STIFFNESS ? ", in every stiffness run" : ", in every actuator run")
                                     : "");
        where_add(r, t, f0, f1, b0, b1, what);
    }
    /* harmonics the data resolve and the model does not predict */
    for (int k = 1; k < NH; k++) {
        double best = 0, hf0 = INFINITY, hf1 = 0, hb0 = INFINITY, hb1 = 0;
        int n = 0;
        for (size_t i = 0; i < dd->n; i++) {
            const dstep *s = &dd->s[i];
            if (s->test != t || !s->use[k])
                continue;
            double d = cabs(s->meas[k] - s->pred[k]);
            if (d < PHASOR_RESOLVED * s->se[k] || cabs(s->pred[k]) > 0.5 * cabs(s->meas[k]))
                continue;
            n++;
            best = fmax(best, cabs(s->meas[k]) / cabs(s->meas[0]));
            hf0 = fmin(hf0, s->freq_hz);
            hf1 = fmax(hf1, s->freq_hz);
            hb0 = fmin(hb0, s->bias_a);
            hb1 = fmax(hb1, s->bias_a);
        }
        if (n >= 2) {
            char what[DIAG_TEXT];
            snprintf(what, sizeof what, "%s harmonic up to %.2g%% of the fundamental where the model predicts %s",
                     ordinal(k), 100 * best, "none");
            where_add(r, t, hf0, hf1, hb0, hb1, what);
        }
    }
    (void)tn;
}

/* Stiffness peak against amplitude: measured and predicted peaks per run. */
static void where_peaks(const diag_data *dd, diag_report *r)
{
    double amp[16], pk_m[16], pk_p[16], se[16], f0 = INFINITY, f1 = 0;
    int nr = 0, last = -1;
    for (size_t i = 0; i < dd->n && nr <= 16; i++) {
        const dstep *s = &dd->s[i];
        if (s->test != TEST_STIFFNESS)
            continue;
        if (s->run_no != last) {
            if (nr == 16)
                break;
            last = s->run_no;
            amp[nr] = s->disp_mm;
            pk_m[nr] = pk_p[nr] = se[nr] = 0;
            nr++;
        }
        int j = nr - 1;
        if (cabs(s->meas[0]) > pk_m[j]) {
            pk_m[j] = cabs(s->meas[0]);
            se[j] = s->se[0];
        }
        pk_p[j] = fmax(pk_p[j], cabs(s->pred[0]));
        f0 = fmin(f0, s->freq_hz);
        f1 = fmax(f1, s->freq_hz);
    }
    if (nr < 2)
        return;
    int lo = 0, hi = 0;
    for (int j = 1; j < nr; j++) {
        if (amp[j] < amp[lo])
            lo = j;
        if (amp[j] > amp[hi])
            hi = j;
    }
    if (amp[hi] <= amp[lo])
        return;
    double dm = pk_m[hi] - pk_m[lo], dp = pk_p[hi] - pk_p[lo];
    double sig = hypot(se[hi], se[lo]) * 2;
    if (fabs(dm - dp) > 5 * sig && fabs(dm - dp) > 0.005 * pk_m[lo]) {
        char what[DIAG_TEXT];
        snprintf(what, sizeof what, "stiffness peak %s at %g mm than at %g mm (%.1f vs %.1f N/mm)%s",
                 dm < 0 ? "lower" : "higher", amp[hi], amp[lo], pk_m[hi], pk_m[lo],
                 fabs(dp) < 0.5 * fabs(dm) ? "; the model predicts no change" : "");
        where_add(r, TEST_STIFFNESS, f0, f1, 1, 1, what);
    }
}

static void find_where(diag_data *dd, diag_report *r)
{
    ml_err e = {0};
    if (predict_steps(dd, &r->p_before, &r->eff_before, EFF_SHOWS_ALL, SUB_ALL, &e) != ML_OK)
        return;
    where_test(dd, TEST_STIFFNESS, r);
    where_test(dd, TEST_ACTUATOR, r);
    where_peaks(dd, r);
}

/* ---- the workflow ------------------------------------------------------ */

/* Nominal parameters of the fit that moved significantly from p0. */
static void note_moved(diag_report *r, const fctx *c, const fit_result *fr, const mount_params *p0)
{
    r->nrefit = 0;
    for (int k = 0; k < c->np; k++) {
        if (c->slot[k].effect >= 0)
            continue;
        int i = c->slot[k].idx;
        double x0 = params_get(p0, i), x = fr->x[k];
        double dl = fabs(log10(x / x0));
        if (dl > 3 * fr->se[k] && dl > log10(1.02)) {
            int j = r->nrefit++;
            r->refit_idx[j] = i;
            r->refit_val[j] = x;
            r->refit_lo[j] = fr->ci_lo[k];
            r->refit_hi[j] = fr->ci_hi[k];
        }
    }
}

/* Final fit of the accepted model on every step, for the report's values
 * and intervals. */
static ml_status final_fit(diag_data *dd, const mount_params *p0, const mount_params *p, const effect_set *eff,
                           diag_report *r, ml_err *e)
{
    fctx c;
    memset(&c, 0, sizeof c);
    c.dd = dd;
    c.p = *p;
    c.eff = *eff;
    c.sub = SUB_ALL;
    c.mask = EFF_SHOWS_ALL;
    for (int i = 0; i < EFF_COUNT; i++)
        if (effects_is_on(eff, (effect_id)i) && !effects_is_on(&r->eff_before, (effect_id)i)) {
            for (int k = 0; k < effects_table[i].nparams; k++)
                add_slot(&c, i, k);
            add_interacting(&c, (effect_id)i, dd->tests);
        }
    fit_result fr;
    ml_status st = fctx_fit(&c, &fr, e);
    if (st != ML_OK)
        return st;
    r->p_after = c.p;
    r->eff_after = c.eff;
    r->neffects = 0;
    for (int i = 0; i < EFF_COUNT && r->neffects < DIAG_MAX_EFFECTS; i++) {
        if (!effects_is_on(eff, (effect_id)i) || effects_is_on(&r->eff_before, (effect_id)i))
            continue;
        diag_effect *de = &r->effects[r->neffects++];
        de->id = (effect_id)i;
        for (int k = 0; k < c.np; k++)
            if (c.slot[k].effect == i) {
                int j = c.slot[k].idx;
                de->v[j] = fr.x[k];
                de->ci_lo[j] = fr.ci_lo[k];
                de->ci_hi[j] = fr.ci_hi[k];
            }
    }
    note_moved(r, &c, &fr, p0);
    score sc;
    st = score_model(dd, &c.p, &c.eff, c.np, &sc, e);
    if (st == ML_OK)
        r->gap_after = sc.gap;
    return st;
}

static void summarise(diag_report *r)
{
    char *b = r->summary;
    size_t n = sizeof r->summary;
    if (r->verdict == DIAG_NONE) {
        snprintf(b, n, "the model explains the data to the noise (gap %.3g)", r->gap_before);
    } else if (r->verdict == DIAG_REFIT) {
        int w = snprintf(b, n, "refitting the nominal parameters brings the gap from %.3g to %.3g:", r->gap_before,
                         r->gap_after);
        for (int j = 0; j < r->nrefit && w < (int)n; j++) {
            int i = r->refit_idx[j];
            w += snprintf(b + w, n - (size_t)w, " %s %.4g -> %.4g", params_table[i].name,
                          params_get(&r->p_before, i), r->refit_val[j]);
        }
    } else {
        int w = snprintf(b, n, "gap %.3g -> %.3g with", r->gap_before, r->gap_after);
        for (int j = 0; j < r->neffects && w < (int)n; j++) {
            const effect_desc *d = &effects_table[r->effects[j].id];
            w += snprintf(b + w, n - (size_t)w, "%s %s", j ? " and" : "", d->name);
            for (int k = 0; k < d->nparams && w < (int)n; k++)
                w += snprintf(b + w, n - (size_t)w, " %s=%.3g %s", d->p[k].name, r->effects[j].v[k], d->p[k].unit);
        }
    }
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
    for (size_t i = 0; i < dd->n; i++)
        dd->s[i].warm.valid = 0;
    score s0;
    ml_status st = score_model(dd, p0, e0, 0, &s0, e);
    if (st != ML_OK)
        return ml_err_prefix(e, "diagnose: the model in force: ");
    r->gap_before = r->gap_after = s0.gap;
    r->bic_before = s0.bic;
    diagnose_gap(dd, p0, e0, 1, &r->gap_fund_before, e);
    find_where(dd, r);
    r->gap_refit = s0.gap;
    r->bic_refit = s0.bic;
    if (s0.gap <= DIAG_GAP_NOISE) {
        r->verdict = DIAG_NONE;
        summarise(r);
        return ML_OK;
    }
    /* 2. refit: on the training steps (for the held-out check), then on all */
    fctx rc;
    fit_result rfr;
    score sref = {INFINITY, INFINITY, INFINITY, INFINITY}, sref_all = sref;
    ml_err fe = {0};
    if (do_refit(dd, p0, e0, SUB_TRAIN, &rc, &rfr, &fe) == ML_OK)
        score_model(dd, &rc.p, &rc.eff, rc.np, &sref, &fe);
    fctx rca;
    fit_result rfra;
    int refit_ok = do_refit(dd, &rc.p, e0, SUB_ALL, &rca, &rfra, &fe) == ML_OK &&
                   score_model(dd, &rca.p, &rca.eff, rca.np, &sref_all, &fe) == ML_OK;
    if (refit_ok) {
        r->gap_refit = sref_all.gap;
        r->bic_refit = sref_all.bic;
    }
    /* 3-4. candidates, round after round on top of what was accepted */
    int maxe = opts && opts->max_effects > 0 ? opts->max_effects : DIAG_MAX_EFFECTS;
    mount_params pm = *p0;
    effect_set em = *e0;
    score ref = sref; /* what a candidate must beat: the refit, then the model so far */
    if (sref_all.bic < sref.bic)
        ref.bic = sref_all.bic;
    int accepted = 0;
    double gap_now = s0.gap;
    /* a further round only while the gap is still far from the noise: each
     * costs a full catalogue, and a gap already near the noise leaves no room
     * for a second effect to be told from the model's own approximations */
    for (int round = 0; !(opts && opts->no_candidates) && round < maxe &&
                        gap_now > (round == 0 ? DIAG_GAP_NOISE : DIAG_GAP_CLOSE);
         round++) {
        diag_candidate cand[EFF_COUNT];
        fctx cf[EFF_COUNT];
        int nc = 0;
        for (int i = 0; i < EFF_COUNT; i++) {
            if (effects_is_on(&em, (effect_id)i) || !(effects_table[i].shows & dd->tests))
                continue;
            try_candidate(dd, &pm, &em, (effect_id)i, &cand[nc], &cf[nc]);
            nc++;
        }
        if (nc == 0)
            break;
        if (round == 0) {
            memcpy(r->cand, cand, sizeof(diag_candidate) * (size_t)nc);
            r->ncand = nc;
            qsort(r->cand, (size_t)nc, sizeof r->cand[0], cand_cmp);
        }
        int best = -1;
        for (int j = 0; j < nc; j++)
            if (cand[j].ok && (best < 0 || cand[j].bic < cand[best].bic))
                best = j;
        if (best < 0)
            break;
        int clear = cand[best].bic + DIAG_DBIC < ref.bic && cand[best].gap_held < ref.gap_held;
        for (int j = 0; j < nc && clear; j++)
            if (j != best && cand[j].ok && !(cand[best].bic + DIAG_DBIC < cand[j].bic))
                clear = 0;
        if (!clear)
            break;
        pm = cf[best].p;
        em = cf[best].eff;
        accepted++;
        ref.bic = cand[best].bic;
        ref.gap_held = cand[best].gap_held;
        gap_now = cand[best].gap;
    }
    if (accepted) {
        diag_report tmp = *r;
        ml_err ee = {0};
        if (final_fit(dd, p0, &pm, &em, &tmp, &ee) == ML_OK && tmp.gap_after <= DIAG_GAP_CLOSE) {
            *r = tmp;
            r->verdict = DIAG_EFFECT;
            summarise(r);
            return ML_OK;
        }
    }
    if (refit_ok) {
        r->verdict = DIAG_REFIT;
        r->p_after = rca.p;
        r->eff_after = *e0;
        r->gap_after = sref_all.gap;
        note_moved(r, &rca, &rfra, p0);
    } else {
        r->verdict = DIAG_REFIT;
        r->nrefit = 0;
    }
    summarise(r);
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

/* ---- JSON (cli.md) ----------------------------------------------------- */

/* Numbers at 6 significant digits: the form cli.md's object has always had
 * (the report is for people and for comparing verdicts, not for re-fitting). */
#define DIAG_NUM "%.6g"

static void json_pair(json_w *w, const char *key, double lo, double hi)
{
    json_write_key(w, key);
    json_open_array(w);
    json_write_numf(w, DIAG_NUM, lo);
    json_write_numf(w, DIAG_NUM, hi);
    json_close_array(w);
}

void diagnose_json_write(const diag_report *r, json_w *w)
{
    json_open_object(w);
    json_member_str(w, "verdict", diagnose_verdict_name(r->verdict));
    json_write_key(w, "effects");
    json_open_array(w);
    for (int i = 0; r->verdict == DIAG_EFFECT && i < r->neffects; i++) {
        const diag_effect *de = &r->effects[i];
        const effect_desc *d = &effects_table[de->id];
        json_open_object(w);
        json_member_str(w, "name", d->name);
        json_write_key(w, "params");
        json_open_object(w);
        for (int k = 0; k < d->nparams; k++)
            json_member_numf(w, d->p[k].name, DIAG_NUM, de->v[k]);
        json_close_object(w);
        json_write_key(w, "ci95");
        json_open_object(w);
        for (int k = 0; k < d->nparams; k++)
            json_pair(w, d->p[k].name, de->ci_lo[k], de->ci_hi[k]);
        json_close_object(w);
        json_close_object(w);
    }
    json_close_array(w);
    json_write_key(w, "refit");
    json_open_object(w);
    for (int i = 0; i < r->nrefit; i++)
        json_member_numf(w, params_table[r->refit_idx[i]].name, DIAG_NUM, r->refit_val[i]);
    json_close_object(w);
    json_member_numf(w, "gap_before", DIAG_NUM, r->gap_before);
    json_member_numf(w, "gap_after", DIAG_NUM, r->gap_after);
    json_write_key(w, "where");
    json_open_array(w);
    for (int i = 0; i < r->nwhere; i++) {
        const diag_where *wh = &r->where[i];
        json_open_object(w);
        json_member_str(w, "test", mount_test_name(wh->test));
        json_pair(w, "freq_hz", wh->f_lo, wh->f_hi);
        json_pair(w, "bias_a", wh->b_lo, wh->b_hi);
        json_member_str(w, "what", wh->what);
        json_close_object(w);
    }
    json_close_array(w);
    json_write_key(w, "candidates");
    json_open_array(w);
    for (int i = 0; i < r->ncand; i++) {
        json_open_object(w);
        json_member_str(w, "name", effects_table[r->cand[i].id].name);
        json_member_numf(w, "gap", DIAG_NUM, r->cand[i].gap);
        json_member_numf(w, "bic", DIAG_NUM, r->cand[i].bic);
        json_close_object(w);
    }
    json_close_array(w);
    json_close_object(w);
}

int diagnose_json(const diag_report *r, char *buf, size_t len)
{
    json_w w;
    json_init(&w, JSON_SPACED);
    diagnose_json_write(r, &w);
    const char *text = json_finish(&w, NULL);
    int n = text ? (int)w.len : -1;
    if (len)
        snprintf(buf, len, "%s", text ? text : "");
    json_free(&w);
    return n;
}
