/*
 * phasor.c - per-step transfer functions, derived quantities and residuals.
 *
 * Two sine fits per step (three for tuning) and a few complex divisions:
 * the cost is the fits' (core/sine.c).  Uncertainties are carried as full
 * 2x2 covariances of (Re, Im) so that the derived real quantities (|K|,
 * phase, loss factor) get their own first-order errors; the one-number se
 * of phasor.h is derived from the covariance at the end.
 */
#include "core/phasor.h"

#include <math.h>
#include <string.h>

/* A 2x2 (Re, Im) covariance. */
typedef struct cov2 {
    double rr, ii, ri;
} cov2;

/* The covariance of c*z given that of z: multiplication by c is the matrix
 * [[cr, -ci], [ci, cr]] acting on (Re z, Im z). */
static cov2 cov_scale(cov2 s, double complex c)
{
    const double a = creal(c), b = cimag(c);
    cov2 o;
    o.rr = a * a * s.rr + b * b * s.ii - 2.0 * a * b * s.ri;
    o.ii = b * b * s.rr + a * a * s.ii + 2.0 * a * b * s.ri;
    o.ri = a * b * (s.rr - s.ii) + (a * a - b * b) * s.ri;
    return o;
}

static cov2 fit_cov(const sine_fit *f, int k)
{
    cov2 c = {f->var_re[k], f->var_im[k], f->cov_reim[k]};
    return c;
}

/* num harmonic k over den fundamental, with first-order covariance:
 * dR = dN/D - (R/D) dD, the two channels independent. */
static phasor_c ratio(const sine_fit *num, int k, const sine_fit *den)
{
    const double complex d = den->ph[0];
    const double complex r = num->ph[k] / d;
    cov2 a = cov_scale(fit_cov(num, k), 1.0 / d);
    cov2 b = cov_scale(fit_cov(den, 0), -r / d);
    phasor_c o;
    o.v = r;
    o.var_re = a.rr + b.rr;
    o.var_im = a.ii + b.ii;
    o.cov_reim = a.ri + b.ri;
    o.se = sqrt(0.5 * (o.var_re + o.var_im));
    o.se_out = sqrt(0.5 * (a.rr + a.ii));
    return o;
}

/* Eqs. 2.14-2.18 from the fundamental, with gradients for the errors. */
static void derive(phasor_step *ps)
{
    const phasor_c *k = &ps->h[0];
    const double re = creal(k->v), im = cimag(k->v);
    const double m2 = re * re + im * im, m = sqrt(m2);
    const double vr = k->var_re, vi = k->var_im, c = k->cov_reim;
    ps->k_re = (phasor_q){re, sqrt(vr)};
    ps->k_im = (phasor_q){im, sqrt(vi)};
    /* grad |K| = (re, im)/m; grad arg K = (-im, re)/m^2; grad im/re = (-im/re^2, 1/re). */
    double v = m2 > 0 ? (re * re * vr + im * im * vi + 2 * re * im * c) / m2 : 0.5 * (vr + vi);
    ps->mag = (phasor_q){m, sqrt(fmax(v, 0))};
    v = m2 > 0 ? (im * im * vr + re * re * vi - 2 * re * im * c) / (m2 * m2) : INFINITY;
    ps->phase_deg = (phasor_q){carg(k->v) * (180.0 / M_PI), sqrt(fmax(v, 0)) * (180.0 / M_PI)};
    if (re != 0) {
        const double gr = -im / (re * re), gi = 1.0 / re;
        v = gr * gr * vr + gi * gi * vi + 2 * gr * gi * c;
        ps->loss = (phasor_q){im / re, sqrt(fmax(v, 0))};
    } else {
        ps->loss = (phasor_q){copysign(INFINITY, im), INFINITY};
    }
    ps->damping = (phasor_q){im / ps->omega, sqrt(vi) / ps->omega};
}

ml_status phasor_analyse_arrays(mount_test test, double freq_hz, double bias_a, const double *t, const double *in,
                                const double *outp, const double *ctrl_in, size_t n, int nharm, phasor_step *out,
                                ml_err *e)
{
    if (!mount_test_on_rig(test))
        return ml_err_set(e, ML_EINVAL, "analysis: test %d is not a rig test", (int)test);
    if (!t || !in || !outp || !out)
        return ml_err_set(e, ML_EINVAL, "analysis: missing channel");
    memset(out, 0, sizeof *out);
    out->test = test;
    out->freq_hz = freq_hz;
    out->omega = 2.0 * M_PI * freq_hz;
    out->bias_a = bias_a;
    out->nharm = nharm;
    if (sine_fit_channel(t, in, n, freq_hz, nharm, &out->in, e) != ML_OK)
        return ml_err_prefix(e, "input channel: ");
    if (sine_fit_channel(t, outp, n, freq_hz, nharm, &out->out, e) != ML_OK)
        return ml_err_prefix(e, "output channel: ");
    out->in_amp = cabs(out->in.ph[0]);
    out->in_amp_se = out->in.se[0];
    /* An input at the noise floor makes every ratio noise: refuse rather
     * than report a transfer function with a meaningless error. */
    if (!(out->in_amp > 3.0 * out->in.se[0]))
        return ml_err_set(e, ML_EINVAL, "analysis: input amplitude %.3g is within noise (se %.3g) at %g Hz",
                          out->in_amp, out->in.se[0], freq_hz);
    for (int k = 0; k < nharm; k++)
        out->h[k] = ratio(&out->out, k, &out->in);
    out->thd = out->out.thd;
    if ((test == TEST_TUNING || test == TEST_TRANSMISSIBILITY) && ctrl_in) {
        sine_fit fc;
        if (sine_fit_channel(t, ctrl_in, n, freq_hz, 1, &fc, e) != ML_OK)
            return ml_err_prefix(e, "current channel: ");
        out->ctrl = ratio(&fc, 0, &out->in);
    }
    derive(out);
    return ML_OK;
}

