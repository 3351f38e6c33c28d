/*
 * tf.c - parse, evaluate, realise and discretise an operator's H(s).
 *
 * The parser is recursive descent over exact rational values (a numerator and
 * a denominator polynomial), so "(s+1)/(s+2) * (s+2)" stays degree two over
 * two: nothing is cancelled but shared powers of s, because cancelling other
 * near-common factors numerically is a judgement the operator should make.
 */
#include "core/tf.h"

#include <ctype.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_poly.h>

/* --- polynomials -------------------------------------------------------- */

typedef struct poly {
    int deg; /* -1: the zero polynomial */
    double c[TF_MAX_DEG + 1];
} poly;

typedef struct rat {
    poly n, d;
} rat;

static void poly_trim(poly *p)
{
    while (p->deg >= 0 && p->c[p->deg] == 0.0)
        p->deg--;
}

static poly poly_const(double v)
{
    poly p;
    memset(&p, 0, sizeof p);
    p.c[0] = v;
    p.deg = 0;
    poly_trim(&p);
    return p;
}

static int poly_eq(const poly *a, const poly *b)
{
    if (a->deg != b->deg)
        return 0;
    for (int i = 0; i <= a->deg; i++)
        if (a->c[i] != b->c[i])
            return 0;
    return 1;
}

/* a*b into *r; -1 if the degree would exceed TF_MAX_DEG. */
static int poly_mul(const poly *a, const poly *b, poly *r)
{
    poly t;
    memset(&t, 0, sizeof t);
    if (a->deg < 0 || b->deg < 0) {
        t.deg = -1;
        *r = t;
        return 0;
    }
    if (a->deg + b->deg > TF_MAX_DEG)
        return -1;
    t.deg = a->deg + b->deg;
    for (int i = 0; i <= a->deg; i++)
        for (int k = 0; k <= b->deg; k++)
            t.c[i + k] += a->c[i] * b->c[k];
    poly_trim(&t);
    *r = t;
    return 0;
}

/* a + sign*b into *r. */
static void poly_add(const poly *a, const poly *b, double sign, poly *r)
{
    poly t;
    memset(&t, 0, sizeof t);
    t.deg = a->deg > b->deg ? a->deg : b->deg;
    for (int i = 0; i <= t.deg; i++)
        t.c[i] = (i <= a->deg ? a->c[i] : 0.0) + sign * (i <= b->deg ? b->c[i] : 0.0);
    poly_trim(&t);
    *r = t;
}

static double complex poly_eval(const double *c, int deg, double complex s)
{
    double complex v = 0;
    for (int i = deg; i >= 0; i--)
        v = v * s + c[i];
    return v;
}

/* --- the parser ------------------------------------------------------------ */

typedef struct parser {
    const char *txt;
    size_t pos;
    ml_err *e;
    ml_status st; /* first error, sticky */
    int depth;    /* nesting of '(' and unary signs: bounded, so hostile text cannot exhaust the stack */
} parser;

#define TF_MAX_DEPTH 64

static void skip_blanks(parser *ps)
{
    while (ps->txt[ps->pos] == ' ' || ps->txt[ps->pos] == '\t')
        ps->pos++;
}

static ml_status fail(parser *ps, ml_status code, size_t at, const char *what)
{
    if (ps->st != ML_OK)
        return ps->st;
    char found[24];
    unsigned char ch = (unsigned char)ps->txt[at];
    if (ch == 0)
        snprintf(found, sizeof found, "the end of the text");
    else if (isprint(ch))
        snprintf(found, sizeof found, "'%c'", ch);
    else
        snprintf(found, sizeof found, "byte 0x%02x", ch);
    ps->st = ml_err_set(ps->e, code, "H(s) column %zu: expected %s but found %s", at + 1, what, found);
    return ps->st;
}

static int starts_primary(char ch) { return isdigit((unsigned char)ch) || ch == '.' || ch == 's' || ch == '('; }

static ml_status range_fail(parser *ps, size_t at)
{
    if (ps->st == ML_OK)
        ps->st =
            ml_err_set(ps->e, ML_ERANGE, "H(s) column %zu: degree exceeds %d once expanded", at + 1, TF_MAX_DEG);
    return ps->st;
}

static int rat_mul(parser *ps, rat *a, const rat *b, size_t at)
{
    if (poly_mul(&a->n, &b->n, &a->n) != 0 || poly_mul(&a->d, &b->d, &a->d) != 0)
        return range_fail(ps, at), -1;
    return 0;
}

