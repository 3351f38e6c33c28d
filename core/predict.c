/*
 * predict.c - per-step model predictions: closed forms, and harmonic balance.
 *
 * The mount is linear except for a few terms.  At each harmonic frequency
 * s = j*k*w the linear mount maps four sources to three outputs:
 *
 *   sources: X_t  shaker table displacement (mm)
 *            Fm   magnetic force before the eddy lag (N), set by the imposed current
 *            U    extra pressure drop in the track, R_q*q*|q| (N/mm^2)
 *            Fb   end-stop force on the plunger (N)
 *   outputs: Q    track flow (mm^3/s), Xs plunger travel (mm), F measured force (N)
 *
 * (lin_solve; it folds in every linear effect, fixture_compliance's feedback
 * and sensor_delay included).  Fm is known from the current, so the drive
 * nonlinearities need no iteration; U and Fb depend on the states Q and Xs,
 * and the balance solves z = Phi(z) for their Fourier coefficients.
 *
 * Real coefficient layout of a periodic signal y(th), th = w*t:
 *   z[0] = DC, z[2k-1] = a_k (cos k th), z[2k] = b_k (sin k th),
 * and its phasor (sine.h) at harmonic k is b_k + j*a_k.
 */
#include "core/predict.h"
#include "core/steady.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define HB_KMAX PREDICT_HB_HARM
#define HB_MMAX (4 * HB_KMAX + 4)
#define HB_N PREDICT_HB_N
#define STOP_K 1000.0 /* bottom_out's end-stop stiffness, N/mm (effects.md) */

enum { SRC_XT, SRC_FM, SRC_U, SRC_FB, NSRC };
enum { OUT_Q, OUT_XS, OUT_F, OUT_P1, OUT_P2, OUT_FL, OUT_FMX, NOUT };

/* Outputs per unit source at one frequency. */
typedef struct lin_map {
    double complex c[NOUT][NSRC];
} lin_map;

/* Outputs for table displacement xe given directly (no fixture feedback). */
static void lin_direct(const mount_params *p, const effect_set *eff, double bias, double complex s,
                       const double complex src[NSRC], double complex xe, double complex out[NOUT])
{
    double complex zr = p->K_r + p->B_r * s;
    if (effects_is_on(eff, EFF_RUBBER_VISCOELASTIC)) {
        double km = eff->v[EFF_RUBBER_VISCOELASTIC][0], tau = eff->v[EFF_RUBBER_VISCOELASTIC][1];
        zr += km * tau * s / (1.0 + tau * s);
    }
    double complex d = p->I_i * p->C2 * s * s + p->R_i * p->C2 * s + 1.0;
    double complex den = p->C2 + p->C1 * d;
    double complex psi = d / den, w = p->C2 / den;
    double complex lag = effects_is_on(eff, EFF_EDDY_LAG) ? 1.0 / (1.0 + eff->v[EFF_EDDY_LAG][0] * s) : 1.0;
    double kmb = effects_is_on(eff, EFF_MAGNETIC_STIFFNESS) ? eff->v[EFF_MAGNETIC_STIFFNESS][0] * bias * bias : 0;
    double complex ks = p->k_s + p->b_s * s - lag * kmb;
    double complex dp = p->m_s * s * s + ks + p->A_s * p->A_s * psi;
    double complex fm = src[SRC_FM], u = src[SRC_U], fb = src[SRC_FB];
    double complex xs = (lag * fm + fb + p->A_s * p->A_r * psi * xe - p->A_s * w * u) / dp;
    double complex p1 = psi * (p->A_s * xs - p->A_r * xe) + w * u;
    out[OUT_Q] = p->C2 * s * (p1 - u) / d;
    out[OUT_XS] = xs;
    out[OUT_F] = zr * xe - p->A_r * p1 + ks * xs - lag * fm - fb;
    /* the remaining states, for starting a time integration */
    out[OUT_P1] = p1;
    out[OUT_P2] = p1 - u - (p->I_i * s + p->R_i) * out[OUT_Q];
    out[OUT_FL] = lag * (fm + kmb * xs);
    out[OUT_FMX] = zr * xe - (p->K_r + p->B_r * s) * xe;
}

/* Outputs for the sources, with the fixture's yield and the sensor delay. */
static void lin_solve(const mount_params *p, const effect_set *eff, double bias, double complex s,
                      const double complex src[NSRC], double complex out[NOUT])
{
    double complex xe = src[SRC_XT];
    if (effects_is_on(eff, EFF_FIXTURE_COMPLIANCE)) {
        double kf = eff->v[EFF_FIXTURE_COMPLIANCE][0];
        double complex unit[NSRC] = {1, 0, 0, 0}, rest[NSRC] = {0, src[1], src[2], src[3]}, o1[NOUT], o0[NOUT];
        lin_direct(p, eff, bias, s, unit, 1.0, o1);
        lin_direct(p, eff, bias, s, rest, 0.0, o0);
        double complex ft = (o1[OUT_F] * src[SRC_XT] + o0[OUT_F]) / (1.0 + o1[OUT_F] / kf);
        xe = src[SRC_XT] - ft / kf;
    }
    lin_direct(p, eff, bias, s, src, xe, out);
    if (effects_is_on(eff, EFF_SENSOR_DELAY))
        out[OUT_F] *= cexp(-s * eff->v[EFF_SENSOR_DELAY][0]);
}

