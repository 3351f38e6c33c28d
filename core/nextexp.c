/*
 * nextexp.c - the next experiment (nextexp.h): a grid of candidate steps,
 * each hypothesis's normalised predictions and Jacobian on it and on the
 * recorded steps, and a greedy choice by gain per second of rig time.
 *
 * Every figure is a quadratic form in "rows": a step's predicted phasors
 * over its five harmonics, real and imaginary parts, divided by their
 * standard errors.  A window w times the base window multiplies a
 * candidate's rows by sqrt(w) (the errors fall as 1/sqrt(samples)), so each
 * candidate is evaluated once and weighted.  With J the Jacobian columns of
 * the parameters a model may move and r a difference of rows, the
 * chi-square left after the move is r'r - (J'r)'(J'J)^{-1}(J'r): small
 * matrices (at most FIT_MAX_P) summed over steps.
 */
#include <complex.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/diagnose_priv.h"
#include "core/fit.h"
#include "core/nextexp.h"
#include "core/params.h"

#define NROW (2 * NH)
#define NF 18
#define NV 6 /* detection: values per effect on its range */
#define MAXP FIT_MAX_P
#define NX_MIN_STEPS \
    4 /* a goal reached sooner still gets this many steps: one step that tells on
                          the linearised models is fragile against their error */

static const double g_bias[] = {0.5, 1.0, 1.5};
static const double g_osc[] = {0.2, 0.4};
static const double g_amp[] = {0.05, 0.25, 0.5};
static const double g_win[] = {0, 1.0, 2.0}; /* 0: 6 cycles, at least the default dwell */
#define NWIN 3

const char *nextexp_goal_name(nx_goal g) { return g == NX_SEPARATE ? "separate" : g == NX_PIN ? "pin" : "detect"; }

/* ---- the grid and its noise ------------------------------------------- */

typedef struct cfg {
    mount_test test;
    double bias, osc, amp, f;
    double w0;        /* base window, s: 6 cycles, at least 0.4 s */
    predict_point pt; /* per unit input */
    double se[NH];    /* standard errors at the base window, per unit input */
} cfg;

typedef struct grid {
    int n;
    cfg *c;
    size_t ne;   /* recorded steps */
    double **se; /* unused placeholder for symmetry (recorded steps use dd's) */
} grid;

