/*
 * diagnose_text.c - the diagnosis in words: where a model misses, what the
 * residual that remains looks like, the summary, and cli.md's JSON.
 *
 * The words are chosen from the residual's numbers, never the other way
 * round: which component dominates (the magnitude's or the phase's sum of
 * squared normalised errors), how it trends (a regression on log frequency
 * and on the session clock together, so that a drift with recording order is
 * not read as a frequency dependence), which drive amplitude it grows with,
 * which harmonics the data resolve where the model predicts none, and a line
 * at a fixed absolute frequency (core/interfere).
 */
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "core/diagnose_priv.h"
#include "core/ueff.h"
#include "core/phasor.h"

static const char *ordinal(int k) { return k == 1 ? "2nd" : k == 2 ? "3rd" : k == 3 ? "4th" : "5th"; }

static void where_add(diag_report *r, mount_test t, double f0, double f1, double b0, double b1, const char *what)
{
    if (r->nwhere >= DIAG_MAX_WHERE)
        return;
    diag_where *w = &r->where[r->nwhere++];
    w->test = t;
    w->f_lo = f0;
    w->f_hi = f1;
    w->b_lo = b0;
    w->b_hi = b1;
    snprintf(w->what, sizeof w->what, "%s", what);
}

/* Weighted least squares z = a + b*x + c*y (weights w); the t statistics
 * of b and c (0 when degenerate), from the scatter about the fit. */
static void regress2(const double *z, const double *x, const double *y, const double *w, int n, double *tb,
                     double *tc)
{
    *tb = *tc = 0;
    if (n < 5)
        return;
    double sw = 0, mx = 0, my = 0, mz = 0;
    for (int i = 0; i < n; i++)
        sw += w[i], mx += w[i] * x[i], my += w[i] * y[i], mz += w[i] * z[i];
    mx /= sw, my /= sw, mz /= sw;
    double sxx = 0, syy = 0, sxy = 0, sxz = 0, syz = 0, szz = 0;
    for (int i = 0; i < n; i++) {
        double a = x[i] - mx, b = y[i] - my, c = z[i] - mz;
        sxx += w[i] * a * a, syy += w[i] * b * b, sxy += w[i] * a * b;
        sxz += w[i] * a * c, syz += w[i] * b * c, szz += w[i] * c * c;
    }
    double det = sxx * syy - sxy * sxy;
    if (!(det > 1e-9 * sxx * syy))
        return;
    double b = (syy * sxz - sxy * syz) / det, c = (sxx * syz - sxy * sxz) / det;
    double rss = szz - b * sxz - c * syz;
    double s2 = fmax(rss, 0) / (n - 3); /* scatter about the fit, in weighted units */
    double vb = s2 * syy / det, vc = s2 * sxx / det;
    *tb = vb > 0 ? b / sqrt(vb) : 0;
    *tc = vc > 0 ? c / sqrt(vc) : 0;
}

/* The fundamental's misfit of one test, from s->pred of the model.  Words
 * from relative misfits (|meas|/|pred| - 1 and the phase difference), so
 * that the runs' different signal-to-noise (larger amplitudes measure more
 * precisely) do not read as a trend. */
