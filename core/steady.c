/*
 * steady.c - periodic steady state by shooting on core/sim, and its analysis.
 *
 * The period map Phi takes the state at phase 0 to the state one period
 * later.  Newton on Phi(x) - x = 0, with J = dPhi/dx - I by forward
 * differences over the states that move (a handful: the chambers, the
 * track, the plunger, the written states), converges in a few periods from
 * the linear steady state, and in one or two from the last solution while a
 * fit moves the parameters a little.  The solution must be a smooth
 * function of the parameters (the fits take finite differences), so every
 * call converges to the same tight tolerance rather than running a fixed
 * number of periods.
 */
#include "core/steady.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_linalg.h>

#include "core/sim.h"
#include "core/sine.h"
#include "core/ueff.h"

#define NEWTON_MAX 12
#define NSUB_CAP 1600            /* RK4 substeps an output interval, at most (409,600 a period) */
#define REPLAN_MAX 3             /* checks of the substeps' plan on the state a search ends at */
#define SETTLE_PERIODS 20        /* periods from the linear start before the last try */
#define FINE_BELOW 64            /* window samples a period below which it is read off a finer period */
#define FINE_R (8 * STEADY_NPER) /* points of that period */
#define STALL_TOL 1e-5           /* ... or stalled below this (the map's own smoothness) */
#define TOL 1e-6                 /* |Phi(x) - x| per state, relative to its amplitude: the outputs to ~1e-6 */
#define SETTLE_S 0.5             /* a clocked effect: settling before the window */

int steady_needed(const effect_set *eff) { return effects_user_on(eff) != 0; }

long steady_periods(const predict_warm *warm) { return warm ? warm->td_periods : 0; }

/* The configuration the step runs: the drive, and the effects the time
 * simulation takes (the delay and the line are applied or ignored here). */
static ml_status make_config(const mount_params *p, const effect_set *eff, const predict_point *pt, sim_config *c,
                             ml_err *e)
{
    *c = sim_config_default();
    c->p = *p;
    c->eff = *eff;
    c->eff.on &= ~((1u << EFF_SENSOR_DELAY) | (1u << EFF_INTERFERENCE) | (1u << EFF_STIFFNESS_DRIFT));
    if (effects_is_on(eff, EFF_STIFFNESS_DRIFT))
        c->p.K_r *= 1 + eff->v[EFF_STIFFNESS_DRIFT][0] * pt->t_s;
    c->drive.test = pt->test;
    c->drive.bias_a = pt->bias_a;
    c->drive.freq_hz = pt->freq_hz;
    if (pt->test == TEST_STIFFNESS)
        c->drive.disp_mm = pt->amp;
    else if (pt->test == TEST_ACTUATOR)
        c->drive.osc_a = pt->amp;
    else
        return ml_err_set(e, ML_EINVAL,
                          "predict: the time-domain predictor runs stiffness and actuator steps, not %s",
                          mount_test_name(pt->test));
    return ML_OK;
}

/* One period from state z at phase 0: z becomes the state after it; if y
 * is given, the force, displacement and current readings at the end of each
 * of the STEADY_NPER steps; amp[] (if given) the largest |state| seen. */
static ml_status one_period(sim *s, double *z, double (*y)[3], const int *idx, int m, double *amp, ml_err *e)
{
    sim_set_state(s, z, 0);
    sim_sample o;
    double zz[PREDICT_TD_NZ];
    for (int k = 0; k < STEADY_NPER; k++) {
        sim_step(s, &o);
        if (y) {
            y[k][0] = o.force_n;
            y[k][1] = o.disp_mm;
            y[k][2] = o.current_a;
        }
        if (amp) {
            sim_get_state(s, zz);
            for (int j = 0; j < m; j++)
                amp[j] = fmax(amp[j], fabs(zz[idx[j]]));
        }
    }
    sim_get_state(s, z);
    return sim_status(s, e);
}

/* The scaled Jacobian's SVD into w (J is m x m, row-major, scaled by
 * sc: Js = D^-1 J D).  Returns 0, or -1 if it fails. */