static int rat_div(parser *ps, rat *a, const rat *b, size_t at)
{
    if (b->n.deg < 0) {
        if (ps->st == ML_OK)
            ps->st = ml_err_set(ps->e, ML_EINVAL, "H(s) column %zu: division by zero", at + 1);
        return -1;
    }
    rat inv = {b->d, b->n};
    return rat_mul(ps, a, &inv, at);
}

static int rat_add(parser *ps, rat *a, const rat *b, double sign, size_t at)
{
    if (poly_eq(&a->d, &b->d)) {
        poly_add(&a->n, &b->n, sign, &a->n);
        return 0;
    }
    poly ad, bn, dd;
    if (poly_mul(&a->n, &b->d, &ad) != 0 || poly_mul(&b->n, &a->d, &bn) != 0 || poly_mul(&a->d, &b->d, &dd) != 0)
        return range_fail(ps, at), -1;
    poly_add(&ad, &bn, sign, &a->n);
    a->d = dd;
    return 0;
}

static int parse_expr(parser *ps, rat *out);

static int enter(parser *ps)
{
    if (++ps->depth <= TF_MAX_DEPTH)
        return 0;
    if (ps->st == ML_OK)
        ps->st = ml_err_set(ps->e, ML_ERANGE, "H(s) column %zu: nested deeper than %d levels", ps->pos + 1,
                            TF_MAX_DEPTH);
    return -1;
}

static int parse_primary(parser *ps, rat *out)
{
    skip_blanks(ps);
    size_t at = ps->pos;
    char ch = ps->txt[at];
    out->d = poly_const(1.0);
    if (ch == 's') {
        ps->pos++;
        out->n = poly_const(0.0);
        out->n.deg = 1;
        out->n.c[0] = 0.0;
        out->n.c[1] = 1.0;
        return 0;
    }
    if (ch == '(') {
        if (enter(ps) != 0)
            return -1;
        ps->pos++;
        if (parse_expr(ps, out) != 0)
            return -1;
        ps->depth--;
        skip_blanks(ps);
        if (ps->txt[ps->pos] != ')')
            return fail(ps, ML_EPARSE, ps->pos, "an operator or ')'"), -1;
        ps->pos++;
        return 0;
    }
    if (isdigit((unsigned char)ch) || ch == '.') {
        char *end;
        double v = strtod(ps->txt + at, &end);
        if (end == ps->txt + at)
            return fail(ps, ML_EPARSE, at, "a number"), -1;
        if (!isfinite(v)) {
            if (ps->st == ML_OK)
                ps->st = ml_err_set(ps->e, ML_EPARSE, "H(s) column %zu: the number '%.*s' is not finite", at + 1,
                                    (int)(end - (ps->txt + at)), ps->txt + at);
            return -1;
        }
        ps->pos = (size_t)(end - ps->txt);
        out->n = poly_const(v);
        return 0;
    }
    return fail(ps, ML_EPARSE, at, "a number, 's' or '('"), -1;
}

static int parse_power(parser *ps, rat *out)
{
    if (parse_primary(ps, out) != 0)
        return -1;
    skip_blanks(ps);
    if (ps->txt[ps->pos] != '^')
        return 0;
    size_t op = ps->pos++;
    skip_blanks(ps);
    size_t at = ps->pos;
    if (!isdigit((unsigned char)ps->txt[at]))
        return fail(ps, ML_EPARSE, at, "a non-negative integer exponent"), -1;
    long k = 0;
    while (isdigit((unsigned char)ps->txt[ps->pos])) {
        k = k * 10 + (ps->txt[ps->pos++] - '0');
        if (k > TF_MAX_DEG) {
            if (ps->st == ML_OK)
                ps->st = ml_err_set(ps->e, ML_ERANGE, "H(s) column %zu: exponent above %d", at + 1, TF_MAX_DEG);
            return -1;
        }
    }
    if (ps->txt[ps->pos] == '.' || ps->txt[ps->pos] == 'e' || ps->txt[ps->pos] == 'E')
        return fail(ps, ML_EPARSE, ps->pos, "an integer exponent (no fraction or exponent part)"), -1;
    rat base = *out;
    out->n = poly_const(1.0);
    out->d = poly_const(1.0);
    for (long i = 0; i < k; i++)
        if (rat_mul(ps, out, &base, op) != 0)
            return -1;
    return 0;
}