static double median(double *v, int n)
{
    if (n <= 0)
        return NAN;
    for (int a = 1; a < n; a++) /* insertion sort: n is small */
        for (int b = a; b > 0 && v[b] < v[b - 1]; b--) {
            double t = v[b];
            v[b] = v[b - 1];
            v[b - 1] = t;
        }
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* The session's noise: force, each test's input channel, sample interval,
 * and per test the ratio of the recorded standard errors to the white-noise
 * formula (1 where the test was not recorded). */
typedef struct noise {
    double sig_out, sig_in[2], dt, cal[2];
} noise;

static double se_formula(double sig_out, double sig_in, double n, double amp, double complex h)
{
    double so = sig_out * sqrt(2 / n), si = sig_in * sqrt(2 / n);
    return sqrt(so * so + creal(h * conj(h)) * si * si) / amp;
}

static ml_status measure_noise(const diag_data *dd, noise *nz, ml_err *e)
{
    size_t n = dd->n;
    double *v = malloc(sizeof(double) * (n + 1));
    if (!v)
        return ml_err_set(e, ML_ENOMEM, "design: out of memory");
    int k = 0;
    for (size_t i = 0; i < n; i++)
        if (dd->s[i].sig_out > 0)
            v[k++] = dd->s[i].sig_out;
    nz->sig_out = median(v, k);
    for (int t = 0; t < 2; t++) {
        mount_test want = t ? TEST_ACTUATOR : TEST_STIFFNESS;
        k = 0;
        for (size_t i = 0; i < n; i++)
            if (dd->s[i].test == want && dd->s[i].sig_in > 0)
                v[k++] = dd->s[i].sig_in;
        if (k == 0) /* not recorded: the other test's idle channel */
            for (size_t i = 0; i < n; i++)
                if (dd->s[i].test != want && dd->s[i].sig_other > 0)
                    v[k++] = dd->s[i].sig_other;
        nz->sig_in[t] = k ? median(v, k) : 0;
    }
    k = 0;
    for (size_t i = 0; i < n; i++)
        if (dd->s[i].dt > 0)
            v[k++] = dd->s[i].dt;
    nz->dt = median(v, k);
    for (int t = 0; t < 2; t++) {
        mount_test want = t ? TEST_ACTUATOR : TEST_STIFFNESS;
        k = 0;
        for (size_t i = 0; i < n; i++) {
            const dstep *s = &dd->s[i];
            if (s->test != want || !(s->nsamp > 2) || !(s->pt.amp > 0))
                continue;
            double f = se_formula(nz->sig_out, nz->sig_in[t], (double)s->nsamp, s->pt.amp, s->meas[0]);
            if (f > 0 && s->se[0] > 0)
                v[k++] = s->se[0] / f;
        }
        nz->cal[t] = k ? median(v, k) : 1;
    }
    free(v);
    if (!(nz->sig_out > 0) || !(nz->dt > 0))
        return ml_err_set(e, ML_EINVAL, "design: the session's steps give no noise level to plan with");
    return ML_OK;
}

static double base_window(const sweep_settings *st, double f)
{
    double w = 6 / f;
    return fmax(w, st->dwell_s);
}

static ml_status make_grid(diag_data *dd, const diag_report *r, const noise *nz, const sweep_settings *st, grid *g,
                           ml_err *e)
{
    sweep_interlock il = sweep_interlock_default();
    int cap = 2 * 3 * 3 * NF + 8;
    g->c = calloc((size_t)cap, sizeof(cfg));
    if (!g->c)
        return ml_err_set(e, ML_ENOMEM, "design: out of memory");
    g->n = 0;
    double f[NF];
    sweep_freq_spacing(4, 120, NF, 1, f, e);
    for (int q = 0; q < NF; q++) { /* 4 digits: the script writes them exactly */
        char b[32];
        snprintf(b, sizeof b, "%.4g", f[q]);
        f[q] = strtod(b, NULL);
    }
    predict_warm *w = calloc(1, sizeof *w);
    if (!w)
        return ml_err_set(e, ML_ENOMEM, "design: out of memory");
    for (int t = 0; t < 2; t++) {
        if (!(nz->sig_in[t] > 0))
            continue; /* no noise figure for this input channel */
        mount_test test = t ? TEST_ACTUATOR : TEST_STIFFNESS;
        for (int b = 0; b < 3; b++)
            for (int a = 0; a < (t ? 2 : 3); a++)
                for (int q = 0; q < NF; q++) {
                    double osc = t ? g_osc[a] : 0, amp = t ? 0 : g_amp[a];
                    ml_err ie = {0};
                    if (sweep_interlock_check(&il, g_bias[b], osc, amp, f[q], &ie) != ML_OK)
                        continue;
                    cfg *c = &g->c[g->n];
                    memset(c, 0, sizeof *c);
                    c->test = test;
                    c->bias = g_bias[b];
                    c->osc = osc;
                    c->amp = amp;
                    c->f = f[q];
                    c->w0 = base_window(st, f[q]);
                    double in = t ? osc : amp;
                    c->pt = (predict_point){test, f[q], g_bias[b], in, 0, 0.5 * (dd->t_first + dd->t_last)};
                    c->pt.win_dt = nz->dt;
                    c->pt.win_n = (int)lround(c->w0 / nz->dt);
                    double complex h[NH];
                    memset(w, 0, sizeof *w);
                    w->td_coarse = 1;
                    if (predict_point_response(&r->p_before, &r->eff_before, &c->pt, w, h, &ie) != ML_OK)
                        continue;
                    for (int k = 0; k < NH; k++)
                        c->se[k] = nz->cal[t] *
                                   se_formula(nz->sig_out, nz->sig_in[t], c->w0 / nz->dt, in, k == 0 ? h[0] : 0);
                    g->n++;
                }
    }
    free(w);
    g->ne = dd->n;
    if (g->n == 0)
        return ml_err_set(e, ML_EINVAL, "design: no candidate step passes the interlocks with a known noise");
    return ML_OK;
}

/* ---- a model's rows on the grid and on the recorded steps ------------------ */

typedef struct rows {
    double *c; /* g->n * NROW: candidates at their base window */
    double *e; /* ne * NROW: the recorded steps */
} rows;

typedef struct ws { /* warm starts, one per candidate and per recorded step */
    predict_warm *w;
    int coarse;
} ws;

static ml_status rows_alloc(const grid *g, rows *r)
{
    r->c = calloc((size_t)g->n * NROW, sizeof(double));
    r->e = calloc(g->ne * NROW + 1, sizeof(double));
    return r->c && r->e ? ML_OK : ML_ENOMEM;
}

static void rows_free(rows *r)
{
    free(r->c);
    free(r->e);
    r->c = r->e = NULL;
}

static ml_status model_rows(diag_data *dd, const grid *g, const mount_params *p, const effect_set *eff, ws *w,
                            rows *out, ml_err *e)
{
    double complex h[NH];
    for (int i = 0; i < g->n; i++) {
        const cfg *c = &g->c[i];
        w->w[i].td_coarse = w->coarse;
        w->w[i].td_quick = w->coarse;
        ml_status st = predict_point_response(p, eff, &c->pt, &w->w[i], h, e);
        if (st != ML_OK)
            return st;
        for (int k = 0; k < NH; k++) {
            out->c[(size_t)i * NROW + 2 * k] = creal(h[k]) / c->se[k];
            out->c[(size_t)i * NROW + 2 * k + 1] = cimag(h[k]) / c->se[k];
        }
    }
    for (size_t i = 0; i < g->ne; i++) {
        const dstep *s = &dd->s[i];
        predict_warm *pw = &w->w[(size_t)g->n + i];
        pw->td_coarse = w->coarse;
        pw->td_quick = w->coarse;
        ml_status st = predict_point_response(p, eff, &s->pt, pw, h, e);
        if (st != ML_OK)
            return st;
        for (int k = 0; k < NH; k++) {
            out->e[i * NROW + 2 * k] = creal(h[k]) / s->se[k];
            out->e[i * NROW + 2 * k + 1] = cimag(h[k]) / s->se[k];
        }
    }
    return ML_OK;
}

/* A parameter a model may move: an effect's (effect >= 0) or a nominal one. */
typedef struct slot {
    int effect, idx, log_scale;
    double lo, hi;
} slot;

static double slot_get(const slot *s, const mount_params *p, const effect_set *eff)
{
    return s->effect < 0 ? params_get(p, s->idx) : eff->v[s->effect][s->idx];
}

static void slot_set(const slot *s, mount_params *p, effect_set *eff, double x)
{
    if (s->effect < 0)
        params_set(p, s->idx, x);
    else
        eff->v[s->effect][s->idx] = x;
}

static int add_effect_slots(slot *sl, int n, const effect_set *eff, unsigned mask)
{
    for (int i = 0; i < EFF_ALL; i++) {
        const effect_desc *d = effects_desc(eff, i);
        if (!(mask >> i & 1u) || !d || i == EFF_INTERFERENCE)
            continue;
        for (int k = 0; k < d->nparams && n < MAXP; k++)
            sl[n++] = (slot){i, k, d->p[k].log_scale, d->p[k].lo, d->p[k].hi};
    }
    return n;
}

static int add_nominal_slots(slot *sl, int n, const int *idx, int m)
{
    for (int j = 0; j < m && n < MAXP; j++) {
        int dup = 0;
        for (int q = 0; q < n; q++)
            dup |= sl[q].effect < 0 && sl[q].idx == idx[j];
        if (!dup)
            sl[n++] = (slot){-1, idx[j], 1, params_table[idx[j]].lo, params_table[idx[j]].hi};
    }
    return n;
}

/* A hypothesis: its model, the parameters it moves, its rows and their
 * derivatives on the fitted scale (log10 for log parameters). */
typedef struct hyp {
    mount_params p;
    effect_set eff;
    int np;
    slot sl[MAXP];
    rows r, J[MAXP];
} hyp;

static void hyp_free(hyp *h)
{
    rows_free(&h->r);
    for (int k = 0; k < MAXP; k++)
        rows_free(&h->J[k]);
}

static ml_status hyp_eval(diag_data *dd, const grid *g, hyp *h, ws *w, ml_err *e)
{
    if (rows_alloc(g, &h->r) != ML_OK)
        return ml_err_set(e, ML_ENOMEM, "design: out of memory");
    ml_status st = model_rows(dd, g, &h->p, &h->eff, w, &h->r, e);
    if (st != ML_OK)
        return st;
    for (int k = 0; k < h->np; k++) {
        if (rows_alloc(g, &h->J[k]) != ML_OK)
            return ml_err_set(e, ML_ENOMEM, "design: out of memory");
        const slot *s = &h->sl[k];
        double x = slot_get(s, &h->p, &h->eff), x1, ds;
        if (s->log_scale) {
            ds = 1e-3;
            x1 = x * pow(10, ds);
            if (x1 > s->hi) {
                ds = -ds;
                x1 = x * pow(10, ds);
            }
        } else {
            ds = 1e-3 * fmax(fabs(x), 1e-3 * (s->hi - s->lo));
            x1 = x + ds;
            if (x1 > s->hi) {
                ds = -ds;
                x1 = x + ds;
            }
        }
        mount_params p = h->p;
        effect_set eff = h->eff;
        slot_set(s, &p, &eff, x1);
        st = model_rows(dd, g, &p, &eff, w, &h->J[k], e);
        if (st != ML_OK)
            return st;
        for (int i = 0; i < g->n * NROW; i++)
            h->J[k].c[i] = (h->J[k].c[i] - h->r.c[i]) / ds;
        for (size_t i = 0; i < g->ne * NROW; i++)
            h->J[k].e[i] = (h->J[k].e[i] - h->r.e[i]) / ds;
    }
    return ML_OK;
}

/* ---- small dense algebra ---------------------------------------------------- */

/* Solve (A + ridge) x = b by Cholesky, n <= MAXP; A symmetric, destroyed.
 * Returns b' x (the quadratic form b' A^{-1} b), 0 on a singular A. */
static double quad_inv(double *A, const double *b, int n, double *x)
{
    double L[MAXP * MAXP], y[MAXP];
    double tr = 0;
    for (int i = 0; i < n; i++)
        tr += A[i * n + i];
    double ridge = 1e-12 * (tr > 0 ? tr / n : 1);
    for (int i = 0; i < n; i++)
        for (int j = 0; j <= i; j++) {
            double s = A[i * n + j] + (i == j ? ridge : 0);
            for (int k = 0; k < j; k++)
                s -= L[i * n + k] * L[j * n + k];
            if (i == j) {
                if (!(s > 0))
                    return 0;
                L[i * n + i] = sqrt(s);
            } else {
                L[i * n + j] = s / L[j * n + j];
            }
        }
    for (int i = 0; i < n; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++)
            s -= L[i * n + k] * y[k];
        y[i] = s / L[i * n + i];
    }
    double q = 0;
    for (int i = 0; i < n; i++)
        q += y[i] * y[i];
    if (x) {
        for (int i = n - 1; i >= 0; i--) {
            double s = y[i];
            for (int k = i + 1; k < n; k++)
                s -= L[k * n + i] * x[k];
            x[i] = s / L[i * n + i];
        }
    }
    return q;
}