static int svd_store(predict_warm *w, const double *J, const double *sc, int m)
{
    gsl_matrix *a = gsl_matrix_alloc((size_t)m, (size_t)m), *v = gsl_matrix_alloc((size_t)m, (size_t)m);
    gsl_vector *sv = gsl_vector_alloc((size_t)m), *work = gsl_vector_alloc((size_t)m);
    int rc = -1;
    if (a && v && sv && work) {
        for (int i = 0; i < m; i++)
            for (int j = 0; j < m; j++)
                gsl_matrix_set(a, (size_t)i, (size_t)j, J[i * m + j] * sc[j] / sc[i]);
        if (gsl_linalg_SV_decomp(a, v, sv, work) == 0) {
            for (int i = 0; i < m; i++) {
                w->td_s[i] = gsl_vector_get(sv, (size_t)i);
                w->td_sc[i] = sc[i];
                for (int j = 0; j < m; j++) {
                    w->td_u[i * m + j] = gsl_matrix_get(a, (size_t)i, (size_t)j);
                    w->td_v[i * m + j] = gsl_matrix_get(v, (size_t)i, (size_t)j);
                }
            }
            rc = 0;
        }
    }
    gsl_vector_free(work);
    gsl_vector_free(sv);
    gsl_matrix_free(v);
    gsl_matrix_free(a);
    return rc;
}

/* The solution of J x = b by the stored SVD that leaves every conserved
 * quantity where it is.  A linear invariant c.z of the equations (the
 * fluid's volume C1 p1 + C2 p2 - A_s x_s + A_r x_e) makes J singular: its
 * left null vector is c (scaled), its right null vector the shift along the
 * family of steady states.  The kept singular values give the minimum-norm
 * step; along each dropped one the step takes the multiple of the right
 * null vector that makes c.step = 0, so the periodic state keeps the
 * invariant of the start (the mount's fluid volume) instead of drifting to
 * another member of the family: a stop or a dead band sees the plunger and
 * the top where they are. */
static void svd_solve(const predict_warm *w, int m, double *b)
{
    double c[PREDICT_TD_M], x[PREDICT_TD_M] = {0};
    double smax = w->td_s[0];
    for (int k = 0; k < m; k++) {
        double d = 0;
        for (int i = 0; i < m; i++)
            d += w->td_u[i * m + k] * b[i] / w->td_sc[i];
        c[k] = w->td_s[k] > 1e-7 * smax ? d / w->td_s[k] : 0;
    }
    for (int j = 0; j < m; j++)
        for (int k = 0; k < m; k++)
            x[j] += w->td_v[j * m + k] * c[k];
    for (int k = 0; k < m; k++) {
        if (w->td_s[k] > 1e-7 * smax)
            continue;
        double ux = 0, uv = 0;
        for (int i = 0; i < m; i++) {
            ux += w->td_u[i * m + k] * x[i];
            uv += w->td_u[i * m + k] * w->td_v[i * m + k];
        }
        if (fabs(uv) > 1e-9)
            for (int i = 0; i < m; i++)
                x[i] -= ux / uv * w->td_v[i * m + k];
    }
    for (int j = 0; j < m; j++)
        b[j] = x[j] * w->td_sc[j];
}

/* A step whose terms need more than NSUB_CAP RK4 substeps an output
 * interval (dry friction far above any guide's, a link as stiff as steel):
 * refused with ML_ERANGE, so that the caller can fall back on the
 * balance's describing function (core/predict) or say so. */
static ml_status too_stiff(sim *s, int n, ml_err *e)
{
    (void)s;
    return ml_err_set(
        e, ML_ERANGE,
        "predict: the equations are too stiff for the time-domain predictor here (%d RK4 substeps an "
        "interval, at most %d)",
        n, NSUB_CAP);
}

/* Whether warm holds a solution for this configuration. */
static int warm_fits(const predict_warm *w, const effect_set *eff, int m)
{
    if (!w || !w->td_valid || w->td_on != eff->on || w->td_m != m)
        return 0;
    for (int j = 0; j < 4 && j < EFF_USER_MAX; j++)
        if (w->td_user[j] != (const void *)eff->user[j])
            return 0;
    return 1;
}

/* One period from z with the substeps the terms ask for (not frozen):
 * *nsub the most an output interval took, with a margin of a quarter. */
static ml_status plan_substeps(sim *s, const double *z, const int *idx, int m, double *amp, int *nsub, ml_err *e)
{
    double x1[PREDICT_TD_NZ];
    memcpy(x1, z, sizeof x1);
    sim_freeze_substeps(s, 0);
    sim_max_substeps(s);
    ml_status st = one_period(s, x1, NULL, idx, m, amp, e);
    int nf = sim_max_substeps(s);
    *nsub = nf + (nf + 3) / 4;
    return st;
}