static void where_fundamental(const diag_data *dd, mount_test t, diag_report *r)
{
    const char *qty = t == TEST_STIFFNESS ? "stiffness" : "force per ampere";
    double f0 = INFINITY, f1 = 0, b0 = INFINITY, b1 = 0, sm = 0, sp = 0, zsm = 0, zsp = 0;
    int nsig = 0, nall = 0;
    int runs_sig[64] = {0}, runs_all[64] = {0};
    enum { MAXS = 512 };
    double rm[MAXS], rp[MAXS], wt[MAXS], lf[MAXS], tt[MAXS], amp[MAXS];
    for (size_t i = 0; i < dd->n; i++) {
        const dstep *s = &dd->s[i];
        if (s->test != t || nall >= MAXS)
            continue;
        double complex rel = s->meas[0] / s->pred[0];
        double ser = s->se[0] / cabs(s->pred[0]);
        double m = (cabs(s->meas[0]) - cabs(s->pred[0])) / s->se[0];
        double ph = carg(rel) / ser;
        double nr = sqrt(phasor_nres2(s->meas[0], s->se[0], s->pred[0]));
        rm[nall] = cabs(rel) - 1;
        rp[nall] = carg(rel);
        wt[nall] = 1 / (ser * ser);
        lf[nall] = log(s->freq_hz);
        tt[nall] = s->t_mid;
        amp[nall] = t == TEST_STIFFNESS ? s->disp_mm : s->osc_a;
        nall++;
        runs_all[s->run_no & 63] = 1;
        if (!(nr > 3.0))
            continue;
        nsig++;
        runs_sig[s->run_no & 63] = 1;
        f0 = fmin(f0, s->freq_hz);
        f1 = fmax(f1, s->freq_hz);
        b0 = fmin(b0, s->bias_a);
        b1 = fmax(b1, s->bias_a);
        sm += m * m, sp += ph * ph, zsm += m, zsp += ph;
    }
    if (nsig < 2 || nsig * 5 < nall)
        return;
    char part[96];
    const char *hl = zsm > 0 ? "higher" : "lower", *ll = zsp < 0 ? "lags" : "leads";
    int mag = sm >= 2 * sp, phs = sp >= 2 * sm;
    if (mag)
        snprintf(part, sizeof part, "%s %s than predicted", qty, hl);
    else if (phs)
        snprintf(part, sizeof part, "force %s more than predicted", ll);
    else
        snprintf(part, sizeof part, "%s %s than predicted and force %s", qty, hl, ll);
    /* trend of the dominant relative misfit: frequency or recording order */
    double *z = phs ? rp : rm;
    double sgn = (phs ? zsp : zsm) >= 0 ? 1 : -1; /* "grows": the misfit's size */
    double tf, tc;
    regress2(z, lf, tt, wt, nall, &tf, &tc);
    char trend[80] = "";
    if (fabs(tc) > 5 && fabs(tc) > 2 * fabs(tf))
        snprintf(trend, sizeof trend, ", %s with recording order, not with frequency",
                 sgn * tc > 0 ? "growing" : "shrinking");
    else if (fabs(tf) > 5)
        snprintf(trend, sizeof trend, ", %s with frequency", sgn * tf > 0 ? "growing" : "falling");
    /* drive amplitude: the weighted mean relative misfit at the smallest and the largest */
    char ampt[64] = "";
    double alo = INFINITY, ahi = 0, mlo = 0, mhi = 0, wlo = 0, whi = 0;
    for (int i = 0; i < nall; i++)
        alo = fmin(alo, amp[i]), ahi = fmax(ahi, amp[i]);
    for (int i = 0; i < nall && ahi > alo; i++) {
        if (amp[i] == alo)
            mlo += wt[i] * z[i] * sgn, wlo += wt[i];
        if (amp[i] == ahi)
            mhi += wt[i] * z[i] * sgn, whi += wt[i];
    }
    if (wlo > 0 && whi > 0) {
        mlo /= wlo, mhi /= whi;
        double se = sqrt(1 / wlo + 1 / whi);
        const char *u = t == TEST_STIFFNESS ? "mm" : "A";
        if (fabs(mhi - mlo) > 5 * se && fabs(mhi) > 2 * fabs(mlo))
            snprintf(ampt, sizeof ampt, ", mostly at the largest amplitude (%g %s)", ahi, u);
        else if (fabs(mhi - mlo) > 5 * se && fabs(mlo) > 2 * fabs(mhi))
            snprintf(ampt, sizeof ampt, ", mostly at the smallest amplitude (%g %s)", alo, u);
    }
    int every = 1, nr_all = 0;
    for (int k = 0; k < 64; k++) {
        nr_all += runs_all[k];
        if (runs_all[k] && !runs_sig[k])
            every = 0;
    }
    const char *ext = nsig * 10 >= nall * 9 ? " at every step"
                      : every && nr_all > 1
                          ? (t == TEST_STIFFNESS ? " in every stiffness run" : " in every actuator run")
                          : "";
    char what[DIAG_TEXT];
    snprintf(what, sizeof what, "%s%s%s%s", part, ext, trend, ampt);
    where_add(r, t, f0, f1, b0, b1, what);
}

