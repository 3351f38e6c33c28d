/*
 * mount.c - the thesis's transfer functions, evaluated in rational form.
 *
 * Everything is built from a handful of complex terms at one s (struct lin):
 * the rubber's impedance, Psi, the solenoid's effective gain and the plunger's
 * effective stiffness.  The closed-form effects of effects.md enter only by
 * changing those terms (or, for fixture_compliance and sensor_delay, by
 * transforming the measured quantity), so the nominal equations below are
 * written once and serve every effect combination.
 */
#include "core/mount.h"

#include <math.h>
#include <string.h>

static const char *const test_names[TEST_COUNT] = {
    "stiffness", "actuator", "tuning", "plunger", "passive", "transmissibility",
};
static const char *const test_units[TEST_COUNT] = {
    "N/mm", "N/A", "N/mm", "(m/s^2)/A", "N/mm", "1",
};

const char *mount_test_name(mount_test t) { return (unsigned)t < TEST_COUNT ? test_names[t] : "?"; }
const char *mount_test_unit(mount_test t) { return (unsigned)t < TEST_COUNT ? test_units[t] : "?"; }

int mount_test_on_rig(mount_test t)
{
    return ((int)t >= 0 && (int)t < TEST_RIG_COUNT) || t == TEST_TRANSMISSIBILITY;
}

int mount_test_parse(const char *name, int rig_only)
{
    for (int i = 0; i < TEST_COUNT; i++)
        if (strcmp(name, test_names[i]) == 0)
            return !rig_only || mount_test_on_rig((mount_test)i) ? i : -1;
    return -1;
}

/* The effective linear terms at one s. */
typedef struct lin {
    double complex s;
    double complex zr;  /* K_r + B_r*s (+ Maxwell element), N/mm */
    double complex psi; /* eq. 4.8 */
    double complex g;   /* effective solenoid gain, N/A */
    double complex ks;  /* effective plunger stiffness, N/mm */
    double complex dp;  /* m_s*s^2 + b_s*s + ks + A_s^2*Psi, N/mm */
} lin;

double complex mount_psi(const mount_params *p, double complex s)
{
    double complex d = p->I_i * p->C2 * s * s + p->R_i * p->C2 * s + 1.0;
    return d / (p->C2 + p->C1 * d);
}

static lin lin_nominal(const mount_params *p, double complex s)
{
    lin l;
    l.s = s;
    l.zr = p->K_r + p->B_r * s;
    l.psi = mount_psi(p, s);
    l.g = p->G_s;
    l.ks = p->k_s;
    l.dp = p->m_s * s * s + p->b_s * s + l.ks + p->A_s * p->A_s * l.psi;
    return l;
}

static double complex lin_c_ftxe(const mount_params *p, const lin *l)
{
    double complex ar = p->A_r, as = p->A_s, psi = l->psi;
    return l->zr + ar * ar * psi +
           ((l->ks + p->b_s * l->s) * (as * ar * psi) - as * as * ar * ar * psi * psi) / l->dp;
}

static double complex lin_c_ftis(const mount_params *p, const lin *l)
{
    return l->g + l->g * (p->A_r * p->A_s * l->psi - (l->ks + p->b_s * l->s)) / l->dp;
}

static double complex lin_fe_xe(const mount_params *p, const lin *l)
{
    double complex ar = p->A_r, as = p->A_s, psi = l->psi;
    return p->M_e * l->s * l->s + l->zr + ar * ar * psi - as * as * ar * ar * psi * psi / l->dp;
}

static double complex lin_fe_is(const mount_params *p, const lin *l)
{
    return l->g * p->A_r * p->A_s * l->psi / l->dp;
}

static double complex lin_tr(const mount_params *p, const lin *l, double complex w)
{
    double complex cx = lin_c_ftxe(p, l), ci = lin_c_ftis(p, l), zx = lin_fe_xe(p, l), zi = lin_fe_is(p, l);
    return cx * (1.0 - zi * w) / zx + ci * w;
}