/* Newton on Phi(z) - z = 0 from z, on the substeps frozen in s.  *found
 * says whether it converged (or stalled at the map's own smoothness); then
 * z holds the periodic state and y the period from it.  Fails only when the
 * simulation does. */
static ml_status newton(sim *s, predict_warm *w, double *z, double (*y)[3], const int *idx, int m, double *amp,
                        int *found, ml_err *e)
{
    double x1[PREDICT_TD_NZ], r[PREDICT_TD_M], rprev = INFINITY;
    /* the best state seen: a stick-slip orbit's map is smooth only to about
     * 1e-6 (the transitions' timing), where Newton stalls */
    double best_rn = INFINITY, zbest[PREDICT_TD_NZ];
    double(*ybest)[3] = NULL;
    ml_status st = ML_OK;
    *found = 0;
    /* the states' scales from this search's own periods: a blow-up or a
     * stale orbit before it would make every residual look small */
    memset(amp, 0, sizeof(double) * PREDICT_TD_NZ);
    for (int it = 0; it < NEWTON_MAX && !*found; it++) {
        memcpy(x1, z, sizeof x1);
        st = one_period(s, x1, y, idx, m, amp, e);
        w->td_periods++;
        if (st != ML_OK)
            break;
        double rn = 0;
        for (int j = 0; j < m; j++) {
            double sc = amp[j] > 0 ? amp[j] : sim_state_scale(idx[j]);
            r[j] = x1[idx[j]] - z[idx[j]];
            rn = fmax(rn, fabs(r[j]) / sc);
        }
        if (!isfinite(rn)) {
            st = ml_err_set(e, ML_ENUMERIC, "predict: the time simulation diverged");
            break;
        }
        if (rn < best_rn && rn >= TOL) {
            best_rn = rn;
            memcpy(zbest, z, sizeof zbest);
            if (!ybest)
                ybest = malloc(sizeof(double[3]) * STEADY_NPER);
            if (ybest && y)
                memcpy(ybest, y, sizeof(double[3]) * STEADY_NPER);
        }
        int stalled = it >= 5 && best_rn < STALL_TOL && rn > 0.3 * rprev;
        if (rn < TOL || stalled) {
            if (stalled) {
                memcpy(z, zbest, sizeof zbest);
                if (ybest && y)
                    memcpy(y, ybest, sizeof(double[3]) * STEADY_NPER);
            }
            *found = 1;
            break;
        }
        /* a stale Jacobian that no longer contracts fast: a fresh one */
        if (!w->td_jac || rn > 0.2 * rprev) {
            double J[PREDICT_TD_M * PREDICT_TD_M], sc[PREDICT_TD_M];
            for (int j = 0; j < m && st == ML_OK; j++) {
                double xp[PREDICT_TD_NZ];
                memcpy(xp, z, sizeof xp);
                sc[j] = amp[j] > 0 ? amp[j] : sim_state_scale(idx[j]);
                double hj = 1e-6 * sc[j];
                xp[idx[j]] += hj;
                st = one_period(s, xp, NULL, idx, m, NULL, e);
                w->td_periods++;
                for (int i = 0; i < m; i++)
                    J[i * m + j] = (xp[idx[i]] - x1[idx[i]]) / hj - (i == j);
            }
            if (st != ML_OK)
                break;
            if (svd_store(w, J, sc, m) != 0) {
                st = ml_err_set(e, ML_ENUMERIC, "predict: the steady-state search's Jacobian has no SVD");
                break;
            }
            w->td_jac = 1;
        }
        rprev = rn;
        for (int j = 0; j < m; j++)
            r[j] = -r[j];
        svd_solve(w, m, r);
        for (int j = 0; j < m; j++)
            z[idx[j]] += r[j];
    }
    free(ybest);
    return st;
}

/* Where a search starts: the last solution, the linear steady state, or the
 * state the motion settles to after SETTLE_PERIODS periods from it (an orbit
 * that rattles in a dead band before it settles can lead Newton astray from
 * the linear start). */
enum { START_WARM, START_LINEAR, START_SETTLED };