/* Diagonal of A^{-1} (n <= MAXP), by n solves; A is not destroyed. */
static void inv_diag(const double *A, int n, double *d)
{
    for (int j = 0; j < n; j++) {
        double M[MAXP * MAXP], u[MAXP] = {0}, x[MAXP];
        memcpy(M, A, sizeof(double) * (size_t)(n * n));
        u[j] = 1;
        if (quad_inv(M, u, n, x) > 0)
            d[j] = x[j];
        else
            d[j] = INFINITY;
    }
}

/* Sufficient statistics of one "direction": residual rows r (truth minus
 * the fitted rival) against the rival's columns J. */
typedef struct stats {
    int np;
    double A[MAXP * MAXP], b[MAXP], rr;
} stats;

static void stats_add_row(stats *s, const double *r, const double *const *J, double wgt)
{
    for (int k = 0; k < NROW; k++) {
        double rk = r ? r[k] : 0;
        s->rr += wgt * rk * rk;
        for (int i = 0; i < s->np; i++) {
            double ji = J[i][k];
            s->b[i] += wgt * ji * rk;
            for (int j = 0; j <= i; j++)
                s->A[i * s->np + j] += wgt * ji * J[j][k];
        }
    }
}

static void stats_sym(stats *s)
{
    for (int i = 0; i < s->np; i++)
        for (int j = 0; j < i; j++)
            s->A[j * s->np + i] = s->A[i * s->np + j];
}

/* chi-square left: rr - b' A^{-1} b */
static double stats_left(const stats *s)
{
    double A[MAXP * MAXP];
    memcpy(A, s->A, sizeof A);
    return fmax(s->rr - quad_inv(A, s->b, s->np, NULL), 0);
}

/* Per-candidate statistics, so a greedy step adds them with its weight. */
typedef struct cstats {
    double A[MAXP * MAXP], b[MAXP], rr;
} cstats;

static void cand_stats(const double *r, const double *const *J, int np, cstats *o)
{
    stats s;
    memset(&s, 0, sizeof s);
    s.np = np;
    stats_add_row(&s, r, J, 1);
    stats_sym(&s);
    memcpy(o->A, s.A, sizeof o->A);
    memcpy(o->b, s.b, sizeof o->b);
    o->rr = s.rr;
}

static void stats_plus(const stats *s, const cstats *c, double w, stats *out)
{
    *out = *s;
    int n = s->np;
    for (int i = 0; i < n * n; i++)
        out->A[i] += w * c->A[i];
    for (int i = 0; i < n; i++)
        out->b[i] += w * c->b[i];
    out->rr += w * c->rr;
}

/* ---- the greedy choice ----------------------------------------------------- */

/* The figure of merit of a goal for the chosen set, to maximise. */
typedef struct objective objective;
typedef double (*merit_fn)(const objective *o, int cand,
                           double w); /* with cand added at weight w; cand -1: none */
typedef void (*accept_fn)(objective *o, int cand, double w);

struct objective {
    merit_fn merit;
    accept_fn accept;
    void *ctx;
};

static double cost_s(const sweep_settings *st, const cfg *c, int iw)
{
    double win = iw == 0 ? c->w0 : fmax(g_win[iw], c->w0);
    return st->settle_s + win;
}

static double weight(const cfg *c, int iw) { return (iw == 0 ? c->w0 : fmax(g_win[iw], c->w0)) / c->w0; }

static void greedy(const grid *g, const sweep_settings *st, double budget, objective *ob, nx_plan *out,
                   double stop_at)
{
    char *used = calloc((size_t)g->n, 1);
    if (!used)
        return;
    double spent = 0, cur = ob->merit(ob, -1, 0);
    while (out->nsteps < NX_MAX_STEPS) {
        int bi = -1, bw = 0;
        double best = 0, bm = cur;
        for (int i = 0; i < g->n; i++) {
            if (used[i])
                continue;
            for (int iw = 0; iw < NWIN; iw++) {
                if (iw > 0 && g_win[iw] <= g->c[i].w0)
                    continue;
                double c = cost_s(st, &g->c[i], iw);
                if (spent + c > budget)
                    continue;
                double m = ob->merit(ob, i, weight(&g->c[i], iw));
                double gain = (m - cur) / c;
                if (gain > best * (1 + 1e-9)) {
                    best = gain;
                    bi = i;
                    bw = iw;
                    bm = m;
                }
            }
        }
        if (bi < 0 || !(best > 1e-12))
            break;
        used[bi] = 1;
        const cfg *c = &g->c[bi];
        double wd = weight(c, bw);
        ob->accept(ob, bi, wd);
        nx_step *s = &out->step[out->nsteps++];
        *s = (nx_step){c->test, c->bias, c->osc, c->amp, c->f, c->w0 * wd, bw == 0, cost_s(st, c, bw), bm - cur};
        spent += s->seconds;
        cur = bm;
        if (cur >= stop_at && out->nsteps >= NX_MIN_STEPS)
            break;
    }
    free(used);
}

/* ---- NX_SEPARATE ------------------------------------------------------------ */

#define SEP_CAP (4 * DIAG_DBIC)     /* a direction counts fully up to this chi-square */
#define SEP_ENOUGH (12 * DIAG_DBIC) /* both directions past this: stop spending */