double complex mount_passive(const mount_params *p, double complex s)
{
    return p->K_r + p->B_r * s + p->A_r * p->A_r * mount_psi(p, s);
}

void mount_passive_curve(const mount_params *p, const double *f_hz, int n, double complex *out)
{
    /* K = K_r + j*w*B_r + A_r^2 * D/(C2 + C1*D), D = 1 - I_i*C2*w^2 + j*R_i*C2*w */
    const double a2 = p->A_r * p->A_r, ic2 = p->I_i * p->C2, rc2 = p->R_i * p->C2;
    for (int k = 0; k < n; k++) {
        double w = 2 * M_PI * f_hz[k];
        double dr = 1 - ic2 * w * w, di = rc2 * w;
        double mr = p->C2 + p->C1 * dr, mi = p->C1 * di;
        double inv = a2 / (mr * mr + mi * mi);
        double re = (dr * mr + di * mi) * inv, im = (di * mr - dr * mi) * inv;
        out[k] = CMPLX(p->K_r + re, p->B_r * w + im);
    }
}

double complex mount_c_ftxe(const mount_params *p, double complex s)
{
    lin l = lin_nominal(p, s);
    return lin_c_ftxe(p, &l);
}

double complex mount_c_ftis(const mount_params *p, double complex s)
{
    lin l = lin_nominal(p, s);
    return lin_c_ftis(p, &l);
}

double complex mount_p1_force(const mount_params *p, double complex s)
{
    lin l = lin_nominal(p, s);
    return -(p->G_s * p->A_r * p->A_s * l.psi) / l.dp;
}

double complex mount_xs_xe(const mount_params *p, double complex s)
{
    lin l = lin_nominal(p, s);
    return p->A_s * p->A_r * l.psi / l.dp;
}

double complex mount_xs_is(const mount_params *p, double complex s)
{
    lin l = lin_nominal(p, s);
    return -p->G_s / l.dp;
}

double complex mount_tuning(const mount_params *p, double complex s, double complex h)
{
    lin l = lin_nominal(p, s);
    return lin_c_ftxe(p, &l) + lin_c_ftis(p, &l) * h;
}

double complex mount_plunger(const mount_params *p, double complex s)
{
    return -s * s * p->G_s / (p->m_s_bare * s * s + p->b_s * s + p->k_s) * 1e-3;
}

double complex mount_fe_xe(const mount_params *p, double complex s)
{
    lin l = lin_nominal(p, s);
    return lin_fe_xe(p, &l);
}

double complex mount_fe_is(const mount_params *p, double complex s)
{
    lin l = lin_nominal(p, s);
    return lin_fe_is(p, &l);
}

double complex mount_transmissibility(const mount_params *p, double complex s, double complex w)
{
    lin l = lin_nominal(p, s);
    return lin_tr(p, &l, w);
}

double complex mount_design_stiffness(const mount_params *p, double complex s, double zeta_k)
{
    lin l = lin_nominal(p, s);
    return (zeta_k * mount_passive(p, s) - lin_c_ftxe(p, &l)) / lin_c_ftis(p, &l);
}

double complex mount_design_transmissibility(const mount_params *p, double complex s, double zeta_tr)
{
    lin l = lin_nominal(p, s);
    double complex cx = lin_c_ftxe(p, &l), ci = lin_c_ftis(p, &l), zx = lin_fe_xe(p, &l), zi = lin_fe_is(p, &l);
    double complex tr0 = cx / zx;
    return (zeta_tr - 1.0) * tr0 / (ci - cx * zi / zx);
}

double mount_tanh_df(double a, double i_sat)
{
    if (a <= 0 || a < 1e-9 * i_sat)
        return 1.0;
    /* Periodic trapezoid: spectrally accurate for this smooth integrand. */
    enum { N = 256 };
    double sum = 0;
    for (int k = 0; k < N; k++) {
        double th = 2 * M_PI * (k + 0.5) / N;
        sum += tanh(a * sin(th) / i_sat) * sin(th);
    }
    return i_sat * (2.0 * sum / N) / a;
}