/* The periodic state: Newton from the warm start, then the linear one, then
 * the settled one, until one converges.  On success z holds it, y the
 * period from it, and *nsub the substeps an output interval it took.
 *
 * The substeps are planned on one period with the rate the terms show, then
 * frozen (the same discretisation from one evaluation to the next keeps the
 * result smooth in the parameters).  A written term's rate depends on the
 * motion: a link that is slack on the plan's period and in contact on the
 * solution's needs more.  So a search that planned checks the plan on the
 * state it ends at (converged or not) and, if that period asks for more,
 * freezes there and searches again (at most REPLAN_MAX times): a plan too
 * coarse finds orbits of the coarse steps that the equations do not have
 * (a top floating in its play with no force at all). */
static ml_status shoot(sim *s, const effect_set *eff, predict_warm *warm, double *z, double (*y)[3], int *nsub,
                       ml_err *e)
{
    int idx[PREDICT_TD_NZ];
    int m = sim_active_states(s, idx);
    if (m > PREDICT_TD_M)
        return ml_err_set(e, ML_EINVAL, "predict: %d moving states (at most %d in the steady-state search)", m,
                          PREDICT_TD_M);
    predict_warm local;
    memset(&local, 0, sizeof local);
    predict_warm *w = warm ? warm : &local;
    if (sim_substeps(s) > NSUB_CAP) /* the catalogue's stiff terms, known before a step is taken */
        return too_stiff(s, sim_substeps(s), e);
    int adaptive = effects_user_on(eff) != 0; /* a written term's rate follows the motion */
    double amp[PREDICT_TD_NZ] = {0};
    int first = warm_fits(w, eff, m) && w->td_nsub > 0 ? START_WARM : START_LINEAR;
    ml_status last = ML_OK;
    for (int start = first; start <= START_SETTLED; start++) {
        ml_status st = ML_OK;
        if (start == START_WARM) {
            memcpy(z, w->td_z, sizeof(double) * PREDICT_TD_NZ);
        } else {
            sim_warm_start(s);
            sim_get_state(s, z);
            w->td_jac = 0;
        }
        if (start == START_LINEAR) {
            st = plan_substeps(s, z, idx, m, amp, &w->td_nsub, e);
            w->td_periods++;
        } else if (start == START_SETTLED) {
            sim_freeze_substeps(s, w->td_nsub);
            for (int k = 0; k < SETTLE_PERIODS && st == ML_OK; k++)
                st = one_period(s, z, NULL, idx, m, amp, e);
            w->td_periods += SETTLE_PERIODS;
        }
        if (st != ML_OK)
            return st;
        if (w->td_nsub > NSUB_CAP)
            return too_stiff(s, w->td_nsub, e);
        sim_freeze_substeps(s, w->td_nsub);
        double z0[PREDICT_TD_NZ];
        memcpy(z0, z, sizeof z0);
        int found = 0;
        for (int replans = 0;; replans++) {
            st = newton(s, w, z, y, idx, m, amp, &found, e);
            if (st == ML_ENUMERIC && start == START_WARM)
                break; /* the last solution's substeps too few for these parameters: planned afresh */
            if (st == ML_ENUMERIC && adaptive && replans < REPLAN_MAX && w->td_nsub < NSUB_CAP) {
                /* RK4 unstable on the plan (a link slack on the planned
                 * period, in contact later): four times the substeps, from
                 * the same start */
                w->td_nsub = w->td_nsub * 4 < NSUB_CAP ? w->td_nsub * 4 : NSUB_CAP;
                w->td_jac = 0;
                sim_freeze_substeps(s, w->td_nsub);
                memcpy(z, z0, sizeof z0);
                continue;
            }
            if (st == ML_ENUMERIC && start == START_LINEAR)
                break; /* a Newton step into a state that blows up: the settled start next */
            if (st != ML_OK)
                return st;
            if (!adaptive || replans == REPLAN_MAX)
                break;
            int nf;
            st = plan_substeps(s, z, idx, m, amp, &nf, e);
            w->td_periods++;
            if (st != ML_OK)
                return st;
            if (nf <= w->td_nsub) {
                sim_freeze_substeps(s, w->td_nsub);
                break;
            }
            if (nf > NSUB_CAP)
                return too_stiff(s, nf, e);
            w->td_nsub = nf;
            w->td_jac = 0;
            sim_freeze_substeps(s, nf);
        }
        last = st;
        if (found && st == ML_OK) {
            w->td_valid = 1;
            w->td_on = eff->on;
            w->td_m = m;
            for (int j = 0; j < 4 && j < EFF_USER_MAX; j++)
                w->td_user[j] = eff->user[j];
            memcpy(w->td_z, z, sizeof w->td_z);
            *nsub = w->td_nsub;
            return ML_OK;
        }
        w->td_valid = 0;
    }
    if (last != ML_OK)
        return last;
    return ml_err_set(e, ML_ENUMERIC,
                      "predict: no periodic steady state found in %d Newton steps, from the linear start or "
                      "after %d periods of settling (the motion may not be periodic)",
                      NEWTON_MAX, SETTLE_PERIODS);
}