typedef struct sep_ctx {
    int np[2];
    stats s[2];   /* direction 0: a true, b refitted; 1: b true, a refitted */
    cstats *c[2]; /* per candidate */
} sep_ctx;

static double sep_figure(double l0, double l1) { return fmin(l0, SEP_CAP) + fmin(l1, SEP_CAP) + 0.05 * (l0 + l1); }

static double sep_merit(const objective *o, int cand, double w)
{
    const sep_ctx *x = o->ctx;
    double l[2];
    for (int d = 0; d < 2; d++) {
        stats t;
        if (cand < 0)
            t = x->s[d];
        else
            stats_plus(&x->s[d], &x->c[d][cand], w, &t);
        l[d] = stats_left(&t);
    }
    double f = sep_figure(l[0], l[1]);
    return fmin(l[0], l[1]) >= SEP_ENOUGH ? f + 1e6 : f; /* 1e6: past "enough" */
}

static void sep_accept(objective *o, int cand, double w)
{
    sep_ctx *x = o->ctx;
    for (int d = 0; d < 2; d++) {
        stats t;
        stats_plus(&x->s[d], &x->c[d][cand], w, &t);
        x->s[d] = t;
    }
}

static ml_status hyp_from_alt(const diag_alt *a, unsigned tests, hyp *h)
{
    memset(h, 0, sizeof *h);
    h->p = a->p;
    h->eff = a->eff;
    h->np = add_effect_slots(h->sl, 0, &a->eff, a->mask);
    int idx[PARAM_COUNT], m = diag_gain_params(tests, &a->eff, idx);
    h->np = add_nominal_slots(h->sl, h->np, idx, m);
    if (a->refit) {
        m = diag_refit_params(tests, &a->eff, idx);
        h->np = add_nominal_slots(h->sl, h->np, idx, m);
    }
    return ML_OK;
}

static ml_status design_separate(diag_data *dd, const diag_report *r, const grid *g, const sweep_settings *st,
                                 double budget, ws *w, nx_plan *out, ml_err *e)
{
    unsigned tests = dd->tests | EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR;
    hyp *h = calloc(2, sizeof *h);
    sep_ctx x;
    memset(&x, 0, sizeof x);
    ml_status rc = ML_ENOMEM;
    if (!h)
        return ml_err_set(e, ML_ENOMEM, "design: out of memory");
    out->a = 0;
    out->b = 1;
    for (int k = 0; k < 2; k++) {
        hyp_from_alt(&r->alt[k], tests, &h[k]);
        for (int i = 0; i < g->n + (int)g->ne; i++)
            memset(&w->w[i], 0, sizeof w->w[i]);
        if ((rc = hyp_eval(dd, g, &h[k], w, e)) != ML_OK)
            goto done;
    }
    rc = ML_ENOMEM;
    double *res = malloc(sizeof(double) * NROW);
    for (int d = 0; d < 2 && res; d++) {
        const hyp *T = &h[d], *R = &h[1 - d];
        x.s[d].np = R->np;
        x.c[d] = calloc((size_t)g->n, sizeof(cstats));
        if (!x.c[d])
            break;
        const double *J[MAXP];
        for (size_t i = 0; i < g->ne; i++) {
            for (int k = 0; k < NROW; k++)
                res[k] = T->r.e[i * NROW + k] - R->r.e[i * NROW + k];
            for (int k = 0; k < R->np; k++)
                J[k] = &R->J[k].e[i * NROW];
            stats_add_row(&x.s[d], res, J, 1);
        }
        stats_sym(&x.s[d]);
        for (int i = 0; i < g->n; i++) {
            for (int k = 0; k < NROW; k++)
                res[k] = T->r.c[(size_t)i * NROW + k] - R->r.c[(size_t)i * NROW + k];
            for (int k = 0; k < R->np; k++)
                J[k] = &R->J[k].c[(size_t)i * NROW];
            cand_stats(res, J, R->np, &x.c[d][i]);
        }
    }
    free(res);
    if (!x.c[0] || !x.c[1]) {
        ml_err_set(e, ML_ENOMEM, "design: out of memory");
        goto done;
    }
    out->dchi2_now_ab = stats_left(&x.s[0]);
    out->dchi2_now_ba = stats_left(&x.s[1]);
    objective ob = {sep_merit, sep_accept, &x};
    greedy(g, st, budget, &ob, out, 1e6);
    out->dchi2_after_ab = stats_left(&x.s[0]);
    out->dchi2_after_ba = stats_left(&x.s[1]);
    rc = ML_OK;
done:
    free(x.c[0]);
    free(x.c[1]);
    if (h) {
        hyp_free(&h[0]);
        hyp_free(&h[1]);
    }
    free(h);
    return rc;
}

/* ---- NX_PIN ------------------------------------------------------------------ */

typedef struct pin_ctx {
    stats s;
    cstats *c;
    int ntgt, tgt[NX_MAX_PIN]; /* slots whose intervals count */
    double scale[NX_MAX_PIN];  /* their variance's unit: 1 (log10) or x^2 */
} pin_ctx;

static double pin_merit(const objective *o, int cand, double w)
{
    const pin_ctx *x = o->ctx;
    stats t;
    if (cand < 0)
        t = x->s;
    else
        stats_plus(&x->s, &x->c[cand], w, &t);
    double d[MAXP], v = 0;
    inv_diag(t.A, t.np, d);
    for (int j = 0; j < x->ntgt; j++)
        v += d[x->tgt[j]] / x->scale[j];
    return -v;
}

static void pin_accept(objective *o, int cand, double w)
{
    pin_ctx *x = o->ctx;
    stats t;
    stats_plus(&x->s, &x->c[cand], w, &t);
    x->s = t;
}

static void pin_interval(const slot *s, double v, double var, double *lo, double *hi)
{
    double sd = sqrt(var), t = 1.96;
    if (s->log_scale) {
        *lo = fmax(v * pow(10, -t * sd), s->lo);
        *hi = fmin(v * pow(10, t * sd), s->hi);
    } else {
        *lo = fmax(v - t * sd, s->lo);
        *hi = fmin(v + t * sd, s->hi);
    }
}