static void lin_map_at(const mount_params *p, const effect_set *eff, double bias, double complex s, lin_map *m)
{
    for (int j = 0; j < NSRC; j++) {
        double complex src[NSRC] = {0, 0, 0, 0}, out[NOUT];
        src[j] = 1.0;
        lin_solve(p, eff, bias, s, src, out);
        for (int i = 0; i < NOUT; i++)
            m->c[i][j] = out[i];
    }
}

int predict_needs_balance(const effect_set *eff)
{
    if (steady_needed(eff))
        return 1;
    for (int i = 0; i < EFF_COUNT; i++)
        if (effects_is_on(eff, (effect_id)i) && (effects_table[i].harmonics || !effects_table[i].closed_form))
            return 1;
    return 0;
}

/* ---- Fourier helpers on an M-point grid -------------------------------- */

typedef struct grid {
    int K, M, n;                   /* harmonics kept, samples per cycle, 2K+1 */
    double c[HB_MMAX], s[HB_MMAX]; /* cos, sin of 2*pi*m/M */
} grid;

static void grid_init(grid *g, int K)
{
    g->K = K;
    g->M = 4 * K + 4; /* df's harmonics up to 2K stay below Nyquist */
    g->n = 2 * K + 1;
    for (int m = 0; m < g->M; m++) {
        g->c[m] = cos(2 * M_PI * m / g->M);
        g->s[m] = sin(2 * M_PI * m / g->M);
    }
}

static void synth_samples(const grid *g, const double *z, double *y)
{
    for (int m = 0; m < g->M; m++) {
        double v = z[0];
        for (int k = 1, idx = m; k <= g->K; k++, idx = (idx + m) % g->M)
            v += z[2 * k - 1] * g->c[idx] + z[2 * k] * g->s[idx];
        y[m] = v;
    }
}

/* Coefficients of harmonics 0..K (layout above) of samples y. */
static void project(const grid *g, const double *y, double *z)
{
    double s0 = 0;
    for (int m = 0; m < g->M; m++)
        s0 += y[m];
    z[0] = s0 / g->M;
    for (int k = 1; k <= g->K; k++) {
        double a = 0, b = 0;
        for (int m = 0, idx = 0; m < g->M; m++, idx = (idx + k) % g->M) {
            a += y[m] * g->c[idx];
            b += y[m] * g->s[idx];
        }
        z[2 * k - 1] = 2 * a / g->M;
        z[2 * k] = 2 * b / g->M;
    }
}

static double complex coef_phasor(const double *z, int k) { return k == 0 ? z[0] : z[2 * k] + I * z[2 * k - 1]; }

static void phasor_coef(double complex y, int k, double *z)
{
    if (k == 0) {
        z[0] = creal(y);
    } else {
        z[2 * k - 1] = cimag(y);
        z[2 * k] = creal(y);
    }
}

/* ---- the magnetic force set by the imposed current --------------------- */

static double mag_force(const mount_params *p, const effect_set *eff, double bias, double di)
{
    double d = di;
    if (effects_is_on(eff, EFF_CORE_SATURATION)) {
        double is = eff->v[EFF_CORE_SATURATION][0];
        d = is * tanh(di / is);
    }
    if (effects_is_on(eff, EFF_SQUARE_LAW))
        return -eff->v[EFF_SQUARE_LAW][0] * (2 * bias * d + d * d);
    return -p->G_s * d;
}

/* ---- coulomb_friction: the square wave of the plunger's dry friction ---- */

/* The friction force -F_c*sign(v) on the plunger, harmonics 1..K (phasors,
 * N), for the velocity whose harmonics are v[1..K] (phasors, mm/s): from v's
 * zero crossings, each segment's integral in closed form. Returns 0, or -1
 * when v never crosses zero (the plunger stuck or creeping). */
static int friction_from_v(double fc, const double complex *v, int K, double complex *ff)
{
    enum { NS = 64 };
    double y[NS + 1];
    double complex u1 = cexp(I * 2 * M_PI / NS), u = 1;
    for (int m = 0; m <= NS; m++, u *= u1) {
        if ((m & 15) == 0)
            u = cexp(I * 2 * M_PI * m / NS);
        double complex z = u;
        double a = 0;
        for (int k = 1; k <= K; k++, z *= u)
            a += cimag(v[k] * z);
        y[m] = a;
    }
    double cross[NS];
    int nc = 0;
    for (int m = 0; m < NS; m++) {
        if ((y[m] > 0) == (y[m + 1] > 0))
            continue;
        double lo = 2 * M_PI * m / NS, hi = 2 * M_PI * (m + 1) / NS;
        double th = lo + (hi - lo) * y[m] / (y[m] - y[m + 1]);
        /* Newton on the crossing (to rounding: smooth in the parameters), kept in its bracket */
        for (int it = 0; it < 8; it++) {
            double complex e1 = cexp(I * th), z = e1;
            double g = 0, dg = 0;
            for (int k = 1; k <= K; k++, z *= e1) {
                double complex q = v[k] * z;
                g += cimag(q);
                dg += k * creal(q);
            }
            double nt = dg != 0 ? th - g / dg : NAN;
            if (!(nt > lo && nt < hi))
                nt = 0.5 * (lo + hi);
            if ((g > 0) == (y[m] > 0))
                lo = th;
            else
                hi = th;
            if (fabs(nt - th) < 1e-13)
                break;
            th = nt;
        }
        cross[nc++] = th;
    }
    if (nc != 2) /* extra crossings: the plunger rings or dwells at its turnarounds (stick-slip) */
        return -1;
    for (int k = 1; k <= K; k++)
        ff[k] = 0;
    /* segments between crossings, sign of v on each: the sign alternates
     * from one crossing to the next; harmonic k of sign(v) has the phasor
     * (1/(pi k)) sum g (e^{-jk a} - e^{-jk b}) (sin reference) */
    double g = y[0] > 0 ? 1.0 : -1.0; /* sign before the first crossing */
    for (int j = 0; j < nc; j++) {
        double sg = -g * (j % 2 ? -1.0 : 1.0); /* after crossing j */
        double complex ea = cexp(-I * cross[j]), za = ea;
        for (int k = 1; k <= K; k++, za *= ea)
            ff[k] += -fc * 2 * sg * za / (M_PI * k);
    }
    return 0;
}