/* Fourier coefficients (phasors, sine reference) of harmonics 1..K of the
 * period y[.][ch], sample k at phase 2*pi*(k+1)/N. */
static void period_phasors(double (*y)[3], int ch, int K, double complex *Y)
{
    for (int k = 1; k <= K; k++) {
        double complex acc = 0, u = cexp(I * 2 * M_PI * k / STEADY_NPER), z = u;
        for (int n = 0; n < STEADY_NPER; n++, z *= u) {
            if ((n & 31) == 31)
                z = cexp(I * 2 * M_PI * k * (n + 1) / STEADY_NPER);
            acc += y[n][ch] * (cimag(z) + I * creal(z));
        }
        Y[k] = acc * 2.0 / STEADY_NPER;
    }
}

/* Both channels of a window sine-fitted as the measurement is (core/sine),
 * and h[k] = F_{k+1} / X_1 rotated to the input's phase, as core/diagnose
 * refers the measured phasors. */
static ml_status fit_channels(const predict_point *pt, const double *t, const double *yf, const double *yx, int n,
                              double complex h[PREDICT_NHARM], ml_err *e)
{
    sine_fit ff, fx;
    ml_status st = sine_fit_channel(t, yf, (size_t)n, pt->freq_hz, PREDICT_NHARM, &ff, e);
    if (st == ML_OK)
        st = sine_fit_channel(t, yx, (size_t)n, pt->freq_hz, PREDICT_NHARM, &fx, e);
    if (st != ML_OK)
        return st;
    double complex x1 = fx.ph[0], u = x1 / cabs(x1);
    for (int k = 0; k < PREDICT_NHARM; k++)
        h[k] = ff.ph[k] / x1 * cpow(conj(u), k);
    return ML_OK;
}

/* The window's fit as a linear map (the fit is linear in the samples):
 * warm->td_ws[k] / td_wc[k] = the sine fit's phasors of sin(k theta) /
 * cos(k theta) on the window's instants, theta = 2 pi f t + in_phase.  A
 * period laid out on the window, sum_k Im(F_k e^{i k theta}) = sum_k
 * Re F_k sin(k theta) + Im F_k cos(k theta), then fits to the same sums of
 * the table's rows: the fit of the synthesised window without the window.
 * Built once per window (PREDICT_TD_KSYNTH x 2 fits; a diagnosis evaluates a
 * step some 70 times). */
static ml_status window_table(const predict_point *pt, predict_warm *w, ml_err *e)
{
    double key[5] = {pt->win_t0, pt->win_dt, (double)pt->win_n, pt->freq_hz, pt->in_phase};
    if (w->td_wvalid && !memcmp(key, w->td_wkey, sizeof key))
        return ML_OK;
    int n = pt->win_n;
    double *t = malloc(sizeof(double) * 4 * (size_t)n);
    if (!t)
        return ml_err_set(e, ML_ENOMEM, "predict: out of memory for a window of %d samples", n);
    double *ys = t + n, *yc = t + 2 * n, *th = t + 3 * n, om = 2 * M_PI * pt->freq_hz;
    for (int i = 0; i < n; i++) {
        t[i] = pt->win_t0 + i * pt->win_dt;
        th[i] = om * t[i] + pt->in_phase;
    }
    ml_status st = ML_OK;
    for (int k = 1; k <= STEADY_KSYNTH && st == ML_OK; k++) {
        for (int i = 0; i < n; i++) {
            ys[i] = sin(k * th[i]);
            yc[i] = cos(k * th[i]);
        }
        sine_fit fs, fc;
        st = sine_fit_channel(t, ys, (size_t)n, pt->freq_hz, PREDICT_NHARM, &fs, e);
        if (st == ML_OK)
            st = sine_fit_channel(t, yc, (size_t)n, pt->freq_hz, PREDICT_NHARM, &fc, e);
        for (int j = 0; st == ML_OK && j < PREDICT_NHARM; j++) {
            w->td_ws[k][j] = fs.ph[j];
            w->td_wc[k][j] = fc.ph[j];
        }
    }
    free(t);
    if (st != ML_OK)
        return st;
    /* composed with period_phasors: F_k = (2/N) sum_n y_n (sin + i cos)(2 pi k (n+1) / N) */
    for (int j = 0; j < PREDICT_NHARM; j++)
        for (int m = 0; m < STEADY_NPER; m++) {
            double complex acc = 0;
            for (int k = 1; k <= STEADY_KSYNTH; k++) {
                double a = 2 * M_PI * (double)(((long)k * (m + 1)) % STEADY_NPER) / STEADY_NPER;
                acc += sin(a) * w->td_ws[k][j] + cos(a) * w->td_wc[k][j];
            }
            w->td_wm[j][m] = acc * 2.0 / STEADY_NPER;
        }
    memcpy(w->td_wkey, key, sizeof key);
    w->td_wvalid = 1;
    return ML_OK;
}