/* Harmonics the data resolve and the model does not account for. */
static void where_harmonics(const diag_data *dd, mount_test t, diag_report *r)
{
    for (int k = 1; k < NH; k++) {
        double best = 0, pbest = 0, hf0 = INFINITY, hf1 = 0, hb0 = INFINITY, hb1 = 0;
        int n = 0;
        for (size_t i = 0; i < dd->n; i++) {
            const dstep *s = &dd->s[i];
            if (s->test != t || !s->use[k])
                continue;
            double d = cabs(s->meas[k] - s->pred[k]);
            if (d < RESOLVED * s->se[k])
                continue;
            n++;
            if (cabs(s->meas[k]) / cabs(s->meas[0]) > best) {
                best = cabs(s->meas[k]) / cabs(s->meas[0]);
                pbest = cabs(s->pred[k]) / cabs(s->meas[0]);
            }
            hf0 = fmin(hf0, s->freq_hz);
            hf1 = fmax(hf1, s->freq_hz);
            hb0 = fmin(hb0, s->bias_a);
            hb1 = fmax(hb1, s->bias_a);
        }
        if (n >= 2) {
            char what[DIAG_TEXT], pred[48];
            if (pbest < 0.05 * best)
                snprintf(pred, sizeof pred, "none");
            else
                snprintf(pred, sizeof pred, "%.2g%%", 100 * pbest);
            snprintf(what, sizeof what,
                     "%s harmonic up to %.2g%% of the fundamental (%d steps) where the model predicts %s",
                     ordinal(k), 100 * best, n, pred);
            where_add(r, t, hf0, hf1, hb0, hb1, what);
        }
    }
}

/* Stiffness peak against amplitude: measured and predicted peaks per run. */
static void where_peaks(const diag_data *dd, diag_report *r)
{
    double amp[16], pk_m[16], pk_p[16], se[16], f0 = INFINITY, f1 = 0;
    int nr = 0, last = -1;
    for (size_t i = 0; i < dd->n && nr <= 16; i++) {
        const dstep *s = &dd->s[i];
        if (s->test != TEST_STIFFNESS)
            continue;
        if (s->run_no != last) {
            if (nr == 16)
                break;
            last = s->run_no;
            amp[nr] = s->disp_mm;
            pk_m[nr] = pk_p[nr] = se[nr] = 0;
            nr++;
        }
        int j = nr - 1;
        if (cabs(s->meas[0]) > pk_m[j]) {
            pk_m[j] = cabs(s->meas[0]);
            se[j] = s->se[0];
        }
        pk_p[j] = fmax(pk_p[j], cabs(s->pred[0]));
        f0 = fmin(f0, s->freq_hz);
        f1 = fmax(f1, s->freq_hz);
    }
    if (nr < 2)
        return;
    int lo = 0, hi = 0;
    for (int j = 1; j < nr; j++) {
        if (amp[j] < amp[lo])
            lo = j;
        if (amp[j] > amp[hi])
            hi = j;
    }
    if (amp[hi] <= amp[lo])
        return;
    double dm = pk_m[hi] - pk_m[lo], dp = pk_p[hi] - pk_p[lo];
    double sig = hypot(se[hi], se[lo]) * 2;
    if (fabs(dm - dp) > 5 * sig && fabs(dm - dp) > 0.005 * pk_m[lo]) {
        char what[DIAG_TEXT];
        snprintf(what, sizeof what, "stiffness peak %s at %g mm than at %g mm (%.1f vs %.1f N/mm)%s",
                 dm < 0 ? "lower" : "higher", amp[hi], amp[lo], pk_m[hi], pk_m[lo],
                 fabs(dp) < 0.5 * fabs(dm) ? "; the model predicts no change" : "");
        where_add(r, TEST_STIFFNESS, f0, f1, 1, 1, what);
    }
}