/* ---- the balance ------------------------------------------------------- */

typedef struct hb {
    const mount_params *p;
    const effect_set *eff;
    int nv;                       /* nonlinear states in use */
    int var_src[PREDICT_HB_VARS]; /* source each state's nonlinearity feeds (SRC_U) */
    int var_out[PREDICT_HB_VARS]; /* output that is the state (OUT_Q) */
    double scale[PREDICT_HB_VARS];
    lin_map map[HB_KMAX + 1];
    double complex base[HB_KMAX + 1][NOUT]; /* outputs from the drive alone */
    grid g;
    /* workspace */
    double dsrc[PREDICT_HB_VARS][HB_N][HB_N];
    double jac[PREDICT_HB_VARS * HB_N * PREDICT_HB_VARS * HB_N];
} hb;

/* Nonlinear source samples and their derivatives for state v (the track's
 * q*|q|; the balance is written for several states, one is in use). */
static void nl_eval(const hb *h, int v, const double *y, double *f, double *df)
{
    (void)v;
    double rq = h->eff->v[EFF_TURBULENT_TRACK][0];
    for (int m = 0; m < h->g.M; m++) {
        f[m] = rq * y[m] * fabs(y[m]);
        df[m] = 2 * rq * fabs(y[m]);
    }
}

/* Source coefficients of every state's nonlinearity at z (scaled units); the
 * derivative matrices into h->dsrc when jac. */
static void hb_sources(hb *h, const double *z, double src[PREDICT_HB_VARS][HB_N], int jac)
{
    const grid *g = &h->g;
    int n = g->n, M = g->M;
    for (int v = 0; v < h->nv; v++) {
        double zz[HB_N], y[HB_MMAX], f[HB_MMAX], df[HB_MMAX];
        for (int j = 0; j < n; j++)
            zz[j] = z[v * n + j] * h->scale[v];
        synth_samples(g, zz, y);
        nl_eval(h, v, y, f, df);
        project(g, f, src[v]);
        if (!jac)
            continue;
        /* d src_i / d z_j = projection_i of df * basis_j: a product of two
         * Fourier series, so from df's harmonics up to 2K:
         * cos a cos b = (cos(a-b) + cos(a+b))/2 and so on. */
        double dz[4 * HB_KMAX + 2];
        double s0 = 0;
        for (int m = 0; m < M; m++)
            s0 += df[m];
        dz[0] = s0 / M;
        for (int k = 1; k <= 2 * g->K; k++) {
            double a = 0, b = 0;
            for (int m = 0, idx = 0; m < M; m++, idx = (idx + k) % M) {
                a += df[m] * g->c[idx];
                b += df[m] * g->s[idx];
            }
            dz[2 * k - 1] = 2 * a / M; /* a_k of df (valid for k < M/2) */
            dz[2 * k] = 2 * b / M;
        }
#define DA(k) ((k) == 0 ? 2 * dz[0] : dz[2 * (k)-1]) /* a_k, with a_0 = 2*mean */
#define DB(k) ((k) == 0 ? 0.0 : dz[2 * (k)])
        for (int i = 0; i < n; i++) {
            int ki = (i + 1) / 2, ci = (i == 0) ? 2 : ((i & 1) ? 0 : 1); /* 2: DC, 0: cos, 1: sin */
            for (int j = 0; j < n; j++) {
                int kj = (j + 1) / 2, cj = (j == 0) ? 2 : ((j & 1) ? 0 : 1);
                double val;
                /* df * basis_j expanded; take the coefficient of basis_i */
                if (cj == 2) { /* df * 1 */
                    val = ci == 2 ? dz[0] : (ci == 0 ? DA(ki) : DB(ki));
                } else {
                    int dm = ki > kj ? ki - kj : kj - ki, sp = ki + kj;
                    if (ci == 2) { /* mean of df * cos/sin(kj) */
                        val = cj == 0 ? DA(kj) / 2 : DB(kj) / 2;
                    } else if (cj == 0) { /* df * cos(kj th) */
                        /* coefficient on cos(ki): (a_{|ki-kj|} + a_{ki+kj})/2 ;
                         * on sin(ki): (b_{ki+kj} + sgn*b_{|ki-kj|})/2, sgn = +1 if ki>kj */
                        if (ci == 0)
                            val = (DA(dm) + DA(sp)) / 2;
                        else
                            val = (DB(sp) + (ki >= kj ? DB(dm) : -DB(dm))) / 2;
                    } else { /* df * sin(kj th) */
                        if (ci == 0)
                            val = (DB(sp) - (ki >= kj ? DB(dm) : -DB(dm))) / 2;
                        else
                            val = (DA(dm) - DA(sp)) / 2;
                    }
                }
                h->dsrc[v][i][j] = val * h->scale[v];
            }
        }
#undef DA
#undef DB
    }
}

