/*
 * sim.c - RK4 integration of physics.md's equations with the effects of
 * effects.md, sampled like the rig's sensors.
 *
 * The state vector holds every state any configuration can need; the flags
 * computed in sim_new decide which ones move.  One right-hand side, rhs(),
 * serves the integrator, the output function and the linearisation behind
 * sim_warm_start(), so the three can never disagree.
 */
#include "core/sim.h"

#include <complex.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_complex.h>
#include <gsl/gsl_complex_math.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_matrix_complex_double.h>
#include <gsl/gsl_permutation.h>

#include "core/ueff.h"

enum {
    Z_P1,
    Z_P2,
    Z_Q,
    Z_XS,
    Z_VS,
    Z_F,
    Z_FM,
    Z_XE,
    Z_VE,
    Z_C0,
    Z_U0 = Z_C0 + SIM_CTRL_MAX, /* written effects' states */
    NZ = Z_U0 + EFF_USER_MAX * UEFF_MAX_STATES
};
/* inputs: table displacement/velocity, drive current, engine force, the session clock */
enum { W_XT, W_VT, W_I, W_FE, W_T, NW };

/* A written effect switched on, as the simulation runs it. */
typedef struct sim_user {
    const ueff *u;
    int id;           /* its effect id (slot in the effect_set) */
    double *env;      /* its environment: signals, nominal and own parameters, states, lets */
    int z0, ns;       /* its states: z[z0 .. z0+ns) */
    unsigned pts;     /* ueff_points() */
    int ve_in_rubber; /* a rubber term reads v_e (massless top: solved by a second pass) */
} sim_user;

#define STOP_K 1000.0     /* bottom_out end-stop stiffness, N/mm (effects.md) */
#define SUBSTEP_MAX 20000 /* RK4 substeps a sample, at most (a written term stiffer is a fault) */
#define FRICTION_V 0.01   /* coulomb_friction's tanh width, mm/s (effects.md) */

struct sim {
    sim_config c;
    double dt;
    int nsub;                 /* substeps per output step from the static modes */
    double lam_osc, lam_real; /* fastest oscillatory and real modes, rad/s and 1/s */
    /* what moves */
    int bare, engine, fixture, eddy, maxwell, ctrl_ct, ctrl_dt;
    double m; /* plunger mass in use */
    /* excitation */
    double phase; /* rad, at the current output time */
    long long k;  /* output steps taken */
    double z[NZ];
    /* discrete controller: DF2T states and the held output */
    double sos_s[SIM_SOS_MAX][2];
    double u_hold;
    double u_ext;  /* sim_set_current_offset's held excursion, A */
    double u_next; /* the controller's output for the next step, computed at the end of */
    int have_next; /*  this one (so the current sensor can see the step: sim_step) */
    /* sensor_delay: ring of past F_T at output instants */
    double *fbuf;
    int fcap, fhead; /* fhead: index of the newest */
    long long fcount;
    /* the output evaluation at the end of a step is the next step's first
     * RK4 stage when nothing changed in between */
    double k1[NZ];
    int k1_valid;
    int nz;    /* states that can move: the integrator skips the rest */
    double kr; /* K_r in force (stiffness_drift moves it with the clock), N/mm */
    /* written effects */
    int nuser;
    sim_user us[EFF_USER_MAX];
    int coupling;    /* index into us[] of the effect whose coupling links the top, or -1 */
    double lam_user; /* the written terms' fastest rate seen lately, 1/s (substeps) */
    int frozen;      /* > 0: exactly this many substeps per output step (sim_freeze_substeps) */
    int nmax;        /* the most substeps an output step took since sim_max_substeps */
    /* the first failure: a written term not finite, or the state blown up */
    ml_status fault;
    char fault_msg[ML_ERR_MSG];
};

typedef struct sim_out {
    double ft;         /* F_T, N */
    double i;          /* coil current, A */
    double xmeas;      /* displacement sensor, mm */
    double acc;        /* plunger acceleration, mm/s^2 */
    double uf, ux, ui; /* written sensor terms: force, displacement, current */
} sim_out;

sim_config sim_config_default(void)
{
    sim_config c;
    memset(&c, 0, sizeof c);
    c.p = params_nominal();
    c.eff = effects_none();
    c.drive.test = TEST_STIFFNESS;
    c.drive.bias_a = 1.0;
    return c;
}

/* --- the equations ------------------------------------------------------ */

/* The inputs at the phase whose sine and cosine are sn, cs. */
static void inputs_sc(const sim *s, double sn, double cs, double w[NW])
{
    const sim_drive *d = &s->c.drive;
    double om = 2 * M_PI * d->freq_hz;
    w[W_XT] = w[W_VT] = w[W_I] = w[W_FE] = w[W_T] = 0;
    switch (d->test) {
    case TEST_STIFFNESS:
    case TEST_TUNING:
        w[W_XT] = d->disp_mm * sn;
        w[W_VT] = d->disp_mm * om * cs;
        break;
    case TEST_ACTUATOR:
    case TEST_PLUNGER:
        w[W_I] = d->osc_a * sn;
        break;
    case TEST_TRANSMISSIBILITY:
        w[W_FE] = d->force_n * sn;
        break;
    default:
        break;
    }
}

/* The inputs at phase ph (rad) for the drive in force. */
static void inputs_at(const sim *s, double ph, double w[NW]) { inputs_sc(s, sin(ph), cos(ph), w); }

/* Magnetic force on the plunger for current excursion u = i - i_bias (A). */
static double f_mag(const sim *s, double u, double xs)
{
    const effect_set *e = &s->c.eff;
    double b = s->c.drive.bias_a, f;
    if (effects_is_on(e, EFF_CORE_SATURATION)) {
        double isat = e->v[EFF_CORE_SATURATION][0];
        u = isat * tanh(u / isat);
    }
    if (effects_is_on(e, EFF_SQUARE_LAW))
        f = -e->v[EFF_SQUARE_LAW][0] * (2 * b * u + u * u);
    else
        f = -s->c.p.G_s * u;
    if (effects_is_on(e, EFF_MAGNETIC_STIFFNESS))
        f += e->v[EFF_MAGNETIC_STIFFNESS][0] * b * b * xs;
    return f;
}