void diag_describe(diag_data *dd, const mount_params *p, const effect_set *eff, diag_report *r)
{
    ml_err e = {0};
    if (diag_predict_all(dd, p, eff, &e) != ML_OK)
        return;
    for (int t = TEST_STIFFNESS; t <= TEST_ACTUATOR; t++) {
        if (!(dd->tests & diag_test_bit((mount_test)t)))
            continue;
        where_fundamental(dd, (mount_test)t, r);
        where_harmonics(dd, (mount_test)t, r);
    }
    where_peaks(dd, r);
    const interfere_line *l = &dd->line;
    int in_model = effects_is_on(eff, EFF_INTERFERENCE);
    if (l->found && !in_model) {
        char what[DIAG_TEXT];
        snprintf(what, sizeof what,
                 "a line at %.4g Hz (%.2g N) in every step's force residual, at the same absolute frequency "
                 "whatever the drive's: force noise %.3g N, %.3g N without it",
                 l->f_hz, l->amp, l->sigma_raw, l->sigma_clean);
        mount_test t = dd->tests & EFF_SHOWS_STIFFNESS ? TEST_STIFFNESS : TEST_ACTUATOR;
        where_add(r, t, l->f_hz, l->f_hz, 0, 0, what);
    } else if (!l->found && l->candidate && l->zscore >= 12) {
        char what[DIAG_TEXT];
        snprintf(what, sizeof what,
                 "force residuals hold power near %.4g Hz (%.0f sigma over the steps) that is not one steady line "
                 "(its phase or amplitude differs from step to step)",
                 l->f_hz, l->zscore);
        mount_test t = dd->tests & EFF_SHOWS_STIFFNESS ? TEST_STIFFNESS : TEST_ACTUATOR;
        where_add(r, t, l->f_hz, l->f_hz, 0, 0, what);
    }
}

const char *diag_mask_names(const effect_set *s, unsigned mask, char *buf, size_t len)
{
    size_t w = 0;
    buf[0] = 0;
    for (int i = 0; i < EFF_ALL && w < len; i++)
        if ((mask >> i & 1u) && effects_desc(s, i))
            w += (size_t)snprintf(buf + w, len - w, "%s%s", w ? " + " : "", effects_desc(s, i)->name);
    return buf;
}

/* The description of effect id as the report's model knows it (its
 * written effects are registered on eff_before). */
static const effect_desc *rdesc(const diag_report *r, int id)
{
    const effect_desc *d = effects_desc(&r->eff_before, id);
    return d ? d : effects_desc(&r->eff_after, id);
}