/* The extra channel named name, or NULL. */
static const double *extra_channel(const dataset *d, const ds_step *st, const char *name)
{
    for (int k = 0; k < d->nextra; k++)
        if (strcmp(d->extra_name[k], name) == 0)
            return st->extra[k];
    return NULL;
}

ml_status phasor_analyse(const dataset *d, const ds_run *run, const ds_step *st, int nharm, phasor_step *out,
                         ml_err *e)
{
    const double *in = NULL, *o = NULL, *ctrl = NULL;
    switch (run->test) {
    case TEST_STIFFNESS:
        in = st->disp_mm, o = st->force_n;
        break;
    case TEST_TUNING:
        in = st->disp_mm, o = st->force_n, ctrl = st->current_a;
        break;
    case TEST_ACTUATOR:
        in = st->current_a, o = st->force_n;
        break;
    case TEST_PLUNGER:
        in = st->current_a, o = extra_channel(d, st, "accel_ms2");
        if (!o)
            return ml_err_set(e, ML_EINVAL, "run %d step %d: a plunger step needs an accel_ms2 channel",
                              run->run_no, st->step_no);
        break;
    case TEST_TRANSMISSIBILITY: /* extension: F_T over the engine force, the current law I/F_e */
        in = extra_channel(d, st, "fe_n"), o = st->force_n, ctrl = st->current_a;
        if (!in)
            return ml_err_set(e, ML_EINVAL,
                              "run %d step %d: a transmissibility step needs an fe_n (engine force) channel",
                              run->run_no, st->step_no);
        break;
    default:
        return ml_err_set(e, ML_EINVAL, "run %d: '%s' is not a rig test", run->run_no, mount_test_name(run->test));
    }
    ml_status rc =
        phasor_analyse_arrays(run->test, st->freq_hz, st->bias_a, st->t, in, o, ctrl, st->n, nharm, out, e);
    if (rc != ML_OK)
        return ml_err_prefix(e, "run %d step %d (%g Hz): ", run->run_no, st->step_no, st->freq_hz);
    out->step_no = st->step_no;
    return ML_OK;
}

void phasor_predict(phasor_step *ps, const mount_params *p, const effect_set *eff)
{
    mount_drive dr = {.bias_a = ps->bias_a, .amp = ps->in_amp, .h = ps->ctrl.v};
    ps->pred[0] = mount_response(p, eff, ps->test, I * ps->omega, &dr);
    for (int k = 1; k < SINE_MAX_HARM; k++)
        ps->pred[k] = 0;
    ps->has_pred = 1;
}

double phasor_nres2(double complex meas, double se, double complex pred)
{
    const double complex d = meas - pred;
    const double d2 = creal(d) * creal(d) + cimag(d) * cimag(d);
    if (!(se > 0))
        return d2 == 0 ? 0.0 : INFINITY;
    return d2 / (2.0 * se * se);
}

double phasor_nresid(const phasor_step *ps, int k)
{
    return sqrt(phasor_nres2(ps->h[k].v, ps->h[k].se, ps->pred[k]));
}

int phasor_resolved(const phasor_step *ps, int k)
{
    if (k == 0)
        return 1;
    if (k >= ps->nharm)
        return 0;
    const double se = ps->h[k].se;
    return cabs(ps->h[k].v) >= PHASOR_RESOLVED * se || (ps->has_pred && cabs(ps->pred[k]) >= PHASOR_RESOLVED * se);
}

double phasor_gap(const phasor_step *steps, size_t n, int max_harm, size_t *nterms)
{
    double s = 0.0;
    size_t m = 0;
    for (size_t i = 0; i < n; i++) {
        const phasor_step *ps = &steps[i];
        if (!ps->has_pred)
            continue;
        for (int k = 0; k < max_harm && k < ps->nharm; k++) {
            if (!phasor_resolved(ps, k))
                continue;
            s += phasor_nres2(ps->h[k].v, ps->h[k].se, ps->pred[k]);
            m++;
        }
    }
    if (nterms)
        *nterms = m;
    return m ? sqrt(s / (double)m) : NAN;
}