/* A written term failed (not finite, or a division by zero): remember the
 * first failure, with the file, the line, the point and the time. */
static void user_fault(sim *s, const sim_user *su, ueff_point pt, int line, double t)
{
    if (s->fault != ML_OK)
        return;
    s->fault = ML_ENUMERIC;
    snprintf(s->fault_msg, sizeof s->fault_msg,
             "%s:%d: the %s term of effect %s is not finite (a division by zero or an overflow) at t = %.6g s "
             "(%s test, %g Hz)",
             ueff_file(su->u), line, ueff_point_name(pt), ueff_name(su->u), t, mount_test_name(s->c.drive.test),
             s->c.drive.freq_hz);
}

/* The sum of every written effect's terms at point pt. */
static double user_sum(sim *s, ueff_point pt, double t)
{
    double sum = 0;
    for (int j = 0; j < s->nuser; j++) {
        sim_user *su = &s->us[j];
        if (!(su->pts >> pt & 1u))
            continue;
        double v;
        int line = 0;
        if (ueff_eval(su->u, pt, su->env, &v, &line) != ML_OK) {
            user_fault(s, su, pt, line, t);
            continue;
        }
        sum += v;
    }
    return sum;
}

/* Put a signal into every written effect's environment. */
static void user_set(sim *s, ueff_signal k, double v)
{
    for (int j = 0; j < s->nuser; j++)
        s->us[j].env[k] = v;
}

/* dz = f(z, w); fills *o with the sensors' view.  u_hold is the discrete
 * controller's held output (0 without one).  Written effects' terms are
 * added at their points; a massless top (fixture_compliance, or a written
 * coupling) takes its velocity from the balance of forces on it, with a
 * second pass when a written rubber term reads v_e. */
static void rhs(sim *s, const double *z, const double w[NW], double *dz, sim_out *o)
{
    const mount_params *p = &s->c.p;
    const effect_set *e = &s->c.eff;
    double xe, ve = 0, p1 = s->bare ? 0 : z[Z_P1], q = z[Z_Q];
    double xs = z[Z_XS], vs = z[Z_VS];
    const int massless = s->fixture;

    if (s->engine || massless)
        xe = z[Z_XE];
    else
        xe = w[W_XT];
    if (s->engine)
        ve = z[Z_VE];
    else if (!massless)
        ve = w[W_VT];

    /* the coil current */
    double u = w[W_I] + s->u_hold + s->u_ext;
    if (s->ctrl_ct) {
        const sim_ctrl_ss *c = &s->c.ctrl;
        double y = c->d * w[W_XT];
        for (int j = 0; j < c->n; j++)
            y += c->c[j] * z[Z_C0 + j];
        u += y;
        for (int j = 0; j < c->n; j++) {
            double a = c->b[j] * w[W_XT];
            for (int k = 0; k < c->n; k++)
                a += c->a[j][k] * z[Z_C0 + k];
            dz[Z_C0 + j] = a;
        }
    }
    double b = s->c.drive.bias_a, i = b + u;
    if (s->c.current_limit_a > 0) {
        if (i < 0)
            i = 0;
        if (i > s->c.current_limit_a)
            i = s->c.current_limit_a;
        u = i - b;
    }

    /* written effects: the signals, then their terms at each point */
    double ur = 0, up = 0, utr = 0, uch = 0, ulink = 0;
    if (s->nuser) {
        double sig[UEFF_NSIGNALS] = {xe, ve, w[W_XT], w[W_VT], xs, vs, q, p1, s->bare ? 0 : z[Z_P2],
                                     i,  b,  w[W_T],  NAN};
        for (int j = 0; j < s->nuser; j++) {
            sim_user *su = &s->us[j];
            memcpy(su->env, sig, sizeof sig);
            for (int k = 0; k < su->ns; k++)
                su->env[ueff_state_slot(su->u, k)] = z[su->z0 + k];
        }
        if (!s->bare) {
            ur = user_sum(s, UEFF_RUBBER, w[W_T]);
            utr = user_sum(s, UEFF_TRACK, w[W_T]);
            uch = user_sum(s, UEFF_CHAMBER, w[W_T]);
        }
        up = user_sum(s, UEFF_PLUNGER, w[W_T]);
        if (s->coupling >= 0) {
            sim_user *su = &s->us[s->coupling];
            int line = 0;
            if (ueff_eval(su->u, UEFF_COUPLING, su->env, &ulink, &line) != ML_OK)
                user_fault(s, su, UEFF_COUPLING, line, w[W_T]);
        }
    }

    double fm_inst = f_mag(s, u, xs);
    double fmag = s->eddy ? z[Z_F] : fm_inst;
    double stop = 0;
    if (effects_is_on(e, EFF_BOTTOM_OUT)) {
        double pen = -e->v[EFF_BOTTOM_OUT][0] - xs;
        stop = pen > 0 ? STOP_K * pen : 0;
    }
    /* the guide's dry friction: -fric on the plunger, +fric in F_T */
    double fric =
        effects_is_on(e, EFF_COULOMB_FRICTION) ? e->v[EFF_COULOMB_FRICTION][0] * tanh(vs / FRICTION_V) : 0;
    double fmx = s->maxwell ? z[Z_FM] : 0;
    /* the plunger's written force up acts on it; its reaction -up is in F_T */
    double rest = -p->A_r * p1 + p->k_s * xs + p->b_s * vs - fmag - stop + fric + fmx + ur - up;
    if (massless) {
        double link = s->coupling >= 0 ? ulink : e->v[EFF_FIXTURE_COMPLIANCE][0] * (w[W_XT] - xe);
        ve = (link - s->kr * xe - rest) / p->B_r;
        if (s->nuser) {
            int again = 0;
            for (int j = 0; j < s->nuser; j++)
                again |= s->us[j].ve_in_rubber;
            user_set(s, UEFF_V_E, ve);
            if (again) { /* the rubber's written force reads the velocity the balance gives */
                double ur2 = user_sum(s, UEFF_RUBBER, w[W_T]);
                rest += ur2 - ur;
                ur = ur2;
                ve = (link - s->kr * xe - rest) / p->B_r;
                user_set(s, UEFF_V_E, ve);
            }
        }
    }
    if (s->bare)
        rest = p->k_s * xs + p->b_s * vs - fmag - stop + fric - up;

    double acc = (fmag + stop - fric + up - p->A_s * p1 - p->k_s * xs - p->b_s * vs) / s->m;
    dz[Z_XS] = vs;
    dz[Z_VS] = acc;
    if (!s->bare) {
        double rq = effects_is_on(e, EFF_TURBULENT_TRACK) ? e->v[EFF_TURBULENT_TRACK][0] * fabs(q) : 0;
        dz[Z_P1] = (-p->A_r * ve + p->A_s * vs - q + uch) / p->C1;
        dz[Z_P2] = q / p->C2;
        dz[Z_Q] = (p1 - z[Z_P2] - (p->R_i + rq) * q - utr) / p->I_i;
    } else {
        dz[Z_P1] = dz[Z_P2] = dz[Z_Q] = 0;
    }
    dz[Z_F] = s->eddy ? (fm_inst - z[Z_F]) / e->v[EFF_EDDY_LAG][0] : 0;
    dz[Z_FM] = s->maxwell ? e->v[EFF_RUBBER_VISCOELASTIC][0] * ve - z[Z_FM] / e->v[EFF_RUBBER_VISCOELASTIC][1] : 0;
    if (s->engine) {
        dz[Z_XE] = ve;
        dz[Z_VE] = (w[W_FE] - s->kr * xe - p->B_r * ve + p->A_r * p1 - fmx - ur) / p->M_e;
    } else if (massless) {
        dz[Z_XE] = ve;
        dz[Z_VE] = 0;
    } else {
        dz[Z_XE] = dz[Z_VE] = 0;
    }
    if (!s->ctrl_ct)
        for (int j = 0; j < SIM_CTRL_MAX; j++)
            dz[Z_C0 + j] = 0;
    double ft = s->bare ? rest : s->kr * xe + p->B_r * ve + rest;
    for (int r = Z_U0; r < NZ; r++)
        dz[r] = 0;
    if (s->nuser) {
        user_set(s, UEFF_F_T, ft);
        for (int j = 0; j < s->nuser; j++) {
            sim_user *su = &s->us[j];
            if (!su->ns)
                continue;
            int line = 0;
            if (ueff_eval(su->u, UEFF_DERIV, su->env, &dz[su->z0], &line) != ML_OK)
                user_fault(s, su, UEFF_DERIV, line, w[W_T]);
        }
    }
    if (o) {
        o->ft = ft;
        o->i = i;
        o->xmeas = s->engine ? xe : w[W_XT];
        o->acc = acc;
        o->uf = o->ux = o->ui = 0;
        if (s->nuser) {
            o->uf = user_sum(s, UEFF_FORCE, w[W_T]);
            o->ux = user_sum(s, UEFF_DISPLACEMENT, w[W_T]);
            o->ui = user_sum(s, UEFF_CURRENT, w[W_T]);
        }
    }
}