/* phi = Phi(z) (scaled units) and, if jac, h->jac = I - dPhi/dz. */
static void hb_eval(hb *h, const double *z, double *phi, int jac)
{
    int nv = h->nv, n = h->g.n, K = h->g.K, nn = nv * n;
    double src[PREDICT_HB_VARS][HB_N];
    hb_sources(h, z, src, jac);
    for (int v = 0; v < nv; v++) {
        int o = h->var_out[v];
        for (int k = 0; k <= K; k++) {
            double complex y = h->base[k][o];
            for (int w = 0; w < nv; w++)
                y += h->map[k].c[o][h->var_src[w]] * coef_phasor(src[w], k);
            double zk[HB_N];
            phasor_coef(y / h->scale[v], k, zk);
            if (k == 0)
                phi[v * n] = zk[0];
            else {
                phi[v * n + 2 * k - 1] = zk[2 * k - 1];
                phi[v * n + 2 * k] = zk[2 * k];
            }
        }
    }
    if (!jac)
        return;
    double *J = h->jac;
    memset(J, 0, sizeof(double) * (size_t)nn * (size_t)nn);
    for (int i = 0; i < nn; i++)
        J[i * nn + i] = 1.0;
    for (int v = 0; v < nv; v++) {
        int o = h->var_out[v];
        for (int w = 0; w < nv; w++) {
            for (int k = 0; k <= K; k++) {
                double complex c = h->map[k].c[o][h->var_src[w]] / h->scale[v];
                double cr = creal(c), ci = cimag(c);
                for (int j = 0; j < n; j++) {
                    double *col = &J[(v * n) * nn + w * n + j];
                    if (k == 0) {
                        col[0] -= cr * h->dsrc[w][0][j];
                        continue;
                    }
                    /* phasor b + j a; c*(b + j a): b' = cr b - ci a, a' = cr a + ci b */
                    double a = h->dsrc[w][2 * k - 1][j], b = h->dsrc[w][2 * k][j];
                    col[(2 * k - 1) * nn] -= cr * a + ci * b;
                    col[(2 * k) * nn] -= cr * b - ci * a;
                }
            }
        }
    }
}

/* Solve a x = b in place (b becomes x), partial pivoting; -1 if singular. */
static int gauss_solve(double *a, double *b, int n)
{
    for (int c = 0; c < n; c++) {
        int piv = c;
        for (int r = c + 1; r < n; r++)
            if (fabs(a[r * n + c]) > fabs(a[piv * n + c]))
                piv = r;
        if (a[piv * n + c] == 0 || !isfinite(a[piv * n + c]))
            return -1;
        if (piv != c) {
            for (int k = 0; k < n; k++) {
                double t = a[c * n + k];
                a[c * n + k] = a[piv * n + k];
                a[piv * n + k] = t;
            }
            double t = b[c];
            b[c] = b[piv];
            b[piv] = t;
        }
        for (int r = c + 1; r < n; r++) {
            double f = a[r * n + c] / a[c * n + c];
            if (f == 0)
                continue;
            for (int k = c; k < n; k++)
                a[r * n + k] -= f * a[c * n + k];
            b[r] -= f * b[c];
        }
    }
    for (int r = n - 1; r >= 0; r--) {
        double sum = b[r];
        for (int k = r + 1; k < n; k++)
            sum -= a[r * n + k] * b[k];
        b[r] = sum / a[r * n + r];
    }
    return 0;
}

static double norm_inf(const double *x, int n)
{
    double m = 0;
    for (int i = 0; i < n; i++)
        m = fmax(m, fabs(x[i]));
    return m;
}

static double norm2(const double *x, int n)
{
    double m = 0;
    for (int i = 0; i < n; i++)
        m += x[i] * x[i];
    return sqrt(m);
}

/* Newton on R(z) = Phi(z) - z with backtracking on |R|_2 (the Newton step is
 * a descent direction for it, also across bottom_out's kinks); 0 once
 * |R|_inf < 1e-12 in units of the state's linear amplitude. */
static int hb_newton(hb *h, double *z)
{
    int n = h->nv * h->g.n;
    double phi[PREDICT_HB_VARS * HB_N], r[PREDICT_HB_VARS * HB_N], zt[PREDICT_HB_VARS * HB_N],
        pt[PREDICT_HB_VARS * HB_N], rt[PREDICT_HB_VARS * HB_N];
    for (int it = 0; it < 60; it++) {
        hb_eval(h, z, phi, 1);
        for (int i = 0; i < n; i++)
            r[i] = phi[i] - z[i]; /* the Newton step solves J dz = Phi - z */
        double rn = norm2(r, n);
        if (!isfinite(rn))
            return -1;
        if (norm_inf(r, n) < 1e-12)
            return 0;
        if (gauss_solve(h->jac, r, n) != 0)
            return -1;
        double step = 1.0, rtn = rn;
        for (int tries = 0; tries < 40; tries++, step *= 0.5) {
            for (int i = 0; i < n; i++)
                zt[i] = z[i] + step * r[i];
            hb_eval(h, zt, pt, 0);
            for (int i = 0; i < n; i++)
                rt[i] = pt[i] - zt[i];
            rtn = norm2(rt, n);
            if (isfinite(rtn) && rtn < (1 - 1e-4 * step) * rn)
                break;
        }
        if (!(rtn < rn))
            return norm_inf(r, n) * step < 1e-12 ? 0 : -1;
        memcpy(z, zt, sizeof(double) * (size_t)n);
    }
    return -1;
}