/* h from the period's points through the window's map (window_table):
 * the window laid out and fitted, in 2 x 5 x STEADY_NPER products. */
static void period_fit(double (*y)[3], int ch, double off, const predict_warm *w, double complex h[PREDICT_NHARM])
{
    double complex pf[PREDICT_NHARM] = {0}, px[PREDICT_NHARM] = {0};
    for (int j = 0; j < PREDICT_NHARM; j++)
        for (int m = 0; m < STEADY_NPER; m++) {
            pf[j] += y[m][0] * w->td_wm[j][m];
            px[j] += (y[m][ch] - off) * w->td_wm[j][m];
        }
    double complex x1 = px[0], u = x1 / cabs(x1);
    for (int k = 0; k < PREDICT_NHARM; k++)
        h[k] = pf[k] / x1 * cpow(conj(u), k);
}

/* The two channels laid out on the window and fitted as the measurement is:
 * h[k] = F_{k+1} / X_1 rotated to the input's phase.  With a warm start the
 * fit is the window's table (window_table); without one, the window is
 * synthesised and fitted. */
static ml_status window_fit(const predict_point *pt, predict_warm *warm, const double complex *F,
                            const double complex *X, double complex h[PREDICT_NHARM], ml_err *e)
{
    if (warm) {
        ml_status st = window_table(pt, warm, e);
        if (st != ML_OK)
            return ml_err_prefix(e, "predict: the window's fit: ");
        double complex pf[PREDICT_NHARM] = {0}, px[PREDICT_NHARM] = {0};
        for (int k = 1; k <= STEADY_KSYNTH; k++)
            for (int j = 0; j < PREDICT_NHARM; j++) {
                pf[j] += creal(F[k]) * warm->td_ws[k][j] + cimag(F[k]) * warm->td_wc[k][j];
                px[j] += creal(X[k]) * warm->td_ws[k][j] + cimag(X[k]) * warm->td_wc[k][j];
            }
        double complex x1 = px[0], u = x1 / cabs(x1);
        for (int k = 0; k < PREDICT_NHARM; k++)
            h[k] = pf[k] / x1 * cpow(conj(u), k);
        return ML_OK;
    }
    int n = pt->win_n;
    double *t = malloc(sizeof(double) * 3 * (size_t)n);
    if (!t)
        return ml_err_set(e, ML_ENOMEM, "predict: out of memory for a window of %d samples", n);
    double *yf = t + n, *yx = t + 2 * n, w = 2 * M_PI * pt->freq_hz;
    for (int i = 0; i < n; i++) {
        t[i] = pt->win_t0 + i * pt->win_dt;
        double th = w * t[i] + pt->in_phase;
        double complex u = cexp(I * th), z = u;
        double f = 0, x = 0;
        for (int k = 1; k <= STEADY_KSYNTH; k++, z *= u) {
            f += cimag(F[k] * z);
            x += cimag(X[k] * z);
        }
        yf[i] = f;
        yx[i] = x;
    }
    ml_status st = fit_channels(pt, t, yf, yx, n, h, e);
    free(t);
    return st == ML_OK ? ML_OK : ml_err_prefix(e, "predict: the window's fit: ");
}

/* A period's readings at phase th (rad, any real): linear between the
 * FINE_R + 1 points p[0..FINE_R], p[k] at phase 2 pi k / FINE_R. */