/* --- set-up ------------------------------------------------------------- */

static double ctrl_norm(const sim_ctrl_ss *c)
{
    double m = 0;
    for (int j = 0; j < c->n; j++) {
        double r = 0;
        for (int k = 0; k < c->n; k++)
            r += fabs(c->a[j][k]);
        if (r > m)
            m = r;
    }
    return m;
}

/* |lambda*h| allowed for a real, decaying mode (RK4 is stable to 2.78; at
 * 1.8 and above the steady-state search's period map turns noisy). */
#define STIFF_MARGIN 1.2

static void plan_substeps(sim *s)
{
    const mount_params *p = &s->c.p;
    const effect_set *e = &s->c.eff;
    double kc = s->bare ? 0 : p->A_s * p->A_s / p->C1;
    double lo = sqrt((p->k_s + kc) / s->m);
    lo = fmax(lo, p->b_s / s->m);
    if (!s->bare) {
        lo = fmax(lo, sqrt((1 / p->C1 + 1 / p->C2) / p->I_i));
        lo = fmax(lo, p->R_i / p->I_i);
    }
    if (effects_is_on(e, EFF_BOTTOM_OUT))
        lo = fmax(lo, sqrt((p->k_s + kc + STOP_K) / s->m));
    if (s->engine)
        lo = fmax(lo, sqrt((p->K_r + p->A_r * p->A_r / p->C1) / p->M_e));
    double lr = 0;
    if (s->fixture && effects_is_on(e, EFF_FIXTURE_COMPLIANCE))
        lr = fmax(lr, (p->K_r + p->A_r * p->A_r / p->C1 + e->v[EFF_FIXTURE_COMPLIANCE][0]) / p->B_r);
    else if (s->fixture) /* a written coupling: the top's own relaxation at least */
        lr = fmax(lr, (p->K_r + p->A_r * p->A_r / p->C1) / p->B_r);
    if (s->eddy)
        lr = fmax(lr, 1 / e->v[EFF_EDDY_LAG][0]);
    if (s->maxwell)
        lr = fmax(lr, 1 / e->v[EFF_RUBBER_VISCOELASTIC][1]);
    if (effects_is_on(e, EFF_COULOMB_FRICTION)) /* the tanh's slope is a stiff damper */
        lr = fmax(lr, e->v[EFF_COULOMB_FRICTION][0] / FRICTION_V / s->m);
    if (s->ctrl_ct)
        lr = fmax(lr, ctrl_norm(&s->c.ctrl));
    s->lam_osc = lo;
    s->lam_real = lr;
    /* RK4: |lambda*h| <= 0.3 keeps oscillatory modes accurate to ~1e-7 a
     * radian; real decaying modes only need stability margin (<= 1.2). */
    int n1 = (int)ceil(s->dt * lo / 0.3), n2 = (int)ceil(s->dt * lr / STIFF_MARGIN);
    s->nsub = n1 > n2 ? n1 : n2;
    if (s->nsub < 1)
        s->nsub = 1;
}

