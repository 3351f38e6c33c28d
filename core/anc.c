/*
 * anc.c - narrowband filtered-x LMS at one frequency (anc.h).
 *
 * Per sample: one output (two multiplies), the demodulated envelope (a
 * one-pole mean of 2 e e^{-j theta}), the update of W by the error times the
 * reference filtered by S_hat, the projection onto the interlocks' disc and
 * the watch.  No division or square root on the sample path but the rare
 * projection's (a Newton step from the last norm), so the firmware's budget
 * holds; no libm at all.
 */
#include "core/anc.h"

static const char *const state_names[ANC_STATE_COUNT] = {"off", "adapting", "converged", "saturated", "diverged"};
static const char *const why_names[ANC_WHY_COUNT] = {"none", "grew", "pinned"};

const char *anc_state_name(anc_state s) { return (unsigned)s < ANC_STATE_COUNT ? state_names[s] : "?"; }
const char *anc_why_name(anc_why w) { return (unsigned)w < ANC_WHY_COUNT ? why_names[w] : "?"; }

/* sqrt by Newton from r0 (> 0; the closer the fewer steps: from the
 * limit's radius on the saturated path, two or three). */
static anc_real root_from(anc_real x, anc_real r)
{
    if (!(x > 0))
        return 0;
    for (int k = 0; k < 60; k++) {
        anc_real n = (anc_real)0.5 * (r + x / r);
        if (n == r)
            break;
        r = n;
    }
    return r;
}

static anc_real root(anc_real x) { return root_from(x, x > 1 ? x : 1); }

int anc_init(anc *a, const anc_config *c)
{
    anc z = {0};
    *a = z;
    if (!(c->fs_hz > 0) || !(c->tau_s > 0) || !(c->w_max_a > 0) || !(c->diverge_ratio > 1) || !(c->hold_s > 0))
        return -1;
    anc_real s2 = c->s_re * c->s_re + c->s_im * c->s_im;
    if (!(s2 > 0))
        return -1;
    a->c = *c;
    a->mu = 2 / (s2 * c->tau_s * c->fs_hz);
    a->k_env = 1 / ((anc_real)ANC_ENV_TAU_S * c->fs_hz);
    if (a->k_env > 1)
        a->k_env = 1;
    a->k_dc = a->k_env / 10; /* a second: well below any excitation */
    a->state = ANC_OFF;
    return 0;
}

void anc_start(anc *a)
{
    if (!(a->mu > 0))
        return;
    a->w_re = a->w_im = 0;
    a->primed = 0;
    a->n = a->n_sat = 0;
    a->why = ANC_WHY_NONE;
    a->state = ANC_ADAPTING;
}

void anc_retune(anc *a, anc_real s_re, anc_real s_im)
{
    anc_real s2 = s_re * s_re + s_im * s_im;
    if (!(s2 > 0))
        return;
    a->c.s_re = s_re;
    a->c.s_im = s_im;
    a->mu = 2 / (s2 * a->c.tau_s * a->c.fs_hz);
}

void anc_stop(anc *a)
{
    a->w_re = a->w_im = 0;
    if (a->state != ANC_DIVERGED)
        a->state = ANC_OFF;
}

anc_real anc_output(const anc *a, anc_real cs, anc_real sn)
{
    /* Re(W e^{j theta}) */
    return a->w_re * cs - a->w_im * sn;
}

anc_real anc_error_amp(const anc *a) { return root(a->env_re * a->env_re + a->env_im * a->env_im); }
anc_real anc_start_amp(const anc *a) { return a->primed ? root(a->start2) : 0; }

static void diverged(anc *a, anc_why why)
{
    a->w_re = a->w_im = 0;
    a->why = why;
    a->state = ANC_DIVERGED;
}

void anc_update(anc *a, anc_real ft, anc_real cs, anc_real sn)
{
    /* the static part (preload, offsets) out, then the envelope: 2 e e^{-j theta},
       averaged, is F_T's phasor at the frequency */
    a->dc = a->n_env ? a->dc + a->k_dc * (ft - a->dc) : ft; /* from the first sample on */
    ft -= a->dc;
    a->m1_re += a->k_env * (2 * ft * cs - a->m1_re);
    a->m1_im += a->k_env * (-2 * ft * sn - a->m1_im);
    a->env_re += a->k_env * (a->m1_re - a->env_re);
    a->env_im += a->k_env * (a->m1_im - a->env_im);
    a->n_env++;
    if (a->state == ANC_OFF || a->state == ANC_DIVERGED)
        return;
    if (!a->primed) { /* the level to measure from, once the envelope has settled */
        if ((anc_real)a->n_env < (anc_real)ANC_PRIME_S * a->c.fs_hz)
            return;
        a->start2 = a->env_re * a->env_re + a->env_im * a->env_im;
        a->primed = 1;
    }
    /* W -= mu e conj(S_hat e^{j theta}) */
    anc_real xr = a->c.s_re * cs - a->c.s_im * sn, xi = a->c.s_re * sn + a->c.s_im * cs;
    a->w_re -= a->mu * ft * xr;
    a->w_im += a->mu * ft * xi;
    a->n++;
    anc_real w2 = a->w_re * a->w_re + a->w_im * a->w_im, lim2 = a->c.w_max_a * a->c.w_max_a;
    anc_real e2 = a->env_re * a->env_re + a->env_im * a->env_im;
    int sat = w2 > lim2;
    if (sat) { /* back onto the interlocks' disc */
        anc_real g = a->c.w_max_a / root_from(w2, a->c.w_max_a);
        a->w_re *= g;
        a->w_im *= g;
        if (a->n_sat++ == 0)
            a->sat2 = e2;
    } else {
        a->n_sat = 0;
    }
    /* the watch, once the adaptation has had a time constant to act */
    long settle = (long)(ANC_SETTLE_TAUS * a->c.tau_s * a->c.fs_hz);
    anc_real r2 = a->c.diverge_ratio * a->c.diverge_ratio;
    if (a->n > settle && e2 > r2 * a->start2 && a->start2 > 0) {
        diverged(a, ANC_WHY_GREW);
        return;
    }
    if (sat && (anc_real)a->n_sat > a->c.hold_s * a->c.fs_hz && !(e2 < a->start2)) {
        diverged(a, ANC_WHY_PINNED);
        return;
    }
    if (sat)
        a->state = ANC_SATURATED;
    else if (e2 <= (anc_real)1e-3 * a->start2)
        a->state = ANC_CONVERGED;
    else if (a->state != ANC_CONVERGED || e2 > (anc_real)2e-3 * a->start2) /* a little hysteresis */
        a->state = ANC_ADAPTING;
}