static int parse_unary(parser *ps, rat *out)
{
    skip_blanks(ps);
    char ch = ps->txt[ps->pos];
    if (ch == '+' || ch == '-') {
        if (enter(ps) != 0)
            return -1;
        ps->pos++;
        if (parse_unary(ps, out) != 0)
            return -1;
        ps->depth--;
        if (ch == '-')
            for (int i = 0; i <= out->n.deg; i++)
                out->n.c[i] = -out->n.c[i];
        return 0;
    }
    return parse_power(ps, out);
}

static int parse_term(parser *ps, rat *out)
{
    if (parse_unary(ps, out) != 0)
        return -1;
    for (;;) {
        skip_blanks(ps);
        size_t at = ps->pos;
        char ch = ps->txt[at];
        rat r;
        if (ch == '*' || ch == '/') {
            ps->pos++;
            if (parse_unary(ps, &r) != 0)
                return -1;
            if ((ch == '*' ? rat_mul(ps, out, &r, at) : rat_div(ps, out, &r, at)) != 0)
                return -1;
        } else if (starts_primary(ch)) {
            if (parse_power(ps, &r) != 0 || rat_mul(ps, out, &r, at) != 0)
                return -1;
        } else {
            return 0;
        }
    }
}

static int parse_expr(parser *ps, rat *out)
{
    if (parse_term(ps, out) != 0)
        return -1;
    for (;;) {
        skip_blanks(ps);
        size_t at = ps->pos;
        char ch = ps->txt[at];
        if (ch != '+' && ch != '-')
            return 0;
        ps->pos++;
        rat r;
        if (parse_term(ps, &r) != 0 || rat_add(ps, out, &r, ch == '-' ? -1.0 : 1.0, at) != 0)
            return -1;
    }
}

ml_status tf_parse(tf *h, const char *text, ml_err *e)
{
    parser ps = {text, 0, e, ML_OK, 0};
    rat r;
    skip_blanks(&ps);
    if (text[ps.pos] == 0)
        return ml_err_set(e, ML_EPARSE,
                          "H(s) is empty: expected an expression in s such as \"(s+90)^2/(s*(s+240))\"");
    if (parse_expr(&ps, &r) != 0)
        return ps.st;
    skip_blanks(&ps);
    if (text[ps.pos] != 0)
        return fail(&ps, ML_EPARSE, ps.pos, "an operator (+ - * / ^) or the end");
    if (r.d.deg < 0)
        return ml_err_set(e, ML_EINVAL, "H(s): the denominator is identically zero");
    /* Cancel shared powers of s: "s/s", "s*(s+1)/(s*(s+2))". */
    while (r.n.deg >= 1 && r.d.deg >= 1 && r.n.c[0] == 0.0 && r.d.c[0] == 0.0) {
        memmove(r.n.c, r.n.c + 1, sizeof(double) * (size_t)r.n.deg);
        memmove(r.d.c, r.d.c + 1, sizeof(double) * (size_t)r.d.deg);
        r.n.c[r.n.deg--] = 0;
        r.d.c[r.d.deg--] = 0;
    }
    tf t;
    memset(&t, 0, sizeof t);
    double lead = r.d.c[r.d.deg];
    t.nd = r.d.deg;
    t.nn = r.n.deg < 0 ? 0 : r.n.deg;
    for (int i = 0; i <= t.nd; i++)
        t.den[i] = r.d.c[i] / lead;
    for (int i = 0; i <= r.n.deg; i++)
        t.num[i] = r.n.c[i] / lead;
    t.den[t.nd] = 1.0;
    for (int i = 0; i <= TF_MAX_DEG; i++)
        if (!isfinite(t.num[i]) || !isfinite(t.den[i]))
            return ml_err_set(e, ML_ERANGE, "H(s): a coefficient overflows double precision once expanded");
    /* Normalising by a huge leading coefficient can flush others to zero;
     * then the ratio is no longer the one written (found by fuzz_tf: a
     * numerator left with a zero leading coefficient). */
    for (int i = 0; i <= r.n.deg; i++)
        if (r.n.c[i] != 0.0 && t.num[i] == 0.0)
            return ml_err_set(e, ML_ERANGE,
                              "H(s): a numerator coefficient underflows double precision once normalised");
    for (int i = 0; i <= t.nd; i++)
        if (r.d.c[i] != 0.0 && t.den[i] == 0.0)
            return ml_err_set(e, ML_ERANGE,
                              "H(s): a denominator coefficient underflows double precision once normalised");
    *h = t;
    return ML_OK;
}