static ml_status design_pin(diag_data *dd, const diag_report *r, const grid *g, const sweep_settings *st,
                            double budget, ws *w, nx_plan *out, ml_err *e)
{
    unsigned tests = dd->tests | EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR;
    hyp *h = calloc(1, sizeof *h);
    pin_ctx *x = calloc(1, sizeof *x);
    ml_status rc = ML_ENOMEM;
    if (!h || !x) {
        ml_err_set(e, ML_ENOMEM, "design: out of memory");
        goto done;
    }
    h->p = r->p_after;
    h->eff = r->eff_after;
    unsigned mask = 0;
    for (int i = 0; i < r->neffects; i++)
        if (r->effects[i].id != EFF_INTERFERENCE)
            mask |= 1u << r->effects[i].id;
    h->np = add_effect_slots(h->sl, 0, &h->eff, mask);
    int idx[PARAM_COUNT], m;
    if (r->verdict == DIAG_REFIT)
        h->np = add_nominal_slots(h->sl, h->np, r->refit_idx, r->nrefit);
    m = diag_gain_params(tests, &h->eff, idx);
    int ntarget = h->np;
    h->np = add_nominal_slots(h->sl, h->np, idx, m);
    if (ntarget == 0) {
        rc = ml_err_set(e, ML_EINVAL, "design: the verdict names no parameter to pin down");
        goto done;
    }
    if ((rc = hyp_eval(dd, g, h, w, e)) != ML_OK)
        goto done;
    x->s.np = h->np;
    const double *J[MAXP];
    for (size_t i = 0; i < g->ne; i++) {
        for (int k = 0; k < h->np; k++)
            J[k] = &h->J[k].e[i * NROW];
        stats_add_row(&x->s, NULL, J, 1);
    }
    stats_sym(&x->s);
    x->c = calloc((size_t)g->n, sizeof(cstats));
    if (!x->c) {
        rc = ml_err_set(e, ML_ENOMEM, "design: out of memory");
        goto done;
    }
    for (int i = 0; i < g->n; i++) {
        for (int k = 0; k < h->np; k++)
            J[k] = &h->J[k].c[(size_t)i * NROW];
        cand_stats(NULL, J, h->np, &x->c[i]);
    }
    x->ntgt = ntarget < NX_MAX_PIN ? ntarget : NX_MAX_PIN;
    double d0[MAXP];
    inv_diag(x->s.A, x->s.np, d0);
    for (int j = 0; j < x->ntgt; j++) {
        x->tgt[j] = j;
        double v = slot_get(&h->sl[j], &h->p, &h->eff);
        x->scale[j] = h->sl[j].log_scale ? 1 : fmax(v * v, 1e-30);
        nx_pin *pn = &out->pin[out->npin++];
        const slot *s = &h->sl[j];
        pn->effect = s->effect;
        pn->idx = s->idx;
        snprintf(pn->name, sizeof pn->name, "%s",
                 s->effect < 0 ? params_table[s->idx].name : effects_desc(&h->eff, s->effect)->p[s->idx].name);
        pn->v = v;
        pn->lo_now = pn->hi_now = NAN;
        for (int i = 0; i < r->neffects; i++)
            if ((int)r->effects[i].id == s->effect) {
                pn->lo_now = r->effects[i].ci_lo[s->idx];
                pn->hi_now = r->effects[i].ci_hi[s->idx];
            }
        for (int i = 0; s->effect < 0 && i < r->nrefit; i++)
            if (r->refit_idx[i] == s->idx) {
                pn->lo_now = r->refit_lo[i];
                pn->hi_now = r->refit_hi[i];
            }
        pin_interval(s, v, d0[j], &pn->lo_pred, &pn->hi_pred);
    }
    objective ob = {pin_merit, pin_accept, x};
    greedy(g, st, budget, &ob, out, INFINITY);
    double d1[MAXP];
    inv_diag(x->s.A, x->s.np, d1);
    for (int j = 0; j < out->npin; j++)
        pin_interval(&h->sl[j], out->pin[j].v, d1[j], &out->pin[j].lo_after, &out->pin[j].hi_after);
    rc = ML_OK;
done:
    if (x)
        free(x->c);
    free(x);
    if (h)
        hyp_free(h);
    free(h);
    return rc;
}

/* ---- NX_DETECT --------------------------------------------------------------- */

typedef struct det_eff {
    effect_id id;
    double s_off, s_on; /* ends of its range on the fitted scale: off (does nothing) and on */
    int log_scale;
    double thr;    /* chi-square the search needs: DIAG_DBIC + k ln m */
    stats s[NV];   /* per value on the grid: the signal against the gains */
    cstats *c[NV]; /* per candidate */
} det_eff;

typedef struct det_ctx {
    int n;
    det_eff *d;
} det_ctx;

/* Position of the limit on [0, 1] of the range (fitted scale) from the off
 * end, from the left chi-squares l[] at the grid values; beyond 1 (by how far
 * the strongest value falls short) when not shown. */
static double det_pos(const det_eff *d, const double *l, double *lim_s)
{
    double prev = 0, pu = 0;
    for (int v = 0; v < NV; v++) {
        double u = (double)(v + 1) / NV;
        if (l[v] >= d->thr) {
            double uu;
            if (v == 0 || !(prev > 0)) { /* below the first value: the signal about as its square */
                uu = u * sqrt(d->thr / l[v]);
            } else {
                double a = log(prev), b = log(l[v]), t = log(d->thr);
                uu = pu + (b > a ? (t - a) / (b - a) : 1) * (u - pu);
            }
            if (lim_s)
                *lim_s = d->s_off + uu * (d->s_on - d->s_off);
            return uu;
        }
        prev = l[v];
        pu = u;
    }
    if (lim_s)
        *lim_s = NAN;
    return 1 + fmin(1, 1 - l[NV - 1] / d->thr);
}

static double det_figure(const det_eff *d, const stats *s, const cstats *const *c, int cand, double w,
                         double *lim_s)
{
    double l[NV];
    for (int v = 0; v < NV; v++) {
        stats t;
        if (cand < 0)
            t = s[v];
        else
            stats_plus(&s[v], &c[v][cand], w, &t);
        l[v] = stats_left(&t);
    }
    return det_pos(d, l, lim_s);
}

static double det_merit(const objective *o, int cand, double w)
{
    const det_ctx *x = o->ctx;
    double f = 0;
    for (int i = 0; i < x->n; i++)
        f -= det_figure(&x->d[i], x->d[i].s, (const cstats *const *)x->d[i].c, cand, w, NULL);
    return f;
}

static void det_accept(objective *o, int cand, double w)
{
    det_ctx *x = o->ctx;
    for (int i = 0; i < x->n; i++)
        for (int v = 0; v < NV; v++) {
            stats t;
            stats_plus(&x->d[i].s[v], &x->d[i].c[v][cand], w, &t);
            x->d[i].s[v] = t;
        }
}

static double det_value(const det_eff *d, double s) { return d->log_scale ? pow(10, s) : s; }

