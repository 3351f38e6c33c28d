/*
 * diagnose_limits.c - the detection limits of a `none` verdict: for each
 * effect the session could show, the smallest value of its first parameter
 * that the search would have named (docs/diagnose.md, section 4).
 *
 * The prediction with the effect at a value, minus the model in force's,
 * in noise units over every residual component, with the gains' directions
 * (finite-difference columns, orthonormalised) projected out: the chi-square
 * the search would gain, to first order in the gains.  The limit is where it
 * reaches DIAG_DBIC + k ln n, found by bisection between the end of the
 * range where the effect does nothing and the other end.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/diagnose_priv.h"

/* Chi-square of the difference between the model with effect id at value v
 * and the model in force, after the gains' directions (columns gj) are
 * projected out: what the search would gain, to first order in the gains. */
static double limit_dchi2(diag_data *dd, const mount_params *p0, const effect_set *e0, effect_id id, double v,
                          const double *base, double **gj, int ng, double *d)
{
    effect_set eff = *e0;
    effects_enable(&eff, id);
    eff.v[id][0] = v;
    ml_err e = {0};
    for (size_t i = 0; i < dd->n; i++)
        dd->s[i].warm.valid = 0;
    if (diag_predict_all(dd, p0, &eff, &e) != ML_OK)
        return NAN;
    size_t m = 0;
    for (size_t i = 0; i < dd->n; i++)
        for (int k = 0; k < NH; k++) {
            double complex q = dd->s[i].pred[k] / dd->s[i].se[k];
            d[m] = creal(q) - base[m];
            m++;
            d[m] = cimag(q) - base[m];
            m++;
        }
    /* Gram-Schmidt'd gain columns: subtract projections */
    for (int g = 0; g < ng; g++) {
        double dot = 0;
        for (size_t j = 0; j < m; j++)
            dot += d[j] * gj[g][j];
        for (size_t j = 0; j < m; j++)
            d[j] -= dot * gj[g][j];
    }
    double s = 0;
    for (size_t j = 0; j < m; j++)
        s += d[j] * d[j];
    return s;
}

void diag_detection_limits(diag_data *dd, const mount_params *p0, const effect_set *e0, diag_report *r)
{
    size_t m = dd->n * 2 * NH;
    double *base = malloc(sizeof(double) * m), *d = malloc(sizeof(double) * m), *gj[3] = {NULL, NULL, NULL};
    int ng = 0;
    ml_err e = {0};
    if (!base || !d || diag_predict_all(dd, p0, e0, &e) != ML_OK)
        goto done;
    for (size_t i = 0, j = 0; i < dd->n; i++)
        for (int k = 0; k < NH; k++) {
            double complex q = dd->s[i].pred[k] / dd->s[i].se[k];
            base[j++] = creal(q);
            base[j++] = cimag(q);
        }
    int gidx[3], ngain = diag_gain_params(dd->tests, e0, gidx);
    for (int g = 0; g < ngain && ng < 3; g++) { /* gain columns by finite differences, orthonormalised */
        mount_params pp = *p0;
        int idx = gidx[g];
        double x = params_get(p0, idx);
        params_set(&pp, idx, x * 1.001);
        if (diag_predict_all(dd, &pp, e0, &e) != ML_OK)
            continue;
        double *col = malloc(sizeof(double) * m);
        if (!col)
            break;
        for (size_t i = 0, j = 0; i < dd->n; i++)
            for (int k = 0; k < NH; k++) {
                double complex q = dd->s[i].pred[k] / dd->s[i].se[k];
                col[j] = creal(q) - base[j];
                j++;
                col[j] = cimag(q) - base[j];
                j++;
            }
        for (int h = 0; h < ng; h++) {
            double dot = 0;
            for (size_t j = 0; j < m; j++)
                dot += col[j] * gj[h][j];
            for (size_t j = 0; j < m; j++)
                col[j] -= dot * gj[h][j];
        }
        double nn = 0;
        for (size_t j = 0; j < m; j++)
            nn += col[j] * col[j];
        if (!(nn > 0)) {
            free(col);
            continue;
        }
        for (size_t j = 0; j < m; j++)
            col[j] /= sqrt(nn);
        gj[ng++] = col;
    }
    double lnn = log((double)m);
    for (int i = 0; i < EFF_COUNT; i++) {
        if (effects_is_on(e0, (effect_id)i) || !(effects_table[i].shows & dd->tests))
            continue;
        const effect_param_desc *pd = &effects_table[i].p[0];
        diag_limit *L = &r->limits[r->nlimits++];
        L->id = (effect_id)i;
        if (i == EFF_INTERFERENCE) { /* in the samples: the line search's own limit */
            L->shown = 1;
            L->v = dd->line.amp_limit;
            continue;
        }
        double thr = DIAG_DBIC + effects_table[i].nparams * lnn;
        double lo = pd->lo, hi = pd->hi;
        if (!pd->log_scale && lo < 0) /* signed (stiffness_drift): off at zero, quadratic in the value */
            lo = 0;
        double flo = limit_dchi2(dd, p0, e0, (effect_id)i, lo, base, gj, ng, d);
        double fhi = limit_dchi2(dd, p0, e0, (effect_id)i, hi, base, gj, ng, d);
        double off = flo <= fhi ? lo : hi, on = flo <= fhi ? hi : lo, fon = fmax(flo, fhi);
        L->below = off == hi;
        if (!(fon > thr) || !(fmin(flo, fhi) < thr)) {
            L->shown = fmin(flo, fhi) >= thr; /* shown everywhere: the limit is the range's end */
            L->whole_range = L->shown;
            L->v = L->shown ? off : NAN;
            continue;
        }
        L->shown = 1;
        /* bisection in the fitted scale between off (below thr) and on (above) */
        double a = pd->log_scale ? log10(off) : off, b = pd->log_scale ? log10(on) : on;
        for (int it = 0; it < 30; it++) {
            double mid = 0.5 * (a + b), v = pd->log_scale ? pow(10, mid) : mid;
            double f = limit_dchi2(dd, p0, e0, (effect_id)i, v, base, gj, ng, d);
            if (f > thr)
                b = mid;
            else
                a = mid;
            if (fabs(b - a) < (pd->log_scale ? 0.005 : 1e-3 * fabs(on - off)))
                break;
        }
        L->v = pd->log_scale ? pow(10, 0.5 * (a + b)) : 0.5 * (a + b);
    }
done:
    for (int g = 0; g < 3; g++)
        free(gj[g]);
    free(base);
    free(d);
    for (size_t i = 0; i < dd->n; i++)
        dd->s[i].warm.valid = 0;
}