double complex tf_eval(const tf *h, double complex s)
{
    return poly_eval(h->num, h->nn, s) / poly_eval(h->den, h->nd, s);
}

int tf_is_proper(const tf *h) { return h->nn <= h->nd || (h->nn == 0 && h->num[0] == 0.0); }

static int tf_is_zero(const tf *h) { return h->nn == 0 && h->num[0] == 0.0; }

/* --- state space ------------------------------------------------------------ */

ml_status tf_to_ss(const tf *h, sim_ctrl_ss *out, ml_err *e)
{
    if (!tf_is_proper(h))
        return ml_err_set(e, ML_ERANGE,
                          "H(s) is improper (numerator degree %d above denominator degree %d): "
                          "no controller can realise it",
                          h->nn, h->nd);
    int n = h->nd;
    if (n > SIM_CTRL_MAX)
        return ml_err_set(e, ML_ERANGE, "H(s) has order %d; the simulation takes at most %d", n, SIM_CTRL_MAX);
    sim_ctrl_ss c;
    memset(&c, 0, sizeof c);
    c.n = n;
    double dn = h->den[n]; /* 1 after tf_parse, but be general */
    c.d = (h->nn == n) ? h->num[n] / dn : 0.0;
    if (n == 0) {
        c.d = h->num[0] / dn;
        *out = c;
        return ML_OK;
    }
    /* Frequency scale: the Cauchy-type bound max |a_k|^(1/(n-k)) of the
     * monic denominator's roots. */
    double w0 = 0;
    for (int k = 0; k < n; k++) {
        double a = fabs(h->den[k] / dn);
        if (a > 0) {
            double r = pow(a, 1.0 / (n - k));
            if (r > w0)
                w0 = r;
        }
    }
    if (!(w0 > 0))
        w0 = 1.0; /* all poles at 0 */
    /* In p = s/w0: den_p(p) = sum a_k w0^(k-n) p^k (monic), num likewise;
     * strictly-proper remainder r = num - d*den. */
    double a[SIM_CTRL_MAX + 1], r[SIM_CTRL_MAX + 1];
    for (int k = 0; k <= n; k++) {
        double sc = pow(w0, k - n);
        a[k] = h->den[k] / dn * sc;
        double nk = k <= h->nn ? h->num[k] / dn : 0.0;
        r[k] = (nk - c.d * h->den[k] / dn) * sc;
    }
    /* Controllable canonical form in p, then A = w0*A_p, B = w0*B_p. */
    for (int i = 0; i + 1 < n; i++)
        c.a[i][i + 1] = w0;
    for (int k = 0; k < n; k++)
        c.a[n - 1][k] = -a[k] * w0;
    c.b[n - 1] = w0;
    for (int k = 0; k < n; k++)
        c.c[k] = r[k];
    *out = c;
    return ML_OK;
}

double complex tf_ss_eval(const sim_ctrl_ss *c, double complex s)
{
    int n = c->n;
    if (n == 0)
        return c->d;
    /* Gaussian elimination with partial pivoting on (sI - A) x = B. */
    double complex m[SIM_CTRL_MAX][SIM_CTRL_MAX + 1];
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < n; k++)
            m[i][k] = (i == k ? s : 0.0) - c->a[i][k];
        m[i][n] = c->b[i];
    }
    for (int col = 0; col < n; col++) {
        int piv = col;
        for (int i = col + 1; i < n; i++)
            if (cabs(m[i][col]) > cabs(m[piv][col]))
                piv = i;
        if (piv != col)
            for (int k = 0; k <= n; k++) {
                double complex t = m[col][k];
                m[col][k] = m[piv][k];
                m[piv][k] = t;
            }
        for (int i = col + 1; i < n; i++) {
            double complex f = m[i][col] / m[col][col];
            for (int k = col; k <= n; k++)
                m[i][k] -= f * m[col][k];
        }
    }
    double complex x[SIM_CTRL_MAX];
    for (int i = n - 1; i >= 0; i--) {
        double complex v = m[i][n];
        for (int k = i + 1; k < n; k++)
            v -= m[i][k] * x[k];
        x[i] = v / m[i][i];
    }
    double complex y = c->d;
    for (int i = 0; i < n; i++)
        y += c->c[i] * x[i];
    return y;
}