static ml_status design_detect(diag_data *dd, const diag_report *r, const grid *g, const sweep_settings *st,
                               double budget, int for_id, ws *w, nx_plan *out, ml_err *e)
{
    unsigned tests = dd->tests | EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR;
    hyp *h0 = calloc(1, sizeof *h0);
    det_ctx x = {0, calloc(EFF_ALL, sizeof(det_eff))};
    rows sv = {0};
    ml_status rc = ML_ENOMEM;
    if (!h0 || !x.d || rows_alloc(g, &sv) != ML_OK) {
        ml_err_set(e, ML_ENOMEM, "design: out of memory");
        goto done;
    }
    h0->p = r->p_before;
    h0->eff = r->eff_after; /* the model in force, with a line the diagnosis took out */
    int idx[PARAM_COUNT], m = diag_gain_params(tests, &h0->eff, idx);
    h0->np = add_nominal_slots(h0->sl, 0, idx, m);
    w->coarse = 1;
    if ((rc = hyp_eval(dd, g, h0, w, e)) != ML_OK)
        goto done;
    double lnm = log((double)(g->ne + (size_t)out->nsteps + 8) * NROW);
    double *res = malloc(sizeof(double) * NROW);
    if (!res)
        goto done;
    for (int id = 0; id < EFF_ALL; id++) {
        const effect_desc *ed = effects_desc(&h0->eff, id);
        if (!ed || id == EFF_INTERFERENCE || effects_is_on(&h0->eff, (effect_id)id) ||
            (for_id >= 0 && id != for_id) || (for_id < 0 && id >= EFF_COUNT))
            continue;
        if (!(ed->shows & (EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR)))
            continue;
        det_eff *d = &x.d[x.n];
        memset(d, 0, sizeof *d);
        d->id = (effect_id)id;
        const effect_param_desc *pd = &ed->p[0];
        d->log_scale = pd->log_scale;
        double lo = pd->lo, hi = pd->hi;
        if (!pd->log_scale && lo < 0)
            lo = 0;
        double slo = pd->log_scale ? log10(lo) : lo, shi = pd->log_scale ? log10(hi) : hi;
        d->thr = DIAG_DBIC + ed->nparams * lnm;
        /* which end does nothing: the smaller signal over every fourth candidate */
        double sig[2];
        for (int end = 0; end < 2; end++) {
            effect_set eff = h0->eff;
            effects_enable(&eff, (effect_id)id);
            eff.v[id][0] = end ? hi : lo;
            ml_err pe = {0};
            double complex hh[NH];
            sig[end] = 0;
            for (int i = 0; i < g->n; i += 4) {
                if (predict_point_response(&h0->p, &eff, &g->c[i].pt, &w->w[i], hh, &pe) != ML_OK) {
                    sig[end] = INFINITY;
                    break;
                }
                for (int k = 0; k < NH; k++) {
                    double dr = creal(hh[k]) / g->c[i].se[k] - h0->r.c[(size_t)i * NROW + 2 * k];
                    double di = cimag(hh[k]) / g->c[i].se[k] - h0->r.c[(size_t)i * NROW + 2 * k + 1];
                    sig[end] += dr * dr + di * di;
                }
            }
        }
        d->s_off = sig[0] <= sig[1] ? slo : shi;
        d->s_on = sig[0] <= sig[1] ? shi : slo;
        int okv = 1;
        for (int v = 0; v < NV && okv; v++) {
            double s = d->s_off + (double)(v + 1) / NV * (d->s_on - d->s_off);
            effect_set eff = h0->eff;
            effects_enable(&eff, (effect_id)id);
            eff.v[id][0] = det_value(d, s);
            ml_err pe = {0};
            if (model_rows(dd, g, &h0->p, &eff, w, &sv, &pe) != ML_OK) {
                okv = 0;
                break;
            }
            d->s[v].np = h0->np;
            const double *J[MAXP];
            for (size_t i = 0; i < g->ne; i++) {
                for (int k = 0; k < NROW; k++)
                    res[k] = sv.e[i * NROW + k] - h0->r.e[i * NROW + k];
                for (int k = 0; k < h0->np; k++)
                    J[k] = &h0->J[k].e[i * NROW];
                stats_add_row(&d->s[v], res, J, 1);
            }
            stats_sym(&d->s[v]);
            d->c[v] = calloc((size_t)g->n, sizeof(cstats));
            if (!d->c[v]) {
                okv = 0;
                break;
            }
            for (int i = 0; i < g->n; i++) {
                for (int k = 0; k < NROW; k++)
                    res[k] = sv.c[(size_t)i * NROW + k] - h0->r.c[(size_t)i * NROW + k];
                for (int k = 0; k < h0->np; k++)
                    J[k] = &h0->J[k].c[(size_t)i * NROW];
                cand_stats(res, J, h0->np, &d->c[v][i]);
            }
        }
        if (!okv) {
            for (int v = 0; v < NV; v++)
                free(d->c[v]);
            continue;
        }
        x.n++;
    }
    free(res);
    if (x.n == 0) {
        rc = ml_err_set(e, ML_EINVAL, "design: no effect to look for that these tests could show");
        goto done;
    }
    for (int i = 0; i < x.n; i++) {
        double s;
        nx_limit *L = &out->lim[out->nlim++];
        L->id = x.d[i].id;
        L->below = x.d[i].s_off > x.d[i].s_on;
        double u = det_figure(&x.d[i], x.d[i].s, (const cstats *const *)x.d[i].c, -1, 0, &s);
        L->shown_before = u <= 1;
        L->before = L->shown_before ? det_value(&x.d[i], s) : NAN;
    }
    objective ob = {det_merit, det_accept, &x};
    greedy(g, st, budget, &ob, out, INFINITY);
    for (int i = 0; i < x.n; i++) {
        double s;
        nx_limit *L = &out->lim[i];
        double u = det_figure(&x.d[i], x.d[i].s, (const cstats *const *)x.d[i].c, -1, 0, &s);
        L->shown_after = u <= 1;
        L->after = L->shown_after ? det_value(&x.d[i], s) : NAN;
    }
    rc = ML_OK;
done:
    if (x.d)
        for (int i = 0; i < x.n; i++)
            for (int v = 0; v < NV; v++)
                free(x.d[i].c[v]);
    free(x.d);
    rows_free(&sv);
    if (h0)
        hyp_free(h0);
    free(h0);
    return rc;
}

static void plan_summary(nx_plan *p, const diag_report *r);

/* ---- the whole ------------------------------------------------------------- */

ml_status nextexp_goal(const diag_report *r, nx_goal *goal, ml_err *e)
{
    if (r->nalt >= 2)
        *goal = NX_SEPARATE;
    else if (r->verdict == DIAG_EFFECT || r->verdict == DIAG_REFIT)
        *goal = NX_PIN;
    else if (r->verdict == DIAG_NONE)
        *goal = NX_DETECT;
    else
        return ml_err_set(e, ML_EINVAL,
                          "design: the verdict is unexplained and no two hypotheses are close: there is nothing "
                          "yet to test (write the mechanism the residual points at as an effect file and "
                          "diagnose with --effect FILE)");
    return ML_OK;
}

/* Steps that share a sweep: test, set-points and window (a base window is
 * one setting whatever its length). */
static int group_cmp(const nx_step *x, const nx_step *y)
{
    double k[2][4] = {{x->test, x->bias_a, x->osc_a + x->amp_mm, x->base ? -1 : x->window_s},
                      {y->test, y->bias_a, y->osc_a + y->amp_mm, y->base ? -1 : y->window_s}};
    for (int i = 0; i < 4; i++)
        if (k[0][i] != k[1][i])
            return k[0][i] < k[1][i] ? -1 : 1;
    return 0;
}