/* ---- bottom_out: the periodic steady state by integration -------------- */

/* The end stop's force is a train of sharp pulses whose harmonics fall off
 * slowly, where a truncated balance converges poorly and can lock onto
 * spurious solutions; so with bottom_out the model is integrated (RK4) from
 * its linear steady state until the transient has died (0.3 s: e^-13 of the
 * slowest mode, the track's, 45 1/s), and the last cycle is Fourier
 * analysed.  Exact integer cycles on the grid make that analysis exact. */

typedef struct td {
    const mount_params *p;
    const effect_set *eff;
    double w, bias, xamp; /* drive */
    double complex cur;   /* current phasor (i - i_bias), A */
    double rq, gap, kmb, tau_e, km, tau_m;
    double fm0; /* the magnetic force at the bias, removed (an offset) */
} td;

enum { TD_XS, TD_VS, TD_P1, TD_P2, TD_Q, TD_F, TD_FM, TD_NS };

static void td_deriv(const td *m, double t, const double *x, double *dx, double *ft)
{
    const mount_params *p = m->p;
    double sn = sin(m->w * t), cs = cos(m->w * t);
    double xe = m->xamp * sn, dxe = m->xamp * m->w * cs;
    double di = creal(m->cur) * sn + cimag(m->cur) * cs;
    double fmag = (di != 0 ? mag_force(p, m->eff, m->bias, di) - m->fm0 : 0) + m->kmb * x[TD_XS];
    double f = m->tau_e > 0 ? x[TD_F] : fmag;
    double pen = -m->gap - x[TD_XS], fb = pen > 0 ? STOP_K * pen : 0;
    double q = x[TD_Q];
    dx[TD_XS] = x[TD_VS];
    dx[TD_VS] = (f - p->A_s * x[TD_P1] - p->k_s * x[TD_XS] - p->b_s * x[TD_VS] + fb) / p->m_s;
    dx[TD_P1] = (-p->A_r * dxe + p->A_s * x[TD_VS] - q) / p->C1;
    dx[TD_P2] = q / p->C2;
    dx[TD_Q] = (x[TD_P1] - x[TD_P2] - p->R_i * q - m->rq * q * fabs(q)) / p->I_i;
    dx[TD_F] = m->tau_e > 0 ? (fmag - x[TD_F]) / m->tau_e : 0;
    dx[TD_FM] = m->tau_m > 0 ? m->km * dxe - x[TD_FM] / m->tau_m : 0;
    if (ft)
        *ft = p->K_r * xe + p->B_r * dxe - p->A_r * x[TD_P1] + p->k_s * x[TD_XS] + p->b_s * x[TD_VS] - f - fb +
              x[TD_FM];
}

static void td_rk4(const td *m, double t, double dt, double *x)
{
    double k1[TD_NS], k2[TD_NS], k3[TD_NS], k4[TD_NS], y[TD_NS];
    td_deriv(m, t, x, k1, NULL);
    for (int j = 0; j < TD_NS; j++)
        y[j] = x[j] + 0.5 * dt * k1[j];
    td_deriv(m, t + 0.5 * dt, y, k2, NULL);
    for (int j = 0; j < TD_NS; j++)
        y[j] = x[j] + 0.5 * dt * k2[j];
    td_deriv(m, t + 0.5 * dt, y, k3, NULL);
    for (int j = 0; j < TD_NS; j++)
        y[j] = x[j] + dt * k3[j];
    td_deriv(m, t + dt, y, k4, NULL);
    for (int j = 0; j < TD_NS; j++)
        x[j] += dt / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
}