/* --- Tustin ----------------------------------------------------------------- */

/* Roots of c[0] + ... + c[deg] s^deg into r[0..deg-1]. */
static ml_status poly_roots(const double *c, int deg, double complex *r, ml_err *e)
{
    if (deg == 0)
        return ML_OK;
    if (deg == 1) {
        r[0] = -c[0] / c[1];
        return ML_OK;
    }
    double z[2 * TF_MAX_DEG];
    gsl_poly_complex_workspace *w = gsl_poly_complex_workspace_alloc((size_t)deg + 1);
    if (!w)
        return ml_err_set(e, ML_ENOMEM, "tustin: no memory for the root finder");
    int st = gsl_poly_complex_solve(c, (size_t)deg + 1, w, z);
    gsl_poly_complex_workspace_free(w);
    if (st != GSL_SUCCESS)
        return ml_err_set(e, ML_ENUMERIC, "tustin: the root finder did not converge (%s)", gsl_strerror(st));
    for (int i = 0; i < deg; i++)
        r[i] = z[2 * i] + I * z[2 * i + 1];
    return ML_OK;
}

/* Order roots as conjugate pairs (positive imaginary part first) followed by
 * the real ones, snapping near-real roots onto the axis.  Returns the number
 * of roots in pairs (even). */
static int pair_roots(double complex *r, int n)
{
    double complex out[2 * TF_MAX_DEG];
    int used[2 * TF_MAX_DEG] = {0}, k = 0;
    for (int i = 0; i < n; i++) {
        if (used[i] || cimag(r[i]) <= 1e-9 * cabs(r[i]))
            continue;
        int best = -1;
        double bd = INFINITY;
        for (int j = 0; j < n; j++) {
            if (j == i || used[j] || cimag(r[j]) > 0)
                continue;
            double d = cabs(r[j] - conj(r[i]));
            if (d < bd)
                bd = d, best = j;
        }
        if (best < 0)
            continue;
        double complex m = 0.5 * (r[i] + conj(r[best])); /* the pair's mean, exactly conjugate */
        used[i] = used[best] = 1;
        out[k++] = m;
        out[k++] = conj(m);
    }
    int paired = k;
    for (int i = 0; i < n; i++)
        if (!used[i])
            out[k++] = creal(r[i]);
    memcpy(r, out, sizeof(double complex) * (size_t)n);
    return paired;
}

/* Fill section coefficients v[0..2] from up to two roots (monic in z^-1). */
static void sec_from_roots(double *v, const double complex *r, int nr)
{
    v[0] = 1.0;
    v[1] = v[2] = 0.0;
    if (nr == 1) {
        v[1] = -creal(r[0]);
    } else if (nr == 2) {
        v[1] = -creal(r[0] + r[1]);
        v[2] = creal(r[0] * r[1]);
    }
}