static ml_status user_setup(sim *s, const sim_config *c, ml_err *e);

ml_status sim_new(sim **out, const sim_config *c, double dt, ml_err *e)
{
    *out = NULL;
    if (!(dt > 0) || !isfinite(dt))
        return ml_err_set(e, ML_EINVAL, "simulation step %g s must be positive", dt);
    mount_test t = c->drive.test;
    if (t != TEST_STIFFNESS && t != TEST_ACTUATOR && t != TEST_TUNING && t != TEST_PLUNGER &&
        t != TEST_TRANSMISSIBILITY)
        return ml_err_set(e, ML_EINVAL, "the time simulation cannot run test '%s'", mount_test_name(t));
    if (c->ctrl.n < 0 || c->ctrl.n > SIM_CTRL_MAX || c->sos.nsec < 0 || c->sos.nsec > SIM_SOS_MAX)
        return ml_err_set(e, ML_EINVAL, "controller too large (at most %d states or %d sections)", SIM_CTRL_MAX,
                          SIM_SOS_MAX);
    if (effects_is_on(&c->eff, EFF_MAGNETIC_STIFFNESS)) {
        double b = c->drive.bias_a, km = c->eff.v[EFF_MAGNETIC_STIFFNESS][0];
        double margin = c->p.k_s - km * b * b + c->p.A_s * c->p.A_s / (c->p.C1 + c->p.C2);
        if (margin <= 0)
            return ml_err_set(e, ML_ERANGE,
                              "magnetic_stiffness k_mag=%g at %g A bias leaves the plunger unstable "
                              "(k_s - k_mag*i_bias^2 + A_s^2/(C1+C2) = %g N/mm <= 0)",
                              km, b, margin);
    }
    sim *s = calloc(1, sizeof *s);
    if (!s)
        return ml_err_set(e, ML_ENOMEM, "out of memory for the simulation");
    s->c = *c;
    s->dt = dt;
    s->bare = t == TEST_PLUNGER;
    s->engine = t == TEST_TRANSMISSIBILITY;
    s->fixture = !s->engine && !s->bare && effects_is_on(&c->eff, EFF_FIXTURE_COMPLIANCE);
    s->eddy = effects_is_on(&c->eff, EFF_EDDY_LAG);
    s->maxwell = !s->bare && effects_is_on(&c->eff, EFF_RUBBER_VISCOELASTIC);
    s->ctrl_dt = (t == TEST_TUNING || t == TEST_TRANSMISSIBILITY) && c->sos.nsec > 0;
    s->ctrl_ct = t == TEST_TUNING && !s->ctrl_dt && (c->ctrl.n > 0 || c->ctrl.d != 0);
    s->m = s->bare ? c->p.m_s_bare : c->p.m_s;
    if (effects_is_on(&c->eff, EFF_SENSOR_DELAY)) {
        s->fcap = (int)ceil(c->eff.v[EFF_SENSOR_DELAY][0] / dt) + 8;
        s->fbuf = calloc((size_t)s->fcap, sizeof *s->fbuf);
        if (!s->fbuf) {
            free(s);
            return ml_err_set(e, ML_ENOMEM, "out of memory for the sensor-delay buffer");
        }
    }
    s->nz = Z_C0 + (s->ctrl_ct ? c->ctrl.n : 0);
    ml_status ust = user_setup(s, c, e);
    if (ust != ML_OK) {
        sim_free(s);
        return ust;
    }
    s->fixture |= s->coupling >= 0;
    for (int j = 0; j < s->nuser; j++)
        for (int k = 0; k < s->us[j].ns; k++)
            s->z[s->us[j].z0 + k] = ueff_state_at(s->us[j].u, k)->start;
    s->kr = c->p.K_r;
    if (effects_is_on(&c->eff, EFF_STIFFNESS_DRIFT))
        s->kr = c->p.K_r * (1 + c->eff.v[EFF_STIFFNESS_DRIFT][0] * c->clock0_s);
    plan_substeps(s);
    *out = s;
    return ML_OK;
}

void sim_free(sim *s)
{
    if (!s)
        return;
    for (int j = 0; j < s->nuser; j++)
        free(s->us[j].env);
    free(s->fbuf);
    free(s);
}

/* The written effects switched on in c, set up in s (environments, state
 * slots, the coupling).  On error s is left for the caller to free. */
static ml_status user_setup(sim *s, const sim_config *c, ml_err *e)
{
    s->coupling = -1;
    int zn = Z_U0;
    for (int id = EFF_COUNT; id < EFF_ALL; id++) {
        const ueff *u = effects_user(&c->eff, id);
        if (!u || !effects_is_on(&c->eff, (effect_id)id))
            continue;
        sim_user *su = &s->us[s->nuser++];
        su->u = u;
        su->id = id;
        su->env = calloc((size_t)ueff_env_size(u), sizeof(double));
        if (!su->env)
            return ml_err_set(e, ML_ENOMEM, "out of memory for effect %s", ueff_name(u));
        for (int k = 0; k < PARAM_COUNT; k++)
            su->env[UEFF_ENV_PARAMS + k] = params_get(&c->p, k);
        for (int k = 0; k < ueff_nparams(u); k++)
            su->env[ueff_param_slot(u, k)] = c->eff.v[id][k];
        su->z0 = zn;
        su->ns = ueff_nstates(u);
        zn += su->ns;
        su->pts = ueff_points(u);
        su->ve_in_rubber = ueff_reads(u, UEFF_RUBBER, UEFF_V_E);
        if ((su->pts >> UEFF_COUPLING & 1u) && !s->engine && !s->bare) {
            if (s->coupling >= 0)
                return ml_err_set(e, ML_EINVAL, "%s and %s both write a coupling: the top has one link",
                                  ueff_file(s->us[s->coupling].u), ueff_file(u));
            if (effects_is_on(&c->eff, EFF_FIXTURE_COMPLIANCE))
                return ml_err_set(e, ML_EINVAL,
                                  "%s writes a coupling and fixture_compliance is on: both replace the link "
                                  "between table and top",
                                  ueff_file(u));
            s->coupling = s->nuser - 1;
        }
    }
    if (zn > Z_U0)
        s->nz = zn;
    return ML_OK;
}