static ml_status td_solve(const mount_params *p, const effect_set *eff, const predict_point *pt, double complex xt,
                          double complex cur, int quick, double complex F[PREDICT_NHARM + 1], ml_err *e)
{
    if (effects_is_on(eff, EFF_FIXTURE_COMPLIANCE))
        return ml_err_set(e, ML_EINVAL, "predict: bottom_out together with fixture_compliance is not modelled");
    td m = {p, eff, 2 * M_PI * pt->freq_hz, pt->bias_a, creal(xt), cur, 0, 0, 0, 0, 0, 0, 0};
    m.fm0 = mag_force(p, eff, pt->bias_a, 0);
    m.rq = effects_is_on(eff, EFF_TURBULENT_TRACK) ? eff->v[EFF_TURBULENT_TRACK][0] : 0;
    m.gap = eff->v[EFF_BOTTOM_OUT][0];
    m.kmb = effects_is_on(eff, EFF_MAGNETIC_STIFFNESS)
                ? eff->v[EFF_MAGNETIC_STIFFNESS][0] * pt->bias_a * pt->bias_a
                : 0;
    m.tau_e = effects_is_on(eff, EFF_EDDY_LAG) ? eff->v[EFF_EDDY_LAG][0] : 0;
    if (effects_is_on(eff, EFF_RUBBER_VISCOELASTIC)) {
        m.km = eff->v[EFF_RUBBER_VISCOELASTIC][0];
        m.tau_m = eff->v[EFF_RUBBER_VISCOELASTIC][1];
    }
    /* start: the linear steady state at t = 0 (imaginary parts: sin reference) */
    double complex s = I * m.w, fm1 = 0;
    {
        double fms = 0;
        for (int k = 0; k < 64; k++) { /* fundamental of the imposed magnetic force */
            double th = 2 * M_PI * k / 64, di = creal(cur) * sin(th) + cimag(cur) * cos(th);
            double f = mag_force(p, eff, pt->bias_a, di) - mag_force(p, eff, pt->bias_a, 0);
            fms += f * sin(th);
            fm1 += f * cos(th) * I;
        }
        fm1 = (fms + fm1) * 2.0 / 64;
    }
    double complex src[NSRC] = {xt, fm1, 0, 0}, o[NOUT];
    lin_direct(p, eff, pt->bias_a, s, src, xt, o);
    double x[TD_NS] = {cimag(o[OUT_XS]), cimag(s * o[OUT_XS]), cimag(o[OUT_P1]), cimag(o[OUT_P2]),
                       cimag(o[OUT_Q]),  cimag(o[OUT_FL]),     cimag(o[OUT_FMX])};
    double T = 1.0 / pt->freq_hz;
    int nper = (int)ceil(T / 5e-5); /* the stop's mode, 1960 rad/s: 64 steps a period */
    if (nper < 256)
        nper = 256;
    double dt = T / nper;
    /* always from the linear start, never from a previous solution: the
     * result must be a smooth function of the parameters for the fits'
     * finite differences, and a start from elsewhere leaves a transient that
     * depends on where it came from */
    int settle = (int)ceil((quick ? 0.1 : 0.3) / T);
    if (settle < (quick ? 1 : 3))
        settle = quick ? 1 : 3;
    double t = 0;
    for (int c = 0; c < settle; c++)
        for (int n = 0; n < nper; n++) {
            td_rk4(&m, t, dt, x);
            t = (c * nper + n + 1) * dt;
        }
    double complex acc[PREDICT_NHARM + 1] = {0};
    for (int n = 0; n < nper; n++) {
        double d[TD_NS], ft;
        td_deriv(&m, t, x, d, &ft);
        double th = 2 * M_PI * n / nper;
        for (int k = 1; k <= PREDICT_NHARM; k++)
            acc[k] += ft * (sin(k * th) + I * cos(k * th)); /* phasor b + j a */
        td_rk4(&m, t, dt, x);
        t = (settle * nper + n + 1) * dt;
    }
    for (int k = 1; k <= PREDICT_NHARM; k++) {
        F[k] = acc[k] * 2.0 / nper;
        if (!isfinite(creal(F[k])) || !isfinite(cimag(F[k])))
            return ml_err_set(e, ML_ENUMERIC, "predict: the time integration diverged (%s at %g Hz)",
                              mount_test_name(pt->test), pt->freq_hz);
        if (effects_is_on(eff, EFF_SENSOR_DELAY))
            F[k] *= cexp(-I * k * m.w * eff->v[EFF_SENSOR_DELAY][0]);
    }
    return ML_OK;
}

/* Fold the plunger's friction into h->base: the describing function's
 * closed form first (the velocity's fundamental V = V0 + Y*Ff1 with
 * Ff1 = -(4 F_c/pi) V/|V|: a quadratic in |V|; stuck, Ff1 = -V0/Y, when
 * |V0/Y| <= 4 F_c/pi), then the exact square wave of the velocity's zero
 * crossings, iterated with the velocity it drives. */
static int add_friction(hb *h, double fc, double w)
{
    int exact = 1;
    int K = h->g.K;
    double complex v0[HB_KMAX + 1], y[HB_KMAX + 1], ff[HB_KMAX + 1] = {0}, v[HB_KMAX + 1];
    for (int k = 1; k <= K; k++) {
        v0[k] = I * k * w * h->base[k][OUT_XS];
        y[k] = I * k * w * h->map[k].c[OUT_XS][SRC_FB];
    }
    double c = 4 * fc / M_PI;
    int stuck = cabs(v0[1]) <= c * cabs(y[1]);
    if (stuck) {
        /* held all the cycle only if the force that holds it never exceeds
         * F_c; between F_c and 4 F_c/pi it sticks and slips */
        exact = cabs(v0[1]) <= fc * cabs(y[1]);
        ff[1] = -v0[1] / y[1];
    } else {
        double r = -c * creal(y[1]) + sqrt(fmax(cabs(v0[1]) * cabs(v0[1]) - c * c * cimag(y[1]) * cimag(y[1]), 0));
        double complex u = v0[1] / (r + y[1] * c);
        u /= cabs(u);
        for (int k = 1; k <= K; k += 2)
            ff[k] = -fc * 4 / (M_PI * k) * cpow(u, k);
        double complex df[HB_KMAX + 1];
        memcpy(df, ff, sizeof df);
        int conv = 0;
        for (int it = 0; it < 20; it++) {
            for (int k = 1; k <= K; k++)
                v[k] = v0[k] + y[k] * ff[k];
            double complex fn[HB_KMAX + 1];
            if (friction_from_v(fc, v, K, fn) != 0)
                break;
            double d = 0;
            for (int k = 1; k <= K; k++) { /* relaxed: the crossings feed back on themselves */
                d = fmax(d, cabs(fn[k] - ff[k]));
                ff[k] = 0.6 * fn[k] + 0.4 * ff[k];
            }
            if (d < 1e-9 * fc) {
                conv = 1;
                break;
            }
        }
        if (!conv) { /* no steady two-crossing solution: the describing function's square wave */
            memcpy(ff, df, sizeof df);
            exact = 0;
        }
    }
    for (int k = 1; k <= K; k++)
        for (int o = 0; o < NOUT; o++)
            h->base[k][o] += h->map[k].c[o][SRC_FB] * ff[k];
    return exact;
}