ml_status tf_tustin(const tf *h, double fs, double f_warp, sim_ctrl_sos *out, ml_err *e)
{
    if (!(fs > 0) || !isfinite(fs))
        return ml_err_set(e, ML_EINVAL, "tustin: sample rate %g Hz is not positive", fs);
    if (!(f_warp >= 0) || f_warp >= fs / 2)
        return ml_err_set(e, ML_EINVAL, "tustin: pre-warp frequency %g Hz is not in [0, fs/2 = %g Hz)", f_warp,
                          fs / 2);
    if (!tf_is_proper(h))
        return ml_err_set(e, ML_ERANGE,
                          "tustin: H(s) is improper (numerator degree %d above denominator "
                          "degree %d)",
                          h->nn, h->nd);
    int n = h->nd;
    if (n > 2 * SIM_SOS_MAX)
        return ml_err_set(e, ML_ERANGE, "tustin: H(s) has order %d; the rig's filter takes at most %d", n,
                          2 * SIM_SOS_MAX);
    sim_ctrl_sos s;
    memset(&s, 0, sizeof s);
    double T = 1.0 / fs;
    double c = f_warp > 0 ? 2 * M_PI * f_warp / tan(M_PI * f_warp * T) : 2.0 / T;
    if (tf_is_zero(h) || n == 0) {
        s.nsec = 1;
        s.gain = tf_is_zero(h) ? 0.0 : h->num[0] / h->den[0];
        s.b[0][0] = s.a[0][0] = 1.0;
        *out = s;
        return ML_OK;
    }
    int m = h->nn;
    double complex zs[TF_MAX_DEG], ps[TF_MAX_DEG], zd[2 * TF_MAX_DEG], pd[2 * TF_MAX_DEG];
    ml_status st = poly_roots(h->num, m, zs, e);
    if (st == ML_OK)
        st = poly_roots(h->den, n, ps, e);
    if (st != ML_OK)
        return st;
    /* H(s) = K prod(s - z)/prod(s - p); s - r = (c - r)(z - zr)/(z + 1). */
    double complex gain = h->num[m] / h->den[n];
    for (int i = 0; i < m; i++) {
        if (cabs(c - zs[i]) == 0)
            return ml_err_set(e, ML_ENUMERIC, "tustin: a zero of H(s) at s = %g maps to z = infinity", c);
        gain *= c - zs[i];
        zd[i] = (c + zs[i]) / (c - zs[i]);
    }
    for (int i = 0; i < n; i++) {
        if (cabs(c - ps[i]) <= 1e-12 * c)
            return ml_err_set(e, ML_ENUMERIC, "tustin: a pole of H(s) at s = %g maps to z = infinity", c);
        gain /= c - ps[i];
        pd[i] = (c + ps[i]) / (c - ps[i]);
    }
    for (int i = m; i < n; i++)
        zd[i] = -1.0;
    pair_roots(zd, n);
    pair_roots(pd, n);
    s.gain = creal(gain);
    s.nsec = (n + 1) / 2;
    for (int k = 0; k < s.nsec; k++) {
        int nr = (2 * k + 1 < n) ? 2 : 1;
        sec_from_roots(s.b[k], zd + 2 * k, nr);
        sec_from_roots(s.a[k], pd + 2 * k, nr);
    }
    *out = s;
    return ML_OK;
}

double complex tf_sos_eval(const sim_ctrl_sos *c, double complex z)
{
    double complex zi = 1.0 / z, v = c->gain;
    for (int k = 0; k < c->nsec; k++)
        v *= (c->b[k][0] + zi * (c->b[k][1] + zi * c->b[k][2])) /
             (c->a[k][0] + zi * (c->a[k][1] + zi * c->a[k][2]));
    return v;
}

double complex tf_sos_response(const sim_ctrl_sos *c, double fs, double freq_hz)
{
    double wT = 2 * M_PI * freq_hz / fs;
    double complex z = cexp(I * wT);
    double complex zoh = wT == 0 ? 1.0 : (1.0 - cexp(-I * wT)) / (I * wT);
    return tf_sos_eval(c, z) * zoh;
}

double complex tf_sos_sampled(const sim_ctrl_sos *c, double fs, double freq_hz)
{
    double complex z = cexp(I * 2 * M_PI * freq_hz / fs);
    return tf_sos_eval(c, z) / z;
}

/* --- text ------------------------------------------------------------------- */

static int put_poly(char *buf, int len, int at, const double *c, int deg)
{
    int n = 0;
#define OUT(...) \
    (n += snprintf(buf + (at + n < len ? at + n : len), at + n < len ? (size_t)(len - at - n) : 0, __VA_ARGS__))
    int any = 0;
    for (int k = deg; k >= 0; k--) {
        if (c[k] == 0.0 && !(k == 0 && !any))
            continue;
        if (any)
            OUT("%s", c[k] < 0 ? "-" : "+");
        else if (c[k] < 0)
            OUT("-");
        double a = fabs(c[k]);
        if (k == 0)
            OUT("%.17g", a);
        else if (k == 1)
            OUT("%.17g*s", a);
        else
            OUT("%.17g*s^%d", a, k);
        any = 1;
    }
#undef OUT
    return n;
}

int tf_format(const tf *h, char *buf, int len)
{
    int n = 0;
    if (len > 0)
        buf[0] = 0;
    n += snprintf(buf, len > 0 ? (size_t)len : 0, "(");
    n += put_poly(buf, len, n, h->num, h->nn);
    n += snprintf(buf + (n < len ? n : len), n < len ? (size_t)(len - n) : 0, ")/(");
    n += put_poly(buf, len, n, h->den, h->nd);
    n += snprintf(buf + (n < len ? n : len), n < len ? (size_t)(len - n) : 0, ")");
    return n;
}
