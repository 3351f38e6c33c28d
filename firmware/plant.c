/*
 * plant.c - core/sim.c's right-hand side and RK4 step in single precision
 * (see plant.h for what differs and why).  Read it beside core/sim.c: the
 * functions keep its names and order so a change there is easy to carry.
 */
#include "firmware/plant.h"

#include <math.h>
#include <string.h>

#include "core/mount.h"

enum { Z_P1, Z_P2, Z_Q, Z_XS, Z_VS, Z_F, Z_FM, Z_XE, Z_VE };
enum { W_XT, W_VT, W_I, W_FE, NW };

#define STOP_K 1000.0f /* bottom_out end-stop stiffness, N/mm (as core/sim.c) */

#define FRICTION_V 0.01f /* coulomb_friction's tanh width, mm/s (core/sim.c) */
#define ON(e) effects_is_on(&s->eff, (e))

int plant_substeps(const plant *s) { return s->nsub; }

static void plan_substeps(plant *s)
{
    const mount_params *p = &s->p;
    double kc = s->bare ? 0 : p->A_s * p->A_s / p->C1, m = s->m;
    double lo = sqrt((p->k_s + kc) / m);
    lo = fmax(lo, p->b_s / m);
    if (!s->bare) {
        lo = fmax(lo, sqrt((1 / p->C1 + 1 / p->C2) / p->I_i));
        lo = fmax(lo, p->R_i / p->I_i);
    }
    if (ON(EFF_BOTTOM_OUT))
        lo = fmax(lo, sqrt((p->k_s + kc + STOP_K) / m));
    if (s->engine)
        lo = fmax(lo, sqrt((p->K_r + p->A_r * p->A_r / p->C1) / p->M_e));
    double lr = 0;
    if (s->fixture)
        lr = fmax(lr, (p->K_r + p->A_r * p->A_r / p->C1 + s->eff.v[EFF_FIXTURE_COMPLIANCE][0]) / p->B_r);
    if (s->eddy)
        lr = fmax(lr, 1 / s->eff.v[EFF_EDDY_LAG][0]);
    if (s->maxwell)
        lr = fmax(lr, 1 / s->eff.v[EFF_RUBBER_VISCOELASTIC][1]);
    /* the tanh's slope is a stiff damper (FRICTION_V, in double as core/sim.c) */
    if (ON(EFF_COULOMB_FRICTION))
        lr = fmax(lr, s->eff.v[EFF_COULOMB_FRICTION][0] / 0.01 / m);
    int n1 = (int)ceil(s->dt * lo / 0.3), n2 = (int)ceil(s->dt * lr / 1.2);
    s->nsub = n1 > n2 ? n1 : n2;
    if (s->nsub < 1)
        s->nsub = 1;
}

void plant_init(plant *s, const mount_params *p, const effect_set *eff, double dt, float current_limit_a)
{
    memset(s, 0, sizeof *s);
    s->p = *p;
    s->eff = *eff;
    s->dt = (float)dt;
    s->current_limit_a = current_limit_a;
    s->K_r = (float)p->K_r, s->B_r = (float)p->B_r, s->A_r = (float)p->A_r;
    s->C1 = (float)p->C1, s->C2 = (float)p->C2, s->I_i = (float)p->I_i, s->R_i = (float)p->R_i;
    s->A_s = (float)p->A_s, s->k_s = (float)p->k_s, s->b_s = (float)p->b_s, s->G_s = (float)p->G_s;
    s->M_e = (float)p->M_e;
    const double(*v)[EFFECT_MAX_PARAMS] = eff->v;
    s->e_kappa = (float)v[EFF_SQUARE_LAW][0];
    s->e_isat = (float)v[EFF_CORE_SATURATION][0];
    s->e_kmag = (float)v[EFF_MAGNETIC_STIFFNESS][0];
    s->e_tau_e = (float)v[EFF_EDDY_LAG][0];
    s->e_xgap = (float)v[EFF_BOTTOM_OUT][0];
    s->e_rq = (float)v[EFF_TURBULENT_TRACK][0];
    s->e_km = (float)v[EFF_RUBBER_VISCOELASTIC][0];
    s->e_taum = (float)v[EFF_RUBBER_VISCOELASTIC][1];
    s->e_kf = (float)v[EFF_FIXTURE_COMPLIANCE][0];
    s->e_taud = (float)v[EFF_SENSOR_DELAY][0];
    s->e_fc = (float)v[EFF_COULOMB_FRICTION][0];
    s->e_rate = (float)v[EFF_STIFFNESS_DRIFT][0];
    s->e_iamp = (float)v[EFF_INTERFERENCE][0];
    s->e_iphase = (float)v[EFF_INTERFERENCE][2];
    /* cycles per sample, |f_i*dt| < 1: its fraction in 64-bit fixed point */
    double cyc = v[EFF_INTERFERENCE][1] * dt;
    cyc -= floor(cyc);
    s->i_inc = (uint64_t)ldexp(cyc, 64);
    s->kr = s->K_r;
    plant_reset(s, TEST_STIFFNESS);
}