static double period_at(const double *p, double th)
{
    double u = th / (2 * M_PI);
    u = (u - floor(u)) * FINE_R;
    int i = (int)u;
    if (i >= FINE_R)
        i = FINE_R - 1;
    double a = u - i;
    return p[i] + a * (p[i + 1] - p[i]);
}

/* A window with few samples a period (below FINE_BELOW: a 1 kHz session
 * above 15.6 Hz), where the period's STEADY_KSYNTH harmonics laid out on it
 * would miss what a kinked orbit's higher harmonics fold onto the fitted
 * ones: the periodic state z is run for one period on FINE_R points (on
 * as many substeps a period as its search took, nsub an interval of
 * STEADY_NPER), each sample is read off it at its own phase (the force
 * tau_s earlier: sensor_delay), and both channels are fitted as the
 * measurement's are. */
static ml_status fine_window(const sim_config *c, const predict_point *pt, const double *z, int nsub, double tau_s,
                             double complex h[PREDICT_NHARM], ml_err *e)
{
    sim *s;
    ml_status st = sim_new(&s, c, 1.0 / (pt->freq_hz * FINE_R), e);
    if (st != ML_OK)
        return st;
    if (nsub > 0)
        sim_freeze_substeps(s, (nsub * STEADY_NPER + FINE_R - 1) / FINE_R);
    int n = pt->win_n;
    double *pf = malloc(sizeof(double) * (2 * (FINE_R + 1) + 3 * (size_t)n));
    if (!pf) {
        sim_free(s);
        return ml_err_set(e, ML_ENOMEM, "predict: out of memory for a window of %d samples", n);
    }
    double *px = pf + FINE_R + 1, *t = px + FINE_R + 1, *yf = t + n, *yx = yf + n;
    double zz[PREDICT_TD_NZ];
    memcpy(zz, z, sizeof zz);
    sim_set_state(s, zz, 0);
    for (int k = 1; k <= FINE_R; k++) {
        sim_sample o;
        sim_step(s, &o);
        pf[k] = o.force_n;
        px[k] = pt->test == TEST_ACTUATOR ? o.current_a - pt->bias_a : o.disp_mm;
    }
    pf[0] = pf[FINE_R]; /* periodic */
    px[0] = px[FINE_R];
    st = sim_status(s, e);
    sim_free(s);
    double om = 2 * M_PI * pt->freq_hz;
    for (int i = 0; i < n && st == ML_OK; i++) {
        t[i] = pt->win_t0 + i * pt->win_dt;
        double th = om * t[i] + pt->in_phase;
        yf[i] = period_at(pf, th - om * tau_s);
        yx[i] = period_at(px, th);
    }
    if (st == ML_OK)
        st = fit_channels(pt, t, yf, yx, n, h, e);
    free(pf);
    return st == ML_OK ? ML_OK : ml_err_prefix(e, "predict: the window's fit: ");
}

/* A clocked written effect: simulate through SETTLE_S and the window on the
 * session clock, and fit the window. */
static ml_status run_window(sim_config *c, const predict_point *pt, double complex h[PREDICT_NHARM], ml_err *e)
{
    if (pt->win_n <= 0 || !(pt->win_dt > 0))
        return ml_err_set(e, ML_EINVAL, "predict: an effect that reads the clock t needs the step's window");
    double dt = pt->win_dt;
    int nset = (int)ceil(SETTLE_S / dt), n = pt->win_n;
    c->clock0_s = pt->win_t0 - (nset + 1) * dt;
    sim *s;
    ml_status st = sim_new(&s, c, dt, e);
    if (st != ML_OK)
        return st;
    /* the start at the input's phase at the clock's origin */
    sim_warm_start(s);
    double *t = malloc(sizeof(double) * 3 * (size_t)n);
    if (!t) {
        sim_free(s);
        return ml_err_set(e, ML_ENOMEM, "predict: out of memory");
    }
    double *yf = t + n, *yx = t + 2 * n;
    sim_sample o;
    for (int k = 0; k < nset; k++)
        sim_step(s, &o);
    for (int i = 0; i < n; i++) {
        sim_step(s, &o);
        t[i] = pt->win_t0 + i * dt;
        yf[i] = o.force_n;
        yx[i] = pt->test == TEST_ACTUATOR ? o.current_a - pt->bias_a : o.disp_mm;
    }
    st = sim_status(s, e);
    sim_free(s);
    if (st == ML_OK)
        st = fit_channels(pt, t, yf, yx, n, h, e);
    free(t);
    return st;
}