int sim_substeps(const sim *s) { return s->nsub; }
double sim_phase(const sim *s) { return s->phase; }
const sim_drive *sim_get_drive(const sim *s) { return &s->c.drive; }

void sim_set_drive(sim *s, const sim_drive *d)
{
    mount_test t = s->c.drive.test;
    s->c.drive = *d;
    s->c.drive.test = t; /* the configuration (which states move) is fixed at sim_new */
    s->k1_valid = 0;
}

void sim_set_current_offset(sim *s, double u_a)
{
    if (u_a != s->u_ext)
        s->k1_valid = 0;
    s->u_ext = u_a;
}

void sim_set_sos(sim *s, const sim_ctrl_sos *sos)
{
    s->c.sos = *sos;
    memset(s->sos_s, 0, sizeof s->sos_s);
    s->u_hold = 0;
    s->have_next = 0;
    s->ctrl_dt = (s->c.drive.test == TEST_TUNING || s->c.drive.test == TEST_TRANSMISSIBILITY) && sos->nsec > 0;
    s->ctrl_ct = s->c.drive.test == TEST_TUNING && !s->ctrl_dt && (s->c.ctrl.n > 0 || s->c.ctrl.d != 0);
    s->nz = Z_C0 + (s->ctrl_ct ? s->c.ctrl.n : 0);
    int zn = Z_U0;
    for (int j = 0; j < s->nuser; j++)
        zn += s->us[j].ns;
    if (zn > Z_U0)
        s->nz = zn;
    s->k1_valid = 0;
}

/* --- discrete controller ------------------------------------------------ */

static double sos_run(sim *s, double x)
{
    const sim_ctrl_sos *f = &s->c.sos;
    double y = x * f->gain;
    for (int k = 0; k < f->nsec; k++) {
        double *st = s->sos_s[k], in = y;
        y = f->b[k][0] * in + st[0];
        st[0] = f->b[k][1] * in - f->a[k][1] * y + st[1];
        st[1] = f->b[k][2] * in - f->a[k][2] * y;
    }
    return y;
}

/* Frequency response of the discrete controller at z = e^{j*w*dt}, with the
 * zero-order hold's (1 - z^-1)/(j*w*dt). */
static double complex sos_response_zoh(const sim *s, double om)
{
    const sim_ctrl_sos *f = &s->c.sos;
    double complex zi = cexp(-I * om * s->dt), h = f->gain;
    for (int k = 0; k < f->nsec; k++)
        h *=
            (f->b[k][0] + f->b[k][1] * zi + f->b[k][2] * zi * zi) / (1.0 + f->a[k][1] * zi + f->a[k][2] * zi * zi);
    if (om > 0)
        h *= (1.0 - zi) / (I * om * s->dt);
    return h;
}

/* --- warm start ----------------------------------------------------------- */

static const double zscale[NZ] = {1e-2, 1e-2, 1e5, 1, 1e2, 10, 10, 1, 1e2, 1, 1, 1, 1, 1, 1, [Z_U0... NZ - 1] = 1};

/* The written states' values at rest, added to what is there. */
static void user_starts(sim *s)
{
    for (int j = 0; j < s->nuser; j++)
        for (int k = 0; k < s->us[j].ns; k++)
            s->z[s->us[j].z0 + k] += ueff_state_at(s->us[j].u, k)->start;
}