/* Append to the summary (snprintf semantics, never past its end). */
static void sput(diag_report *r, size_t *w, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

static void sput(diag_report *r, size_t *w, const char *fmt, ...)
{
    if (*w >= sizeof r->summary)
        return;
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(r->summary + *w, sizeof r->summary - *w, fmt, ap);
    va_end(ap);
    if (n > 0)
        *w += (size_t)n;
}

void diag_summarise(diag_report *r)
{
    size_t w = 0;
    char names[160];
    r->summary[0] = 0;
    switch (r->verdict) {
    case DIAG_NONE:
        if (r->gap_before <= 1 + 3 * r->gap_sd)
            sput(r, &w, "the model explains the data to the noise: gap %.3g (a true model scores 1 +- %.2g here)",
                 r->gap_before, r->gap_sd);
        else
            sput(r, &w,
                 "gap %.3g, above the 1 +- %.2g a true model scores here, but no refit and no effect of the "
                 "catalogue earns its place: a disagreement smaller than any catalogue effect explains",
                 r->gap_before, r->gap_sd);
        for (int i = 0, n = 0; i < r->nlimits; i++) { /* the limits inside the ranges */
            const diag_limit *L = &r->limits[i];
            if (!L->shown || L->whole_range || !isfinite(L->v))
                continue;
            const effect_param_desc *pd = &effects_table[L->id].p[0];
            sput(r, &w, "%s%s %s%s%s %s %.2g %s", n++ ? ", " : "; it would have seen ", effects_table[L->id].name,
                 pd->lo < 0 ? "|" : "", pd->name, pd->lo < 0 ? "|" : "", L->below ? "<=" : ">=", L->v, pd->unit);
        }
        for (int i = 0, n = 0; i < r->nlimits; i++) { /* visible at any value of their ranges */
            const diag_limit *L = &r->limits[i];
            if (L->shown && L->whole_range)
                sput(r, &w, "%s%s", n++ ? ", " : "; and any value in the range of ", effects_table[L->id].name);
        }
        break;
    case DIAG_REFIT:
        sput(r, &w, "refitting the nominal parameters brings the gap from %.3g to %.3g:", r->gap_before,
             r->gap_after);
        for (int j = 0; j < r->nrefit; j++) {
            int i = r->refit_idx[j];
            sput(r, &w, " %s %.4g -> %.4g", params_table[i].name, params_get(&r->p_before, i), r->refit_val[j]);
        }
        break;
    case DIAG_EFFECT:
        sput(r, &w, "gap %.3g -> %.3g with", r->gap_before, r->gap_after);
        for (int j = 0; j < r->neffects; j++) {
            const effect_desc *d = rdesc(r, r->effects[j].id);
            sput(r, &w, "%s %s", j ? " and" : "", d->name);
            for (int k = 0; k < d->nparams; k++)
                sput(r, &w, " %s=%.3g %s", d->p[k].name, r->effects[j].v[k], d->p[k].unit);
        }
        for (int j = 0; j < r->nrefit; j++)
            sput(r, &w, "%s %s -> %.4g", j ? "," : "; with", params_table[r->refit_idx[j]].name, r->refit_val[j]);
        break;
    case DIAG_AMBIGUOUS:
        sput(r, &w,
             "gap %.3g: %d explanations reach the noise and the data cannot tell them apart (BIC within %g):",
             r->gap_before, r->nalt, DIAG_DBIC);
        for (int j = 0; j < r->nalt; j++) {
            const diag_alt *a = &r->alt[j];
            sput(r, &w, "%s", j ? "; or" : "");
            for (int i = 0; i < a->neffects; i++) {
                const effect_desc *d = rdesc(r, a->effects[i].id);
                sput(r, &w, "%s %s", i ? " and" : "", d->name);
                for (int k = 0; k < d->nparams; k++)
                    sput(r, &w, " %s=%.3g %s", d->p[k].name, a->effects[i].v[k], d->p[k].unit);
            }
            if (a->refit) {
                sput(r, &w, "%s the nominal parameters refitted", a->neffects ? " with" : "");
                for (int i = 0; i < a->nrefit; i++)
                    sput(r, &w, "%s %s -> %.4g", i ? "," : ":", params_table[a->refit_idx[i]].name,
                         a->refit_val[i]);
            }
            sput(r, &w, " (gap %.3g, BIC %.1f)", a->gap, a->bic);
        }
        if (r->separate[0])
            sput(r, &w, ". %c%s", toupper((unsigned char)r->separate[0]), r->separate + 1);
        break;
    case DIAG_UNEXPLAINED:
        sput(r, &w,
             "no refit and no combination of catalogue %s brings the gap to the noise: best %.3g (from %.3g)",
             r->nwritten ? "or written effects" : "effects", r->gap_best, r->gap_before);
        if (r->best_mask)
            sput(r, &w, " with %s%s", diag_mask_names(&r->eff_before, r->best_mask, names, sizeof names),
                 r->best_refit ? " and the nominal parameters refitted" : "");
        else if (r->best_refit)
            sput(r, &w, " with the nominal parameters refitted");
        if (r->line.found)
            sput(r, &w, " (a %.4g Hz line taken out of the force)", r->line.f_hz);
        sput(r, &w, ". What remains:");
        for (int i = 0; i < r->nwhere && i < 3; i++)
            sput(r, &w, "%s %s %s %.3g-%.3g Hz: %s", i ? ";" : "", mount_test_name(r->where[i].test), "force",
                 r->where[i].f_lo, r->where[i].f_hi, r->where[i].what);
        if (r->nwhere == 0)
            sput(r, &w, " residuals spread thinly over every step, no pattern above 3 sigma");
        break;
    }
}

/* ---- JSON (cli.md), through the one writer (core/json.h) ------------------ */

/* Numbers at 6 significant digits: the form cli.md's object has always had
 * (the report is for people and for comparing verdicts, not for re-fitting). */
#define DIAG_NUM "%.6g"

static void json_pair(json_w *w, const char *key, double lo, double hi)
{
    json_write_key(w, key);
    json_open_array(w);
    json_write_numf(w, DIAG_NUM, lo);
    json_write_numf(w, DIAG_NUM, hi);
    json_close_array(w);
}

/* One named effect: {"name", ["file",] "params", "ci95"}; files: the set
 * whose written effects give the file (NULL: no "file" member). */
static void json_effect(json_w *w, const diag_report *r, const diag_effect *de, const effect_set *files)
{
    const effect_desc *d = rdesc(r, de->id);
    json_open_object(w);
    json_member_str(w, "name", d->name);
    if (files && de->id >= EFF_COUNT)
        json_member_str(w, "file", ueff_file(effects_user(files, de->id)));
    json_write_key(w, "params");
    json_open_object(w);
    for (int k = 0; k < d->nparams; k++)
        json_member_numf(w, d->p[k].name, DIAG_NUM, de->v[k]);
    json_close_object(w);
    json_write_key(w, "ci95");
    json_open_object(w);
    for (int k = 0; k < d->nparams; k++)
        json_pair(w, d->p[k].name, de->ci_lo[k], de->ci_hi[k]);
    json_close_object(w);
    json_close_object(w);
}

static void json_mask(json_w *w, const diag_report *r, const char *key, unsigned mask)
{
    json_write_key(w, key);
    json_open_array(w);
    for (int i = 0; i < EFF_ALL; i++)
        if ((mask >> i & 1u) && rdesc(r, i))
            json_write_str(w, rdesc(r, i)->name);
    json_close_array(w);
}

void diagnose_json_write(const diag_report *r, json_w *w)
{
    json_open_object(w);
    json_member_str(w, "verdict", diagnose_verdict_name(r->verdict));
    json_write_key(w, "effects");
    json_open_array(w);
    for (int i = 0; r->verdict == DIAG_EFFECT && i < r->neffects; i++) {
        const diag_effect *de = &r->effects[i];
        json_effect(w, r, de, &r->eff_after);
    }
    json_close_array(w);
    json_write_key(w, "refit");
    json_open_object(w);
    for (int i = 0; r->verdict != DIAG_UNEXPLAINED && i < r->nrefit; i++)
        json_member_numf(w, params_table[r->refit_idx[i]].name, DIAG_NUM, r->refit_val[i]);
    json_close_object(w);
    json_member_numf(w, "gap_before", DIAG_NUM, r->gap_before);
    json_member_numf(w, "gap_after", DIAG_NUM, r->verdict == DIAG_UNEXPLAINED ? r->gap_best : r->gap_after);
    json_write_key(w, "where");
    json_open_array(w);
    for (int i = 0; i < r->nwhere; i++) {
        const diag_where *wh = &r->where[i];
        json_open_object(w);
        json_member_str(w, "test", mount_test_name(wh->test));
        json_pair(w, "freq_hz", wh->f_lo, wh->f_hi);
        json_pair(w, "bias_a", wh->b_lo, wh->b_hi);
        json_member_str(w, "what", wh->what);
        json_close_object(w);
    }
    json_close_array(w);
    json_write_key(w, "candidates");
    json_open_array(w);
    for (int i = 0; i < r->ncand; i++) {
        const diag_candidate *c = &r->cand[i];
        json_open_object(w);
        json_member_str(w, "name", rdesc(r, c->id)->name);
        json_member_str(w, "predictor", diagnose_predictor_name(c->predictor));
        if (c->id >= EFF_COUNT)
            json_member_bool(w, "written", 1);
        json_member_numf(w, "gap", DIAG_NUM, c->gap);
        json_member_numf(w, "bic", DIAG_NUM, c->bic);
        if (c->ok || c->dbic != 0) {
            json_member_numf(w, "dbic", DIAG_NUM, c->dbic);
            json_member_bool(w, "pinned", c->pinned);
        }
        json_close_object(w);
    }
    json_close_array(w);
    /* the project's additions (cli.md: fields may be added) */
    if (r->nterms) {
        json_write_key(w, "gap_expected");
        json_open_object(w);
        json_member_int(w, "mean", 1);
        json_member_numf(w, "sd", DIAG_NUM, r->gap_sd);
        json_member_int(w, "terms", (long long)r->nterms);
        json_close_object(w);
    }
    if (r->npath) {
        json_write_key(w, "path");
        json_open_array(w);
        for (int i = 0; i < r->npath; i++) {
            json_open_object(w);
            json_mask(w, r, "effects", r->path[i].mask);
            json_member_bool(w, "refit", r->path[i].refit);
            json_member_numf(w, "gap", DIAG_NUM, r->path[i].gap);
            json_member_numf(w, "dbic", DIAG_NUM, r->path[i].dbic);
            json_close_object(w);
        }
        json_close_array(w);
    }
    if (r->nlimits) {
        json_write_key(w, "detection_limits");
        json_open_object(w);
        for (int i = 0; i < r->nlimits; i++) {
            const diag_limit *L = &r->limits[i];
            json_write_key(w, effects_table[L->id].name);
            json_open_object(w);
            json_member_numf(w, effects_table[L->id].p[0].name, DIAG_NUM, L->shown ? L->v : NAN);
            if (L->whole_range)
                json_member_bool(w, "whole_range", 1);
            else if (L->shown && L->below)
                json_member_bool(w, "below", 1);
            json_close_object(w);
        }
        json_close_object(w);
    }
    if (r->line.found) {
        json_write_key(w, "interference");
        json_open_object(w);
        json_member_numf(w, "amp", DIAG_NUM, r->line.amp);
        json_member_numf(w, "f_i", DIAG_NUM, r->line.f_hz);
        json_member_numf(w, "phase", DIAG_NUM, r->line.phase);
        json_member_numf(w, "dchi2", DIAG_NUM, r->line.dchi2);
        json_member_numf(w, "gap_with_line", DIAG_NUM, r->line.gap_raw);
        json_member_numf(w, "sigma_raw", DIAG_NUM, r->line.sigma_raw);
        json_member_numf(w, "sigma_clean", DIAG_NUM, r->line.sigma_clean);
        json_member_bool(w, "named", r->line.named);
        json_close_object(w);
    }
    if (r->verdict == DIAG_AMBIGUOUS) { /* cli.md: each explanation that reaches the noise */
        json_write_key(w, "alternatives");
        json_open_array(w);
        for (int j = 0; j < r->nalt; j++) {
            const diag_alt *a = &r->alt[j];
            json_open_object(w);
            json_write_key(w, "effects");
            json_open_array(w);
            for (int i = 0; i < a->neffects; i++) {
                json_effect(w, r, &a->effects[i], NULL);
            }
            json_close_array(w);
            json_write_key(w, "refit");
            json_open_object(w);
            for (int i = 0; i < a->nrefit; i++)
                json_member_numf(w, params_table[a->refit_idx[i]].name, DIAG_NUM, a->refit_val[i]);
            json_close_object(w);
            json_member_numf(w, "gap", DIAG_NUM, a->gap);
            json_member_numf(w, "bic", DIAG_NUM, a->bic);
            json_close_object(w);
        }
        json_close_array(w);
        json_member_str(w, "separate", r->separate);
    }
    if (r->verdict == DIAG_UNEXPLAINED) {
        json_write_key(w, "best");
        json_open_object(w);
        json_mask(w, r, "effects", r->best_mask);
        json_member_bool(w, "refit", r->best_refit);
        json_member_numf(w, "gap", DIAG_NUM, r->gap_best);
        json_close_object(w);
    }
    json_member_str(w, "summary", r->summary);
    json_close_object(w);
}

int diagnose_json(const diag_report *r, char *buf, size_t len)
{
    json_w w;
    json_init(&w, JSON_SPACED);
    diagnose_json_write(r, &w);
    const char *text = json_finish(&w, NULL);
    int n = text ? (int)w.len : -1;
    if (len)
        snprintf(buf, len, "%s", text ? text : "");
    json_free(&w);
    return n;
}