static int step_cmp(const void *a, const void *b)
{
    const nx_step *x = a, *y = b;
    int g = group_cmp(x, y);
    return g ? g : (x->freq_hz > y->freq_hz) - (x->freq_hz < y->freq_hz);
}

ml_status nextexp_design(diag_data *dd, const diag_report *r, const nx_opts *o, nx_plan *out, ml_err *e)
{
    memset(out, 0, sizeof *out);
    sweep_interlock il = sweep_interlock_default();
    sweep_settings st = o && o->start ? *o->start : sweep_settings_default(&il);
    double budget = o && o->budget_s > 0 ? o->budget_s : NX_BUDGET_S;
    int for_id = o ? o->for_id : -1;
    out->budget_s = budget;
    out->dwell_s = st.dwell_s;
    out->a = out->b = -1;
    ml_status rc = nextexp_goal(r, &out->goal, e);
    if (rc != ML_OK)
        return rc;
    double min_step = st.settle_s + fmax(st.dwell_s, 6 / 120.0);
    if (budget < min_step)
        return ml_err_set(e, ML_EINVAL,
                          "design: a budget of %g s is too small for one step (settle %g s + window %g s)", budget,
                          st.settle_s, fmax(st.dwell_s, 6 / 120.0));
    if (for_id >= 0 && !effects_desc(&r->eff_before, for_id))
        return ml_err_set(e, ML_EINVAL, "design: --for: no effect %d in the catalogue", for_id);
    if (for_id >= 0 && (for_id == EFF_INTERFERENCE || effects_is_on(&r->eff_after, (effect_id)for_id)))
        return ml_err_set(e, ML_EINVAL, "design: --for %s: %s", effects_desc(&r->eff_before, for_id)->name,
                          for_id == EFF_INTERFERENCE ? "a line is found in the samples, not by a sweep"
                                                     : "it is in the model already");
    if (for_id >= 0)
        out->goal = NX_DETECT;
    noise nz = {0, {0, 0}, 0, {1, 1}};
    if ((rc = measure_noise(dd, &nz, e)) != ML_OK)
        return rc;
    grid g = {0};
    ws w = {NULL, 0};
    if ((rc = make_grid(dd, r, &nz, &st, &g, e)) != ML_OK)
        goto done;
    w.w = calloc((size_t)g.n + g.ne, sizeof(predict_warm));
    if (!w.w) {
        rc = ml_err_set(e, ML_ENOMEM, "design: out of memory");
        goto done;
    }
    switch (out->goal) {
    case NX_SEPARATE:
        rc = design_separate(dd, r, &g, &st, budget, &w, out, e);
        break;
    case NX_PIN:
        rc = design_pin(dd, r, &g, &st, budget, &w, out, e);
        break;
    default:
        rc = design_detect(dd, r, &g, &st, budget, for_id, &w, out, e);
        break;
    }
    if (rc != ML_OK)
        goto done;
    if (out->nsteps == 0) {
        rc = ml_err_set(e, ML_EINVAL, "design: no step within the budget of %g s adds anything", budget);
        goto done;
    }
    qsort(out->step, (size_t)out->nsteps, sizeof out->step[0], step_cmp);
    out->seconds = 0;
    for (int i = 0; i < out->nsteps; i++)
        out->seconds += out->step[i].seconds;
    plan_summary(out, r);
done:
    free(w.w);
    free(g.c);
    return rc;
}

/* ---- words ------------------------------------------------------------------ */

static const char *alt_words(const diag_report *r, int k, char *buf, size_t len)
{
    if (k < 0 || k >= r->nalt)
        return "";
    const diag_alt *a = &r->alt[k];
    char m[160] = "";
    if (a->mask)
        diag_mask_names(&a->eff, a->mask, m, sizeof m);
    snprintf(buf, len, "%s%s%s", m, a->mask && a->refit ? " + " : "", a->refit ? "refit" : "");
    return buf;
}

static const char *test_word(mount_test t) { return t == TEST_ACTUATOR ? "actuator" : "stiffness"; }

/* "stiffness 12-80 Hz at 1 A, actuator 40-120 Hz at 1.5 A" from the steps. */
static void steps_words(const nx_plan *p, char *buf, size_t len)
{
    size_t n = 0;
    buf[0] = 0;
    for (int t = 0; t < 2; t++) {
        mount_test want = t ? TEST_ACTUATOR : TEST_STIFFNESS;
        double flo = INFINITY, fhi = 0, blo = INFINITY, bhi = 0;
        int cnt = 0;
        for (int i = 0; i < p->nsteps; i++)
            if (p->step[i].test == want) {
                cnt++;
                flo = fmin(flo, p->step[i].freq_hz);
                fhi = fmax(fhi, p->step[i].freq_hz);
                blo = fmin(blo, p->step[i].bias_a);
                bhi = fmax(bhi, p->step[i].bias_a);
            }
        if (!cnt || n >= len)
            continue;
        char fr[40], br[40];
        snprintf(fr, sizeof fr, flo < fhi ? "%.3g-%.3g Hz" : "%.3g Hz", flo, fhi);
        snprintf(br, sizeof br, blo < bhi ? "%.3g-%.3g A" : "%.3g A", blo, bhi);
        n += (size_t)snprintf(buf + n, len - n, "%s%d %s step%s at %s, bias %s", n ? "; " : "", cnt,
                              test_word(want), cnt > 1 ? "s" : "", fr, br);
    }
}

static void plan_summary(nx_plan *p, const diag_report *r)
{
    char sw[200], a[160], b[160];
    steps_words(p, sw, sizeof sw);
    size_t n = (size_t)snprintf(p->summary, sizeof p->summary, "%d steps, %.1f s of rig time (budget %g s): %s. ",
                                p->nsteps, p->seconds, p->budget_s, sw);
    if (n >= sizeof p->summary)
        return;
    char *o = p->summary + n;
    size_t left = sizeof p->summary - n;
    switch (p->goal) {
    case NX_SEPARATE:
        snprintf(o, left,
                 "To tell %s from %s: the chi-square difference each leaves the other goes from %.3g and %.3g "
                 "to %.3g and %.3g (the search names one at %g).",
                 alt_words(r, p->a, a, sizeof a), alt_words(r, p->b, b, sizeof b), p->dchi2_now_ab,
                 p->dchi2_now_ba, p->dchi2_after_ab, p->dchi2_after_ba, DIAG_DBIC);
        break;
    case NX_PIN: {
        size_t m = 0;
        for (int i = 0; i < p->npin && m < left; i++)
            m +=
                (size_t)snprintf(o + m, left - m, "%s%s %.4g: 95%% interval [%.4g, %.4g] expected to [%.4g, %.4g]",
                                 i ? "; " : "To pin down ", p->pin[i].name, p->pin[i].v, p->pin[i].lo_now,
                                 p->pin[i].hi_now, p->pin[i].lo_after, p->pin[i].hi_after);
        if (m < left)
            snprintf(o + m, left - m, ".");
        break;
    }
    default: {
        size_t m = (size_t)snprintf(o, left, "To lower the detection limits: ");
        for (int i = 0; i < p->nlim && m < left; i++) {
            const nx_limit *L = &p->lim[i];
            char bv[32], av[32];
            snprintf(bv, sizeof bv, L->shown_before ? "%.3g" : "not shown", L->before);
            snprintf(av, sizeof av, L->shown_after ? "%.3g" : "not shown", L->after);
            m += (size_t)snprintf(o + m, left - m, "%s%s %s -> %s", i ? ", " : "",
                                  effects_desc(&r->eff_before, L->id)->name, bv, av);
        }
        if (m < left)
            snprintf(o + m, left - m, ".");
    }
    }
}