static ml_status balance(const mount_params *p, const effect_set *eff, const predict_point *pt, predict_warm *warm,
                         double complex F[PREDICT_NHARM + 1], int *dwell, ml_err *e)
{
    hb *h = calloc(1, sizeof *h);
    if (!h)
        return ml_err_set(e, ML_ENOMEM, "predict: out of memory");
    h->p = p;
    h->eff = eff;
    /* the end stop's force is a train of sharp pulses: it needs many more
     * harmonics than the smooth q*|q| */
    grid_init(&h->g, PREDICT_HB_HARM);
    int K = h->g.K, n = h->g.n, M = h->g.M;
    double w = 2 * M_PI * pt->freq_hz;
    ml_status st = ML_OK;
    /* the drive: table displacement and coil current phasors at the fundamental */
    double complex xt = 0, cur = 0;
    switch (pt->test) {
    case TEST_STIFFNESS:
        xt = pt->amp;
        break;
    case TEST_ACTUATOR:
        cur = pt->amp;
        break;
    case TEST_TUNING:
        xt = pt->amp;
        cur = pt->h * pt->amp;
        break;
    default:
        st = ml_err_set(e, ML_EINVAL, "predict: test '%s' is not supported with nonlinear effects",
                        mount_test_name(pt->test));
        goto done;
    }
    double fm[HB_MMAX], fmz[HB_N];
    for (int m = 0; m < M; m++) {
        double di = cimag(cur * (h->g.c[m] + I * h->g.s[m]));
        fm[m] = mag_force(p, eff, pt->bias_a, di) - mag_force(p, eff, pt->bias_a, 0);
    }
    project(&h->g, fm, fmz);
    for (int k = 0; k <= K; k++) {
        lin_map_at(p, eff, pt->bias_a, I * w * k, &h->map[k]);
        double complex srcx = k == 1 ? xt : 0, srcf = coef_phasor(fmz, k);
        for (int o = 0; o < NOUT; o++)
            h->base[k][o] = h->map[k].c[o][SRC_XT] * srcx + h->map[k].c[o][SRC_FM] * srcf;
    }
    if (effects_is_on(eff, EFF_COULOMB_FRICTION)) {
        if (effects_is_on(eff, EFF_BOTTOM_OUT)) {
            st = ml_err_set(e, ML_EINVAL, "predict: bottom_out together with coulomb_friction is not modelled");
            goto done;
        }
        if (!add_friction(h, eff->v[EFF_COULOMB_FRICTION][0], w))
            *dwell = 1;
    }
    if (effects_is_on(eff, EFF_TURBULENT_TRACK)) {
        h->var_src[h->nv] = SRC_U;
        h->var_out[h->nv++] = OUT_Q;
    }
    if (effects_is_on(eff, EFF_BOTTOM_OUT)) {
        /* the linear travel's lowest point, with a margin for the harmonics */
        double lo = creal(h->base[0][OUT_XS]), amp = 0;
        for (int k = 1; k <= K; k++)
            amp += cabs(h->base[k][OUT_XS]);
        if (lo - 1.5 * amp - 0.02 * eff->v[EFF_BOTTOM_OUT][0] < -eff->v[EFF_BOTTOM_OUT][0]) {
            free(h);
            return td_solve(p, eff, pt, xt, cur, warm && warm->td_quick, F, e);
        }
    }
    double z[PREDICT_HB_VARS * HB_N];
    if (h->nv > 0) {
        for (int v = 0; v < h->nv; v++) {
            double sc = 0;
            for (int k = 0; k <= K; k++)
                sc = fmax(sc, cabs(h->base[k][h->var_out[v]]));
            h->scale[v] = sc > 0 ? sc : 1.0;
        }
        int warm_ok = warm && warm->valid && warm->on == eff->on && warm->K == K;
        for (int v = 0; v < h->nv; v++) {
            if (warm_ok) {
                for (int j = 0; j < n; j++)
                    z[v * n + j] = warm->z[v][j] / h->scale[v];
            } else { /* cold start: the linear solution */
                for (int k = 0; k <= K; k++)
                    phasor_coef(h->base[k][h->var_out[v]] / h->scale[v], k, &z[v * n]);
            }
        }
        int rc = hb_newton(h, z);
        if (rc != 0 && warm_ok) { /* a stale start can mislead: retry cold */
            warm->valid = 0;
            free(h);
            return balance(p, eff, pt, warm, F, dwell, e);
        }
        if (rc != 0) {
            st = ml_err_set(e, ML_ENUMERIC,
                            "predict: harmonic balance did not converge (%s at %g Hz, bias %g A, amplitude %g)",
                            mount_test_name(pt->test), pt->freq_hz, pt->bias_a, pt->amp);
            goto done;
        }
        if (warm) {
            warm->valid = 1;
            warm->on = eff->on;
            warm->K = K;
            for (int v = 0; v < h->nv; v++)
                for (int j = 0; j < n; j++)
                    warm->z[v][j] = z[v * n + j] * h->scale[v];
        }
    }
    double src[PREDICT_HB_VARS][HB_N];
    hb_sources(h, z, src, 0);
    for (int k = 1; k <= PREDICT_NHARM; k++) {
        double complex y = h->base[k][OUT_F];
        for (int v = 0; v < h->nv; v++)
            y += h->map[k].c[OUT_F][h->var_src[v]] * coef_phasor(src[v], k);
        F[k] = y;
    }
done:
    free(h);
    return st;
}