void sim_warm_start(sim *s)
{
    double om = 2 * M_PI * s->c.drive.freq_hz;
    memset(s->z, 0, sizeof s->z);
    memset(s->sos_s, 0, sizeof s->sos_s);
    s->u_hold = 0;
    s->have_next = 0;
    s->k1_valid = 0;
    if (!(om > 0)) {
        user_starts(s);
        return;
    }
    /* A = df/dz, B = df/dw at the bias point, by central differences in
     * scaled variables (the equations are linear there but for the
     * nonlinear effects, which this linearises). */
    double z0[NZ] = {0}, w0[NW] = {0}, dp[NZ], dm[NZ];
    double wscale[NW] = {1, 1e2, 1, 10, 1};
    gsl_matrix_complex *m = gsl_matrix_complex_alloc(NZ, NZ);
    gsl_vector_complex *rhs_v = gsl_vector_complex_alloc(NZ), *x = gsl_vector_complex_alloc(NZ);
    gsl_permutation *perm = gsl_permutation_alloc(NZ);
    if (!m || !rhs_v || !x || !perm)
        goto out;
    double complex wph[NW] = {0};
    const sim_drive *d = &s->c.drive;
    switch (d->test) {
    case TEST_STIFFNESS:
    case TEST_TUNING:
        wph[W_XT] = d->disp_mm;
        wph[W_VT] = I * om * d->disp_mm;
        break;
    case TEST_ACTUATOR:
    case TEST_PLUNGER:
        wph[W_I] = d->osc_a;
        break;
    case TEST_TRANSMISSIBILITY:
        wph[W_FE] = d->force_n;
        break;
    default:
        break;
    }
    /* with a discrete controller, the held current it produces */
    /* the discrete controller's sensed input: x_e, or F_e with an engine */
    double ctrl_amp = d->test == TEST_TRANSMISSIBILITY ? d->force_n : d->disp_mm;
    if (s->ctrl_dt)
        wph[W_I] += sos_response_zoh(s, om) * ctrl_amp;
    /* scaled system: (j*w*I - D^-1 A D) y = D^-1 B w, z = D y */
    double a[NZ][NZ];
    for (int j = 0; j < NZ; j++) {
        double h = 1e-6 * zscale[j];
        z0[j] = h;
        rhs(s, z0, w0, dp, NULL);
        z0[j] = -h;
        rhs(s, z0, w0, dm, NULL);
        z0[j] = 0;
        for (int r = 0; r < NZ; r++)
            a[r][j] = (dp[r] - dm[r]) / (2 * h) * zscale[j] / zscale[r];
    }
    double complex bw[NZ] = {0};
    for (int j = 0; j < NW; j++) {
        if (wph[j] == 0)
            continue;
        double h = 1e-6 * wscale[j];
        w0[j] = h;
        rhs(s, z0, w0, dp, NULL);
        w0[j] = -h;
        rhs(s, z0, w0, dm, NULL);
        w0[j] = 0;
        for (int r = 0; r < NZ; r++)
            bw[r] += (dp[r] - dm[r]) / (2 * h) * wph[j];
    }
    /* states that never move have zero rows: pin them to zero */
    for (int r = 0; r < NZ; r++) {
        int any = 0;
        for (int j = 0; j < NZ; j++)
            any |= a[r][j] != 0;
        for (int j = 0; j < NZ; j++)
            gsl_matrix_complex_set(m, r, j, gsl_complex_rect(-a[r][j], r == j && any ? om : 0));
        if (!any)
            gsl_matrix_complex_set(m, r, r, gsl_complex_rect(1, 0));
        gsl_vector_complex_set(rhs_v, r, gsl_complex_rect(creal(bw[r]) / zscale[r], cimag(bw[r]) / zscale[r]));
    }
    int sg;
    if (gsl_linalg_complex_LU_decomp(m, perm, &sg) != 0 || gsl_linalg_complex_LU_solve(m, perm, rhs_v, x) != 0)
        goto out;
    double complex zp[NZ];
    for (int r = 0; r < NZ; r++) {
        gsl_complex v = gsl_vector_complex_get(x, r);
        zp[r] = (GSL_REAL(v) + I * GSL_IMAG(v)) * zscale[r];
        if (!isfinite(creal(zp[r])) || !isfinite(cimag(zp[r])))
            goto out;
    }
    double complex e0 = cexp(I * s->phase);
    for (int r = 0; r < NZ; r++)
        s->z[r] = cimag(zp[r] * e0);
    user_starts(s);
    if (s->ctrl_dt) {
        /* DF2T states at steady state for the sampled input x_n = X sin(phase_n) */
        double complex zi = cexp(-I * om * s->dt), u = ctrl_amp * s->c.sos.gain;
        for (int k = 0; k < s->c.sos.nsec; k++) {
            const double *bb = s->c.sos.b[k], *aa = s->c.sos.a[k];
            double complex y = u * (bb[0] + bb[1] * zi + bb[2] * zi * zi) / (1.0 + aa[1] * zi + aa[2] * zi * zi);
            double complex s2 = bb[2] * u - aa[2] * y, s1 = bb[1] * u - aa[1] * y + s2 * zi;
            /* states after processing sample n-1, seen at sample n */
            s->sos_s[k][0] = cimag(s1 * e0 * zi);
            s->sos_s[k][1] = cimag(s2 * e0 * zi);
            u = y;
        }
    }
    /* sensor_delay history: the steady-state F_T at past output instants */
    if (s->fbuf) {
        double z1[NZ], w[NW], dz[NZ];
        sim_out o;
        for (int k = s->fcap - 1; k >= 0; k--) {
            double ph = s->phase - om * s->dt * k;
            double complex ek = cexp(I * ph);
            for (int r = 0; r < NZ; r++)
                z1[r] = cimag(zp[r] * ek);
            inputs_at(s, ph, w);
            rhs(s, z1, w, dz, &o);
            s->fhead = (s->fhead + 1) % s->fcap;
            s->fbuf[s->fhead] = o.ft;
        }
        s->fcount = s->fcap;
    }
out:
    gsl_permutation_free(perm);
    gsl_vector_complex_free(x);
    gsl_vector_complex_free(rhs_v);
    gsl_matrix_complex_free(m);
}

/* --- stepping ------------------------------------------------------------- */

/* F_T delayed by tau_d, by cubic Lagrange interpolation in the ring. */
static double delayed_force(const sim *s, double ft_now)
{
    double tau = s->c.eff.v[EFF_SENSOR_DELAY][0] / s->dt; /* in samples */
    long long avail = s->fcount < s->fcap ? s->fcount : s->fcap;
    if (avail < 4)
        return ft_now;
    int m = (int)floor(tau);
    double fr = tau - m; /* want sample at index (newest - m - fr) */
    /* four points newest-m+1 .. newest-m-2 when possible (centred), shifted
     * to stay inside what is stored */
    int base = m - 1; /* offset of the first point from newest */
    if (base < 0)
        base = 0;
    if (base + 3 >= avail)
        base = (int)avail - 4;
    double x = tau - base; /* position in offsets from point 0 */
    double y[4];
    for (int j = 0; j < 4; j++)
        y[j] = s->fbuf[((s->fhead - base - j) % s->fcap + s->fcap) % s->fcap];
    (void)fr;
    double l0 = (x - 1) * (x - 2) * (x - 3) / -6.0, l1 = x * (x - 2) * (x - 3) / 2.0;
    double l2 = x * (x - 1) * (x - 3) / -2.0, l3 = x * (x - 1) * (x - 2) / 6.0;
    return l0 * y[0] + l1 * y[1] + l2 * y[2] + l3 * y[3];
}

/* The session clock at output step k. */
static double sim_clock(const sim *s, long long k) { return s->c.clock0_s + (double)k * s->dt; }

/* Integrate s->z over one output step in n RK4 substeps from the phase and
 * clock in force (neither is advanced here).  k1 of each substep is f at
 * the end of the one before. */
