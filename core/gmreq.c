/*
 * gmreq.c - Figure 2-15's requirements, read and checked (see gmreq.h).
 *
 * The table, transcribed from the thesis (around line 529 of
 * the thesis), is the one source of the bands, classes and
 * readings; the console, the CLI and docs/analysis.md print from it.
 */
#include "core/gmreq.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const gmreq_desc gmreq_table[GMREQ_COUNT] = {
    {1, "idle, neutral or park, no accessory load", 5, 40, 0, 0.1,
     "low stiffness in the torque-reacting direction", "high damping in that direction", 0,
     "no threshold: |K| and loss factor over 5-40 Hz (idle lumpiness 5-20, idle shake 20-40) "
     "at under 0.1 mm p-p are reported for judgement"},
    {2, "idle in drive with accessory load", 20, 40, 0, 0.1, "low stiffness in the torque-reacting direction",
     "low damping in that direction", 0,
     "no threshold: |K| and loss factor over 20-40 Hz at 0.1 mm p-p are reported"},
    {3, "drive-away acceleration through the gears", 35, 600, 0, 0.1,
     "moderate rate build-up; high-frequency dynamic stiffness not to exceed 3x the "
     "low-frequency dynamic stiffness",
     "low damping in all directions", 1,
     "max |K| over the sweep's steps in 35-600 Hz divided by the mean |K| of its steps at or "
     "below 10 Hz must not exceed 3, at 0.1 mm p-p; the damping words have no threshold"},
    {4, "cruising in high gear", 35, 400, 0, 0.1,
     "low stiffness, slight rate build-up; high-frequency dynamic stiffness not to exceed 3x "
     "the low-frequency dynamic stiffness",
     "low damping in all directions", 1,
     "max |K| over the sweep's steps in 35-400 Hz divided by the mean |K| of its steps at or "
     "below 10 Hz must not exceed 3, at under 0.1 mm p-p; the damping words have no threshold"},
    {5, "cruising in high gear on a smooth road", 10, 20, 0, 0.1,
     "high dynamic rate, vertical (apparent mass vs suspension)", "high damping, vertical", 0,
     "no threshold: |K| and loss factor over 10-20 Hz at 0.1 mm p-p are reported"},
    {6, "cruising in drive on a rough road", 6, 20, 1.0, INFINITY, "high dynamic rate, vertical",
     "high damping, vertical", 0,
     "no threshold: |K| and loss factor over 6-20 Hz at more than 1 mm p-p are reported"},
    {7, "cruising in drive, smooth road with road impact", 6, 40, 1.0, INFINITY,
     "moderate dynamic rate, vertical and fore/aft", "moderate damping", 0,
     "no threshold: |K| and loss factor over 6-40 Hz at more than 1 mm p-p are reported"},
};

const char *gmreq_verdict_name(gmreq_verdict v)
{
    static const char *const names[] = {"pass", "fail", "not measurable", "not applicable", "no data"};
    return (unsigned)v < sizeof names / sizeof names[0] ? names[v] : "?";
}

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The median measured peak-to-peak displacement of the sweep, mm (of at
 * most 256 steps spread evenly over a longer sweep: no allocation). */
static double median_pp(const phasor_step *s, size_t n)
{
    double buf[256];
    const size_t m = n < 256 ? n : 256;
    for (size_t i = 0; i < m; i++)
        buf[i] = 2.0 * s[i * n / m].in_amp;
    qsort(buf, m, sizeof buf[0], cmp_double);
    return m % 2 ? buf[m / 2] : 0.5 * (buf[m / 2 - 1] + buf[m / 2]);
}

/* |K|, loss factor range over the steps inside [lo, hi]. */
static void band_figures(const phasor_step *s, size_t n, const gmreq_desc *d, gmreq_check *c)
{
    c->band_lo = INFINITY, c->band_hi = -INFINITY;
    c->mag_min = c->loss_min = INFINITY;
    c->mag_max = c->loss_max = -INFINITY;
    double sweep_lo = INFINITY, sweep_hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
        const double f = s[i].freq_hz;
        sweep_lo = fmin(sweep_lo, f);
        sweep_hi = fmax(sweep_hi, f);
        if (f < d->f_lo || f > d->f_hi)
            continue;
        c->nband++;
        c->band_lo = fmin(c->band_lo, f), c->band_hi = fmax(c->band_hi, f);
        c->mag_min = fmin(c->mag_min, s[i].mag.v), c->mag_max = fmax(c->mag_max, s[i].mag.v);
        c->loss_min = fmin(c->loss_min, s[i].loss.v), c->loss_max = fmax(c->loss_max, s[i].loss.v);
    }
    /* Partial when the sweep stops short of either end of the band (a log-
     * spaced sweep's steps are at most its spacing from its own ends). */
    c->partial = c->nband > 0 && (sweep_lo > d->f_lo * 1.05 || sweep_hi < d->f_hi / 1.05);
}