ml_status predict_point_response(const mount_params *p, const effect_set *eff, const predict_point *pt,
                                 predict_warm *warm, double complex h[PREDICT_NHARM], ml_err *e)
{
    if (!(pt->freq_hz > 0) || !isfinite(pt->freq_hz))
        return ml_err_set(e, ML_EINVAL, "predict: frequency %g Hz is not positive", pt->freq_hz);
    const mount_params *p0 = p;
    const effect_set *eff0 = eff;
    mount_params pd;
    effect_set ed;
    const unsigned clocked = (1u << EFF_STIFFNESS_DRIFT) | (1u << EFF_INTERFERENCE);
    if (eff->on & clocked) { /* the step's K_r; the line is not a response */
        pd = *p;
        ed = *eff;
        if (effects_is_on(eff, EFF_STIFFNESS_DRIFT))
            pd.K_r *= 1 + eff->v[EFF_STIFFNESS_DRIFT][0] * pt->t_s;
        ed.on &= ~clocked;
        p = &pd;
        eff = &ed;
    }
    if (!predict_needs_balance(eff)) {
        mount_drive d = {pt->bias_a, pt->amp, pt->h};
        h[0] = mount_response(p, eff, pt->test, I * 2 * M_PI * pt->freq_hz, &d);
        for (int k = 1; k < PREDICT_NHARM; k++)
            h[k] = 0;
        return isfinite(creal(h[0])) && isfinite(cimag(h[0]))
                   ? ML_OK
                   : ml_err_set(e, ML_ENUMERIC, "predict: no finite response at %g Hz", pt->freq_hz);
    }
    if (!(pt->amp > 0) || !isfinite(pt->amp))
        return ml_err_set(e, ML_EINVAL, "predict: drive amplitude %g must be positive with nonlinear effects",
                          pt->amp);
    if (steady_needed(eff)) /* the clocked ones were taken out above: the original set goes to the simulation */
        return steady_point_response(p0, eff0, pt, warm, h, e);
    double complex F[PREDICT_NHARM + 1];
    int dwell = 0;
    if (warm && warm->td_sticky && !warm->td_coarse && effects_is_on(eff, EFF_COULOMB_FRICTION)) {
        ml_status ts = steady_point_response(p0, eff0, pt, warm, h, e);
        if (ts != ML_ERANGE)
            return ts;
        /* too stiff here: the balance's own answer (below), this once */
    }
    ml_status st = balance(p, eff, pt, warm, F, &dwell, e);
    if (st != ML_OK)
        return st;
    if (dwell && !(warm && warm->td_coarse) && !(warm && warm->td_sticky) &&
        (pt->test == TEST_STIFFNESS || pt->test == TEST_ACTUATOR)) {
        /* the plunger sticks and slips, which the balance's square wave
         * cannot describe: the time-domain predictor, for this step from now
         * on (a fit's evaluations must not switch back and forth); too stiff
         * to integrate (friction far above a real guide's), the describing
         * function's square wave the balance gave */
        if (warm)
            warm->td_sticky = 1;
        ml_status ts = steady_point_response(p0, eff0, pt, warm, h, e);
        if (ts != ML_ERANGE)
            return ts;
    }
    for (int k = 0; k < PREDICT_NHARM; k++)
        h[k] = F[k + 1] / pt->amp;
    return ML_OK;
}

ml_status predict_response(const mount_params *p, const effect_set *eff, mount_test t, double freq_hz,
                           const mount_drive *d, double complex *out, ml_err *e)
{
    int closed = 1;
    for (int i = 0; i < EFF_ALL; i++) {
        const effect_desc *ed = effects_desc(eff, i);
        if (ed && effects_is_on(eff, (effect_id)i) && !ed->closed_form)
            closed = 0;
    }
    if (closed) {
        *out = mount_response(p, eff, t, I * 2 * M_PI * freq_hz, d);
        return ML_OK;
    }
    predict_point pt = {t, freq_hz, d->bias_a, d->amp, d->h, d->t_s};
    double complex h[PREDICT_NHARM];
    ml_status st = predict_point_response(p, eff, &pt, NULL, h, e);
    if (st == ML_OK)
        *out = h[0];
    return st;
}