int nextexp_script(const nx_plan *p, const diag_report *r, char *buf, size_t len)
{
    size_t n = 0;
#define OUT(...)                                                                         \
    do {                                                                                 \
        int k_ = snprintf(n < len ? buf + n : NULL, n < len ? len - n : 0, __VA_ARGS__); \
        if (k_ > 0)                                                                      \
            n += (size_t)k_;                                                             \
    } while (0)
    (void)r;
    const char *sum = p->summary;
    OUT("# mountlab design: the next experiment (goal: %s), %d steps, %.1f s of rig time\n",
        nextexp_goal_name(p->goal), p->nsteps, p->seconds);
    /* the summary as comment lines of at most about 90 characters */
    const char *s = sum;
    while (*s) {
        size_t take = strlen(s);
        if (take > 88) {
            take = 88;
            while (take > 20 && s[take] != ' ')
                take--;
        }
        OUT("# %.*s\n", (int)take, s);
        s += take;
        while (*s == ' ')
            s++;
    }
    double dwell = -1;
    for (int i = 0; i < p->nsteps;) {
        const nx_step *a = &p->step[i];
        int j = i;
        while (j < p->nsteps && group_cmp(a, &p->step[j]) == 0)
            j++;
        double want = a->base ? p->dwell_s : a->window_s;
        if (want != dwell) {
            OUT("set dwell %.10g 6 cycles\n", want);
            dwell = want;
        }
        OUT("sweep %s at ", test_word(a->test));
        for (int k = i; k < j; k++)
            OUT("%s%.10g", k > i ? "," : "", p->step[k].freq_hz);
        if (a->test == TEST_ACTUATOR)
            OUT(" biases %.6g oscs %.6g\n", a->bias_a, a->osc_a);
        else
            OUT(" biases %.6g amps %.6g\n", a->bias_a, a->amp_mm);
        i = j;
    }
#undef OUT
    return (int)n;
}

void nextexp_json_write(const nx_plan *p, const diag_report *r, json_w *w)
{
    char a[160];
    json_open_object(w);
    json_member_str(w, "goal", nextexp_goal_name(p->goal));
    json_member_str(w, "verdict", diagnose_verdict_name(r->verdict));
    json_member_num(w, "budget_s", p->budget_s);
    json_member_num(w, "seconds", p->seconds);
    json_write_key(w, "steps");
    json_open_array(w);
    for (int i = 0; i < p->nsteps; i++) {
        const nx_step *s = &p->step[i];
        json_open_object(w);
        json_member_str(w, "test", test_word(s->test));
        json_member_num(w, "bias_a", s->bias_a);
        json_member_num(w, "osc_a", s->osc_a);
        json_member_num(w, "amp_mm", s->amp_mm);
        json_member_num(w, "freq_hz", s->freq_hz);
        json_member_num(w, "window_s", s->window_s);
        json_member_num(w, "seconds", s->seconds);
        json_close_object(w);
    }
    json_close_array(w);
    json_write_key(w, "expect");
    json_open_object(w);
    if (p->goal == NX_SEPARATE) {
        json_write_key(w, "hypotheses");
        json_open_array(w);
        json_write_str(w, alt_words(r, p->a, a, sizeof a));
        json_write_str(w, alt_words(r, p->b, a, sizeof a));
        json_close_array(w);
        json_write_key(w, "dbic_now");
        json_open_array(w);
        json_write_num(w, p->dchi2_now_ab);
        json_write_num(w, p->dchi2_now_ba);
        json_close_array(w);
        json_write_key(w, "dbic_after");
        json_open_array(w);
        json_write_num(w, p->dchi2_after_ab);
        json_write_num(w, p->dchi2_after_ba);
        json_close_array(w);
    } else if (p->goal == NX_PIN) {
        json_write_key(w, "ci95_after");
        json_open_object(w);
        for (int i = 0; i < p->npin; i++) {
            json_write_key(w, p->pin[i].name);
            json_open_array(w);
            json_write_num(w, p->pin[i].lo_after);
            json_write_num(w, p->pin[i].hi_after);
            json_close_array(w);
        }
        json_close_object(w);
        json_write_key(w, "ci95_now");
        json_open_object(w);
        for (int i = 0; i < p->npin; i++) {
            json_write_key(w, p->pin[i].name);
            json_open_array(w);
            json_write_num(w, p->pin[i].lo_now);
            json_write_num(w, p->pin[i].hi_now);
            json_close_array(w);
        }
        json_close_object(w);
    } else {
        json_write_key(w, "limits");
        json_open_object(w);
        for (int i = 0; i < p->nlim; i++) {
            const nx_limit *L = &p->lim[i];
            json_write_key(w, effects_desc(&r->eff_before, L->id)->name);
            json_open_object(w);
            json_member_str(w, "param", effects_desc(&r->eff_before, L->id)->p[0].name);
            json_member_num(w, "before", L->shown_before ? L->before : NAN);
            json_member_num(w, "after", L->shown_after ? L->after : NAN);
            json_member_str(w, "shows", L->below ? "at or below" : "at or above");
            json_close_object(w);
        }
        json_close_object(w);
    }
    json_close_object(w);
    json_member_str(w, "summary", p->summary);
    json_close_object(w);
}

void diag_separation(diag_data *dd, diag_report *r)
{
    nx_plan *p = calloc(1, sizeof *p);
    ml_err e = {0};
    if (!p)
        return;
    if (nextexp_design(dd, r, NULL, p, &e) == ML_OK) {
        char sw[200];
        steps_words(p, sw, sizeof sw);
        snprintf(r->separate, sizeof r->separate,
                 "%s would separate them (`mountlab design` proposes %d steps, %.0f s of rig time; the chi-square "
                 "difference each leaves the other goes from %.3g and %.3g to %.3g and %.3g)",
                 sw, p->nsteps, p->seconds, p->dchi2_now_ab, p->dchi2_now_ba, p->dchi2_after_ab,
                 p->dchi2_after_ba);
    } else {
        snprintf(r->separate, sizeof r->separate, "no step within the interlocks separates them: %s", e.msg);
    }
    free(p);
}