static void rk4_output_step(sim *s, int n)
{
    double om = 2 * M_PI * s->c.drive.freq_hz;
    double h = s->dt / n, dph = om * h, t0 = sim_clock(s, s->k);
    double k1[NZ], k2[NZ], k3[NZ], k4[NZ], zt[NZ], w[NW];
    memcpy(zt, s->z, sizeof zt);
    double *z = s->z, ph = s->phase;
    const int nz = s->nz;
    /* the excitation's sine and cosine advance by rotation */
    double ch = cos(0.5 * dph), sh = sin(0.5 * dph), sn0 = sin(ph), cs0 = cos(ph);
    if (s->k1_valid) {
        memcpy(k1, s->k1, sizeof k1);
    } else {
        inputs_sc(s, sn0, cs0, w);
        w[W_T] = t0;
        rhs(s, z, w, k1, NULL);
    }
    for (int j = 0; j < n; j++) {
        if ((j & 7) == 0) { /* re-anchored every 8 substeps: no error accumulates */
            sn0 = sin(ph);
            cs0 = cos(ph);
        }
        double tj = t0 + j * h;
        double sn1 = sn0 * ch + cs0 * sh, cs1 = cs0 * ch - sn0 * sh;
        double sn2 = sn1 * ch + cs1 * sh, cs2 = cs1 * ch - sn1 * sh;
        for (int r = 0; r < nz; r++)
            zt[r] = z[r] + 0.5 * h * k1[r];
        inputs_sc(s, sn1, cs1, w);
        w[W_T] = tj + 0.5 * h;
        rhs(s, zt, w, k2, NULL);
        for (int r = 0; r < nz; r++)
            zt[r] = z[r] + 0.5 * h * k2[r];
        rhs(s, zt, w, k3, NULL);
        for (int r = 0; r < nz; r++)
            zt[r] = z[r] + h * k3[r];
        inputs_sc(s, sn2, cs2, w);
        w[W_T] = tj + h;
        rhs(s, zt, w, k4, NULL);
        for (int r = 0; r < nz; r++)
            z[r] += h / 6.0 * (k1[r] + 2 * k2[r] + 2 * k3[r] + k4[r]);
        ph += dph;
        sn0 = sn2;
        cs0 = cs2;
        /* f at the new state: the next substep's k1 */
        inputs_sc(s, sn0, cs0, w);
        w[W_T] = tj + h;
        rhs(s, z, w, k1, NULL);
    }
}

/* The written terms' fastest rate at the present state, 1/s: the diagonal
 * of the Jacobian of the rows they write (a damper-like stiffness: dry
 * friction's slope, a Dahl state's relaxation, a stiff link on a massless
 * top) and the plunger's spring (an end stop): what RK4's stability needs. */
static double user_rate(sim *s)
{
    double w[NW], f0[NZ], f1[NZ], z1[NZ];
    inputs_at(s, s->phase, w);
    w[W_T] = sim_clock(s, s->k);
    rhs(s, s->z, w, f0, NULL);
    int rows[NZ], nr = 0;
    rows[nr++] = Z_VS;
    if (s->fixture)
        rows[nr++] = Z_XE;
    if (!s->bare) {
        rows[nr++] = Z_Q;
        rows[nr++] = Z_P1;
    }
    for (int j = 0; j < s->nuser; j++)
        for (int k = 0; k < s->us[j].ns; k++)
            rows[nr++] = s->us[j].z0 + k;
    double lam = 0;
    for (int a = 0; a < nr; a++) {
        int r = rows[a];
        double hz = 1e-7 * fmax(fabs(s->z[r]), zscale[r] * 1e-3);
        memcpy(z1, s->z, sizeof z1);
        z1[r] += hz;
        rhs(s, z1, w, f1, NULL);
        lam = fmax(lam, fabs(f1[r] - f0[r]) / hz);
        if (r == Z_VS) { /* the plunger's spring: x_s's column of the v_s row */
            memcpy(z1, s->z, sizeof z1);
            double hx = 1e-7 * fmax(fabs(s->z[Z_XS]), 1e-3);
            z1[Z_XS] += hx;
            rhs(s, z1, w, f1, NULL);
            double k = fabs(f1[Z_VS] - f0[Z_VS]) / hx;
            lam = fmax(lam, 4 * sqrt(k)); /* an oscillatory mode wants |lambda h| <= 0.3, not 1.2 */
        }
    }
    return isfinite(lam) ? lam : 0;
}

static int state_finite(const sim *s)
{
    for (int r = 0; r < s->nz; r++)
        if (!isfinite(s->z[r]))
            return 0;
    return 1;
}