void plant_reset(plant *s, int test)
{
    s->test = test;
    s->bare = test == TEST_PLUNGER;
    s->engine = test == TEST_TRANSMISSIBILITY;
    s->fixture = !s->bare && !s->engine && ON(EFF_FIXTURE_COMPLIANCE);
    s->eddy = ON(EFF_EDDY_LAG);
    s->maxwell = !s->bare && ON(EFF_RUBBER_VISCOELASTIC);
    s->m = (float)(s->bare ? s->p.m_s_bare : s->p.m_s);
    memset(s->z, 0, sizeof s->z);
    memset(s->fbuf, 0, sizeof s->fbuf);
    s->fhead = s->fcount = 0;
    s->fcap = 0;
    if (ON(EFF_SENSOR_DELAY)) {
        s->fcap = (int)ceilf(s->e_taud / s->dt) + 8;
        if (s->fcap > PLANT_DELAY_MAX)
            s->fcap = PLANT_DELAY_MAX;
    }
    plan_substeps(s);
}

/* --- the equations (core/sim.c's f_mag and rhs) -------------------------- */

static float f_mag(const plant *s, float b, float u, float xs)
{
    float f;
    if (ON(EFF_CORE_SATURATION))
        u = s->e_isat * tanhf(u / s->e_isat);
    if (ON(EFF_SQUARE_LAW))
        f = -s->e_kappa * (2 * b * u + u * u);
    else
        f = -s->G_s * u;
    if (ON(EFF_MAGNETIC_STIFFNESS))
        f += s->e_kmag * b * b * xs;
    return f;
}

typedef struct out4 {
    float ft, i, xmeas, acc;
} out4;

static void rhs(const plant *s, const plant_drive *d, const float *z, const float w[NW], float *dz, out4 *o)
{
    float xe, ve = 0, p1 = s->bare ? 0 : z[Z_P1], q = z[Z_Q];
    float xs = z[Z_XS], vs = z[Z_VS];
    if (s->engine)
        xe = z[Z_XE], ve = z[Z_VE];
    else if (s->fixture)
        xe = z[Z_XE];
    else
        xe = w[W_XT], ve = w[W_VT];

    float u = w[W_I] + d->ctrl_a;
    float b = d->bias_a, i = b + u;
    if (s->current_limit_a > 0) {
        if (i < 0)
            i = 0;
        if (i > s->current_limit_a)
            i = s->current_limit_a;
        u = i - b;
    }
    float fm_inst = f_mag(s, b, u, xs);
    float fmag = s->eddy ? z[Z_F] : fm_inst;
    float stop = 0;
    if (ON(EFF_BOTTOM_OUT)) {
        float pen = -s->e_xgap - xs;
        stop = pen > 0 ? STOP_K * pen : 0;
    }
    /* the guide's dry friction: -fric on the plunger, +fric in F_T */
    float fric = ON(EFF_COULOMB_FRICTION) ? s->e_fc * tanhf(vs / FRICTION_V) : 0;
    float fmx = s->maxwell ? z[Z_FM] : 0;
    float rest = -s->A_r * p1 + s->k_s * xs + s->b_s * vs - fmag - stop + fric + fmx;
    if (s->fixture)
        ve = (s->e_kf * (w[W_XT] - xe) - s->kr * xe - rest) / s->B_r;
    if (s->bare)
        rest = s->k_s * xs + s->b_s * vs - fmag - stop + fric;

    float acc = (fmag + stop - fric - s->A_s * p1 - s->k_s * xs - s->b_s * vs) / s->m;
    dz[Z_XS] = vs;
    dz[Z_VS] = acc;
    if (!s->bare) {
        float rq = ON(EFF_TURBULENT_TRACK) ? s->e_rq * fabsf(q) : 0;
        dz[Z_P1] = (-s->A_r * ve + s->A_s * vs - q) / s->C1;
        dz[Z_P2] = q / s->C2;
        dz[Z_Q] = (p1 - z[Z_P2] - (s->R_i + rq) * q) / s->I_i;
    } else {
        dz[Z_P1] = dz[Z_P2] = dz[Z_Q] = 0;
    }
    dz[Z_F] = s->eddy ? (fm_inst - z[Z_F]) / s->e_tau_e : 0;
    dz[Z_FM] = s->maxwell ? s->e_km * ve - z[Z_FM] / s->e_taum : 0;
    dz[Z_XE] = s->fixture || s->engine ? ve : 0;
    dz[Z_VE] = s->engine ? (w[W_FE] - s->kr * xe - s->B_r * ve + s->A_r * p1 - fmx) / s->M_e : 0;
    if (o) {
        o->ft = s->bare ? rest : s->kr * xe + s->B_r * ve + rest;
        o->i = i;
        o->xmeas = s->engine ? xe : w[W_XT];
        o->acc = acc;
    }
}