static int reads_clock(const effect_set *eff)
{
    for (int id = EFF_COUNT; id < EFF_ALL; id++)
        if (effects_is_on(eff, (effect_id)id) && effects_user(eff, id) && effects_desc(eff, id)->clocked)
            return 1;
    return 0;
}

ml_status steady_point_response(const mount_params *p, const effect_set *eff, const predict_point *pt,
                                predict_warm *warm, double complex h[PREDICT_NHARM], ml_err *e)
{
    if (!(pt->freq_hz > 0) || !isfinite(pt->freq_hz))
        return ml_err_set(e, ML_EINVAL, "predict: frequency %g Hz is not positive", pt->freq_hz);
    if (!(pt->amp > 0) || !isfinite(pt->amp))
        return ml_err_set(e, ML_EINVAL, "predict: drive amplitude %g must be positive", pt->amp);
    sim_config c;
    ml_status st = make_config(p, eff, pt, &c, e);
    if (st != ML_OK)
        return st;
    if (reads_clock(eff))
        st = run_window(&c, pt, h, e);
    else {
        sim *s;
        st = sim_new(&s, &c, 1.0 / (pt->freq_hz * STEADY_NPER), e);
        if (st != ML_OK)
            return st;
        double z[PREDICT_TD_NZ] = {0};
        double(*y)[3] = malloc(sizeof(double[3]) * STEADY_NPER);
        if (!y) {
            sim_free(s);
            return ml_err_set(e, ML_ENOMEM, "predict: out of memory");
        }
        int nsub = 0;
        st = shoot(s, &c.eff, warm, z, y, &nsub, e);
        sim_free(s);
        int win = pt->win_n > 2 * PREDICT_NHARM + 1 && pt->win_dt > 0;
        if (st == ML_OK && win && pt->win_dt * pt->freq_hz * FINE_BELOW > 1) {
            double tau = effects_is_on(eff, EFF_SENSOR_DELAY) ? eff->v[EFF_SENSOR_DELAY][0] : 0;
            st = fine_window(&c, pt, z, nsub, tau, h, e);
        } else if (st == ML_OK && win && warm && !effects_is_on(eff, EFF_SENSOR_DELAY)) {
            st = window_table(pt, warm, e);
            if (st == ML_OK)
                period_fit(y, pt->test == TEST_ACTUATOR ? 2 : 1, pt->test == TEST_ACTUATOR ? pt->bias_a : 0, warm,
                           h);
            else
                ml_err_prefix(e, "predict: the window's fit: ");
        } else if (st == ML_OK) {
            double complex F[STEADY_KSYNTH + 1] = {0}, X[STEADY_KSYNTH + 1] = {0};
            period_phasors(y, 0, STEADY_KSYNTH, F);
            for (int n = 0; n < STEADY_NPER; n++)
                y[n][2] -= pt->bias_a;
            period_phasors(y, pt->test == TEST_ACTUATOR ? 2 : 1, STEADY_KSYNTH, X);
            if (effects_is_on(eff, EFF_SENSOR_DELAY))
                for (int k = 1; k <= STEADY_KSYNTH; k++)
                    F[k] *= cexp(-I * k * 2 * M_PI * pt->freq_hz * eff->v[EFF_SENSOR_DELAY][0]);
            if (win) {
                st = window_fit(pt, warm, F, X, h, e);
            } else {
                double complex u = X[1] / cabs(X[1]);
                for (int k = 0; k < PREDICT_NHARM; k++)
                    h[k] = F[k + 1] / X[1] * cpow(conj(u), k);
            }
        }
        free(y);
    }
    if (st != ML_OK)
        return ml_err_prefix(e, "%s step at %g Hz (bias %g A, amplitude %g): ", mount_test_name(pt->test),
                             pt->freq_hz, pt->bias_a, pt->amp);
    for (int k = 0; k < PREDICT_NHARM; k++)
        if (!isfinite(creal(h[k])) || !isfinite(cimag(h[k])))
            return ml_err_set(e, ML_ENUMERIC, "predict: %s step at %g Hz: the prediction is not finite",
                              mount_test_name(pt->test), pt->freq_hz);
    return ML_OK;
}