static void ratio_check(const phasor_step *s, size_t n, double k_low_ref, const gmreq_desc *d, gmreq_check *c)
{
    double sum = 0, var = 0;
    c->low_lo = INFINITY, c->low_hi = -INFINITY;
    for (size_t i = 0; i < n; i++)
        if (s[i].freq_hz <= GMREQ_LOW_HZ) {
            c->nlow++;
            sum += s[i].mag.v;
            var += s[i].mag.se * s[i].mag.se;
            c->low_lo = fmin(c->low_lo, s[i].freq_hz), c->low_hi = fmax(c->low_hi, s[i].freq_hz);
        }
    if (k_low_ref > 0) {
        c->k_low = k_low_ref, c->k_low_se = 0;
        c->nlow = 0, c->low_lo = c->low_hi = NAN;
    } else if (c->nlow > 0) {
        c->k_low = sum / c->nlow;
        c->k_low_se = sqrt(var) / c->nlow;
    }
    int hi = -1;
    for (size_t i = 0; i < n; i++)
        if (s[i].freq_hz >= d->f_lo && s[i].freq_hz <= d->f_hi && (hi < 0 || s[i].mag.v > s[hi].mag.v))
            hi = (int)i;
    if (!(c->k_low > 0) || hi < 0) {
        c->verdict = GMREQ_NO_DATA;
        snprintf(c->note, sizeof c->note, "needs steps at or below %g Hz and in %g-%g Hz; the sweep %s",
                 GMREQ_LOW_HZ, d->f_lo, d->f_hi, hi < 0 ? "has none in the band" : "has none at low frequency");
        return;
    }
    c->k_high = s[hi].mag.v, c->k_high_se = s[hi].mag.se, c->f_high = s[hi].freq_hz;
    c->ratio = c->k_high / c->k_low;
    c->ratio_se = c->ratio * sqrt(pow(c->k_high_se / c->k_high, 2) + pow(c->k_low_se / c->k_low, 2));
    c->margin_sd = c->ratio_se > 0 ? (GMREQ_RATIO_LIMIT - c->ratio) / c->ratio_se
                                   : copysign(INFINITY, GMREQ_RATIO_LIMIT - c->ratio);
    c->verdict = c->ratio <= GMREQ_RATIO_LIMIT ? GMREQ_PASS : GMREQ_FAIL;
    snprintf(c->note, sizeof c->note, "|K| %.4g N/mm at %.4g Hz over %.4g N/mm (%s) = %.3f +- %.2g, limit %g%s",
             c->k_high, c->f_high, c->k_low, k_low_ref > 0 ? "given reference" : "mean at low frequency", c->ratio,
             c->ratio_se, GMREQ_RATIO_LIMIT, c->partial ? "; the sweep covers the band only in part" : "");
}

ml_status gmreq_evaluate(const phasor_step *steps, size_t n, double k_low_ref, gmreq_check out[GMREQ_COUNT],
                         ml_err *e)
{
    if (!steps || n == 0)
        return ml_err_set(e, ML_EINVAL, "requirements: an empty sweep");
    for (size_t i = 0; i < n; i++)
        if (steps[i].test != TEST_STIFFNESS && steps[i].test != TEST_TUNING)
            return ml_err_set(e, ML_EINVAL, "requirements: step %zu is a %s step; they apply to dynamic stiffness",
                              i, mount_test_name(steps[i].test));
    const double pp = median_pp(steps, n);
    for (int k = 0; k < GMREQ_COUNT; k++) {
        const gmreq_desc *d = &gmreq_table[k];
        gmreq_check *c = &out[k];
        memset(c, 0, sizeof *c);
        c->number = d->number;
        c->pp_mm = pp;
        band_figures(steps, n, d, c);
        const int in_class = pp >= d->pp_min * (1.0 - GMREQ_PP_TOL) && pp <= d->pp_max * (1.0 + GMREQ_PP_TOL);
        if (!in_class) {
            c->verdict = GMREQ_NOT_APPLICABLE;
            if (isinf(d->pp_max))
                snprintf(c->note, sizeof c->note,
                         "the sweep's %.3g mm p-p is not in the requirement's class (more than %g mm)", pp,
                         d->pp_min);
            else
                snprintf(c->note, sizeof c->note,
                         "the sweep's %.3g mm p-p is not in the requirement's class (up to %g mm)", pp, d->pp_max);
        } else if (d->ratio_check) {
            ratio_check(steps, n, k_low_ref, d, c);
        } else if (c->nband == 0) {
            c->verdict = GMREQ_NO_DATA;
            snprintf(c->note, sizeof c->note, "no steps in %g-%g Hz", d->f_lo, d->f_hi);
        } else {
            c->verdict = GMREQ_NOT_MEASURABLE;
            snprintf(c->note, sizeof c->note,
                     "no threshold in the table; over %.4g-%.4g Hz |K| is %.4g-%.4g N/mm and the "
                     "loss factor %.3g-%.3g",
                     c->band_lo, c->band_hi, c->mag_min, c->mag_max, c->loss_min, c->loss_max);
        }
    }
    return ML_OK;
}