static void inputs_sc(const plant *s, const plant_drive *d, float om, float sn, float cs, float w[NW])
{
    w[W_XT] = w[W_VT] = w[W_I] = w[W_FE] = 0;
    if (s->test == TEST_STIFFNESS || s->test == TEST_TUNING) {
        w[W_XT] = d->amp_mm * sn;
        w[W_VT] = d->amp_mm * om * cs;
    } else if (s->test == TEST_TRANSMISSIBILITY) {
        w[W_FE] = d->force_n * sn;
    } else {
        w[W_I] = d->osc_a * sn;
    }
}

/* --- stepping (core/sim.c's delayed_force and sim_step) -------------------- */

static float delayed_force(const plant *s, float ft_now)
{
    float tau = s->e_taud / s->dt;
    int avail = s->fcount < s->fcap ? s->fcount : s->fcap;
    if (avail < 4)
        return ft_now;
    int m = (int)floorf(tau), base = m - 1;
    if (base < 0)
        base = 0;
    if (base + 3 >= avail)
        base = avail - 4;
    float x = tau - (float)base, y[4];
    for (int j = 0; j < 4; j++)
        y[j] = s->fbuf[((s->fhead - base - j) % s->fcap + s->fcap) % s->fcap];
    float l0 = (x - 1) * (x - 2) * (x - 3) / -6.0f, l1 = x * (x - 2) * (x - 3) / 2.0f;
    float l2 = x * (x - 1) * (x - 3) / -2.0f, l3 = x * (x - 1) * (x - 2) / 6.0f;
    return l0 * y[0] + l1 * y[1] + l2 * y[2] + l3 * y[3];
}

void plant_step(plant *s, const plant_drive *d, plant_sample *out)
{
    if (d->test != s->test)
        plant_reset(s, d->test);
    if (ON(EFF_STIFFNESS_DRIFT)) /* at the step's start, as core/sim.c's sim_clock(s, s->k) */
        s->kr = s->K_r * (1 + s->e_rate * ((float)((int64_t)d->index - 1) * s->dt));
    int n = s->nsub;
    if (ON(EFF_TURBULENT_TRACK) && !s->bare) {
        float lt = 2 * s->e_rq * fabsf(s->z[Z_Q]) / s->I_i;
        int nt = (int)ceilf(s->dt * lt / 1.2f);
        if (nt > n)
            n = nt;
    }
    const float h = s->dt / (float)n, dph = d->dphase / (float)n, om = d->dphase / s->dt;
    float k1[PLANT_NZ], k2[PLANT_NZ], k3[PLANT_NZ], k4[PLANT_NZ], zt[PLANT_NZ], w[NW];
    float *z = s->z, ph = d->phase;
    const float ch = cosf(0.5f * dph), sh = sinf(0.5f * dph);
    for (int j = 0; j < n; j++) {
        float sn0 = sinf(ph), cs0 = cosf(ph);
        float sn1 = sn0 * ch + cs0 * sh, cs1 = cs0 * ch - sn0 * sh;
        float sn2 = sn1 * ch + cs1 * sh, cs2 = cs1 * ch - sn1 * sh;
        inputs_sc(s, d, om, sn0, cs0, w);
        rhs(s, d, z, w, k1, NULL);
        for (int r = 0; r < PLANT_NZ; r++)
            zt[r] = z[r] + 0.5f * h * k1[r];
        inputs_sc(s, d, om, sn1, cs1, w);
        rhs(s, d, zt, w, k2, NULL);
        for (int r = 0; r < PLANT_NZ; r++)
            zt[r] = z[r] + 0.5f * h * k2[r];
        rhs(s, d, zt, w, k3, NULL);
        for (int r = 0; r < PLANT_NZ; r++)
            zt[r] = z[r] + h * k3[r];
        inputs_sc(s, d, om, sn2, cs2, w);
        rhs(s, d, zt, w, k4, NULL);
        for (int r = 0; r < PLANT_NZ; r++)
            z[r] += h / 6.0f * (k1[r] + 2 * k2[r] + 2 * k3[r] + k4[r]);
        ph += dph;
    }
    out4 o;
    inputs_sc(s, d, om, sinf(ph), cosf(ph), w);
    rhs(s, d, z, w, k1, &o);
    float fmeas = o.ft;
    if (s->fcap > 0) {
        s->fhead = (s->fhead + 1) % s->fcap;
        s->fbuf[s->fhead] = o.ft;
        s->fcount++;
        fmeas = delayed_force(s, o.ft);
    }
    if (ON(EFF_INTERFERENCE)) { /* at the step's end, t = index*dt */
        uint64_t cyc = (uint64_t)d->index * s->i_inc;
        float th = (float)(uint32_t)(cyc >> 32) * (float)(2.0 * M_PI / 4294967296.0);
        fmeas += s->e_iamp * sinf(th + s->e_iphase);
    }
    out->current_a = o.i;
    out->disp_mm = o.xmeas;
    out->force_n = fmeas;
    out->accel_ms2 = o.acc * 1e-3f;
    out->fe_n = w[W_FE];
    out->x_s = z[Z_XS];
}