void sim_step(sim *s, sim_sample *out)
{
    if (effects_is_on(&s->c.eff, EFF_STIFFNESS_DRIFT)) {
        double kr = s->c.p.K_r * (1 + s->c.eff.v[EFF_STIFFNESS_DRIFT][0] * sim_clock(s, s->k));
        if (kr != s->kr)
            s->k1_valid = 0;
        s->kr = kr;
    }
    if (s->ctrl_dt) {
        double w[NW];
        inputs_at(s, s->phase, w);
        s->u_hold = s->have_next ? s->u_next : sos_run(s, s->engine ? w[W_FE] : w[W_XT]);
        s->have_next = 0;
        s->k1_valid = 0;
    }
    int n = s->nsub;
    if (effects_is_on(&s->c.eff, EFF_TURBULENT_TRACK) && !s->bare) {
        /* the quadratic loss stiffens the flow equation as |q| grows */
        double lt = 2 * s->c.eff.v[EFF_TURBULENT_TRACK][0] * fabs(s->z[Z_Q]) / s->c.p.I_i;
        int nt = (int)ceil(s->dt * lt / STIFF_MARGIN);
        if (nt > n)
            n = nt;
    }
    if (s->frozen > 0) {
        n = s->frozen;
    } else if (s->nuser && s->fault == ML_OK) {
        /* the rate seen lately: a term stiff at a turnaround is met again */
        s->lam_user = fmax(user_rate(s), 0.995 * s->lam_user);
        double nu = ceil(s->dt * s->lam_user / STIFF_MARGIN);
        if (nu > SUBSTEP_MAX) { /* a written term too stiff to integrate: said, never a hang */
            s->fault = ML_ENUMERIC;
            snprintf(s->fault_msg, sizeof s->fault_msg,
                     "the equations are too stiff at t = %.6g s (%s test, %g Hz): a written term's rate %.3g 1/s "
                     "needs more than %d substeps a sample",
                     sim_clock(s, s->k), mount_test_name(s->c.drive.test), s->c.drive.freq_hz, s->lam_user,
                     SUBSTEP_MAX);
        } else if (nu > n) {
            n = (int)nu;
        }
    }
    if (s->nuser && s->fault == ML_OK) { /* a written term may still outrun the estimate: retry finer */
        double z0[NZ];
        memcpy(z0, s->z, sizeof z0);
        int tries = 0;
        for (;;) {
            rk4_output_step(s, n);
            if ((state_finite(s) && s->fault == ML_OK) || tries++ == 4 || n > SUBSTEP_MAX / 4)
                break;
            /* a term that overflowed on the coarse substeps is no fault if
             * the finer ones cure it: only the last try's fault stands */
            memcpy(s->z, z0, sizeof z0);
            s->k1_valid = 0;
            s->fault = ML_OK;
            n *= 4;
        }
        if (!state_finite(s) && s->fault == ML_OK) {
            s->fault = ML_ENUMERIC;
            snprintf(s->fault_msg, sizeof s->fault_msg,
                     "the equations blew up at t = %.6g s (%s test, %g Hz): a written term drives a state to "
                     "infinity",
                     sim_clock(s, s->k), mount_test_name(s->c.drive.test), s->c.drive.freq_hz);
        }
    } else {
        rk4_output_step(s, n);
    }
    if (n > s->nmax)
        s->nmax = n;
    double om = 2 * M_PI * s->c.drive.freq_hz;
    s->phase = fmod(s->phase + om * s->dt, 2 * M_PI);
    if (s->phase < 0)
        s->phase += 2 * M_PI;
    s->k++;
    sim_out o;
    double w[NW];
    inputs_at(s, s->phase, w);
    w[W_T] = sim_clock(s, s->k);
    rhs(s, s->z, w, s->k1, &o);
    s->k1_valid = 1;
    if (s->ctrl_dt && s->engine) {
        /* The held current steps at this instant from u_hold to the
         * controller's next output.  The sensors read the mean of the two
         * sides (a real coil's current and force cannot step): so the
         * samples' fundamental is the staircase's, half a step behind the
         * controller's input, for current and force alike.  Reading the old
         * side alone put the current a full step behind (0.7 degrees at
         * 40 Hz at 10 kHz) and biased the measured current law I/F_e.  Only
         * with an engine (the transmissibility test, issue 24): the tuning
         * test reads the old side still, as the firmware's plant does
         * (firmware/plant.c mirrors this file; moving both is left). */
        s->u_next = sos_run(s, s->engine ? w[W_FE] : w[W_XT]);
        s->have_next = 1;
        double held = s->u_hold, dz2[NZ];
        sim_out o2;
        s->u_hold = s->u_next;
        rhs(s, s->z, w, dz2, &o2);
        s->u_hold = held;
        o.i = 0.5 * (o.i + o2.i);
        o.ft = 0.5 * (o.ft + o2.ft);
        o.acc = 0.5 * (o.acc + o2.acc);
    }
    double fmeas = o.ft;
    if (s->fbuf) {
        s->fhead = (s->fhead + 1) % s->fcap;
        s->fbuf[s->fhead] = o.ft;
        s->fcount++;
        fmeas = delayed_force(s, o.ft);
    }
    if (effects_is_on(&s->c.eff, EFF_INTERFERENCE)) {
        const double *v = s->c.eff.v[EFF_INTERFERENCE];
        fmeas += v[0] * sin(2 * M_PI * v[1] * sim_clock(s, s->k) + v[2]);
    }
    fmeas += o.uf;
    out->t = (double)s->k * s->dt;
    out->current_a = o.i + o.ui;
    out->disp_mm = o.xmeas + o.ux;
    out->force_n = fmeas;
    out->accel_ms2 = o.acc * 1e-3;
    out->fe_n = w[W_FE];
    out->x_s = s->z[Z_XS];
    out->q = s->z[Z_Q];
    if (s->fault != ML_OK || !isfinite(out->force_n) || !isfinite(out->disp_mm) || !isfinite(out->current_a) ||
        !isfinite(out->accel_ms2)) { /* never a non-finite reading: the fault says why */
        if (s->fault == ML_OK) {
            s->fault = ML_ENUMERIC;
            snprintf(s->fault_msg, sizeof s->fault_msg, "the simulation's outputs are not finite at t = %.6g s",
                     sim_clock(s, s->k));
        }
        out->current_a = out->disp_mm = out->force_n = out->accel_ms2 = out->x_s = out->q = 0;
    }
}

ml_status sim_status(const sim *s, ml_err *e)
{
    if (s->fault == ML_OK)
        return ML_OK;
    return ml_err_set(e, s->fault, "%s", s->fault_msg);
}

int sim_state_len(void) { return NZ; }

void sim_freeze_substeps(sim *s, int n) { s->frozen = n > 0 ? n : 0; }

int sim_max_substeps(sim *s)
{
    int n = s->nmax;
    s->nmax = 0;
    return n;
}

void sim_get_state(const sim *s, double *z) { memcpy(z, s->z, sizeof s->z); }

void sim_set_state(sim *s, const double *z, double phase)
{
    memcpy(s->z, z, sizeof s->z);
    s->phase = phase;
    s->k1_valid = 0;
}

int sim_active_states(const sim *s, int *idx)
{
    int n = 0;
    if (!s->bare) {
        idx[n++] = Z_P1;
        idx[n++] = Z_P2;
        idx[n++] = Z_Q;
    }
    idx[n++] = Z_XS;
    idx[n++] = Z_VS;
    if (s->eddy)
        idx[n++] = Z_F;
    if (s->maxwell)
        idx[n++] = Z_FM;
    if (s->engine || s->fixture)
        idx[n++] = Z_XE;
    if (s->engine)
        idx[n++] = Z_VE;
    if (s->ctrl_ct)
        for (int j = 0; j < s->c.ctrl.n; j++)
            idx[n++] = Z_C0 + j;
    for (int j = 0; j < s->nuser; j++)
        for (int k = 0; k < s->us[j].ns; k++)
            idx[n++] = s->us[j].z0 + k;
    return n;
}

double sim_state_scale(int r) { return r >= 0 && r < NZ ? zscale[r] : 1; }