/* The current amplitude the coil sees in test t, for the describing function. */
static double current_amp(mount_test t, const mount_drive *d)
{
    switch (t) {
    case TEST_ACTUATOR:
    case TEST_PLUNGER:
        return d->amp;
    case TEST_TUNING:
    case TEST_TRANSMISSIBILITY:
        return cabs(d->h) * d->amp; /* |I_s/X_e|*X or |I_s/F_e|*F_e */
    default:
        return 0;
    }
}

static lin lin_effects(const mount_params *p, const effect_set *eff, mount_test t, double complex s,
                       const mount_drive *d)
{
    lin l = lin_nominal(p, s);
    double b = d->bias_a;
    double complex lag = 1.0;
    if (effects_is_on(eff, EFF_RUBBER_VISCOELASTIC)) {
        double km = eff->v[EFF_RUBBER_VISCOELASTIC][0], tau = eff->v[EFF_RUBBER_VISCOELASTIC][1];
        l.zr += km * tau * s / (1.0 + tau * s);
    }
    if (effects_is_on(eff, EFF_SQUARE_LAW))
        l.g = 2.0 * eff->v[EFF_SQUARE_LAW][0] * b;
    if (effects_is_on(eff, EFF_CORE_SATURATION))
        l.g *= mount_tanh_df(current_amp(t, d), eff->v[EFF_CORE_SATURATION][0]);
    if (effects_is_on(eff, EFF_EDDY_LAG))
        lag = 1.0 / (1.0 + eff->v[EFF_EDDY_LAG][0] * s);
    l.g *= lag;
    if (effects_is_on(eff, EFF_MAGNETIC_STIFFNESS))
        l.ks -= eff->v[EFF_MAGNETIC_STIFFNESS][0] * b * b * lag;
    double m = t == TEST_PLUNGER ? p->m_s_bare : p->m_s;
    double complex fluid = t == TEST_PLUNGER ? 0.0 : p->A_s * p->A_s * l.psi;
    l.dp = m * s * s + p->b_s * s + l.ks + fluid;
    return l;
}

double complex mount_response(const mount_params *p, const effect_set *eff, mount_test t, double complex s,
                              const mount_drive *d)
{
    mount_params pd;
    if (effects_is_on(eff, EFF_STIFFNESS_DRIFT)) {
        pd = *p;
        pd.K_r *= 1 + eff->v[EFF_STIFFNESS_DRIFT][0] * d->t_s;
        p = &pd;
    }
    lin l = lin_effects(p, eff, t, s, d);
    double complex r, cx = 0;
    switch (t) {
    case TEST_STIFFNESS:
        r = cx = lin_c_ftxe(p, &l);
        break;
    case TEST_ACTUATOR:
        cx = lin_c_ftxe(p, &l);
        r = lin_c_ftis(p, &l);
        break;
    case TEST_TUNING:
        cx = lin_c_ftxe(p, &l);
        r = cx + lin_c_ftis(p, &l) * d->h;
        break;
    case TEST_PLUNGER:
        return -s * s * l.g / l.dp * 1e-3; /* mm/s^2 -> m/s^2; no force channel */
    case TEST_PASSIVE:
        r = cx = l.zr + p->A_r * p->A_r * l.psi;
        break;
    case TEST_TRANSMISSIBILITY:
        /* F_T over the engine force F_e.  The base is rigid and the engine
         * rides on the mount, so fixture_compliance has no place here; the
         * load cell's sensor_delay does (F_e's own sensor is taken prompt) */
        r = lin_tr(p, &l, d->h);
        if (effects_is_on(eff, EFF_SENSOR_DELAY))
            r *= cexp(-s * eff->v[EFF_SENSOR_DELAY][0]);
        return r;
    default:
        return NAN;
    }
    if (effects_is_on(eff, EFF_FIXTURE_COMPLIANCE))
        r /= 1.0 + cx / eff->v[EFF_FIXTURE_COMPLIANCE][0];
    if (effects_is_on(eff, EFF_SENSOR_DELAY))
        r *= cexp(-s * eff->v[EFF_SENSOR_DELAY][0]);
    return r;
}
