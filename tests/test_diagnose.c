/*
 * test_diagnose.c - the discrepancy workflow on data in which the answer is hidden.
 *
 * Scenarios guarded (sessions synthesised by core/synth with the shared
 * data's plan and noise, effects hidden at parameter values drawn at random
 * from a realistic range, with a fixed draw seed so a failure reproduces;
 * the draws are printed):
 *  - the gap of the nominal model on the shared example data reproduces the
 *    data README's figures (fundamentals only: 1.09, 234, 235) to 3%;
 *  - no effect hidden: verdict `none` on three noise seeds, gap about 1,
 *    with a detection limit per effect;
 *  - each of the 12 effects of the catalogue hidden (two draws for the
 *    three new ones): the verdict names it (and only it), the hidden values
 *    lie inside the reported 95% intervals, and the gap falls from well
 *    above the noise to below DIAG_GAP_CLOSE;
 *  - plain misfits (issue 17): K_r +20%, B_r +30%, G_s -25%, k_s +30%, C1
 *    +25%, two noise seeds each: verdict `refit` naming that parameter
 *    (within 3%), never an effect;
 *  - effects together: eddy_lag with turbulent_track; sensor_delay,
 *    turbulent_track and rubber_viscoelastic (issue 17's triple): all named;
 *  - a mechanism outside the catalogue, simulated here (quadratic plunger
 *    damping b2*v_s*|v_s|, its own RK4 integration of physics.md):
 *    `unexplained`, a residual description, adoption refused;
 *  - thirty times the noise with a small eddy_lag: `none`, its detection
 *    limit above the hidden value;
 *  - a sweep that cannot reveal the effect (stiffness runs only, eddy_lag
 *    hidden): it is not named;
 *  - a step with no input left is left out, a session of such steps refused;
 *  - core/fit (its fitter) recovers an analytic model within its intervals,
 *    stops on a bound the truth lies beyond, refuses a start out of bounds;
 *  - the JSON object has cli.md's keys, in order, and round-trips the numbers.
 *
 * `test_diagnose --write-outside FILE SEED` writes the out-of-catalogue
 * session as raw CSV (tests/e2e_diagnose.sh imports it and checks --adopt).
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/diagnose.h"
#include "core/diagnose_priv.h"
#include "core/rng.h"
#include "core/synth.h"
#include "core/ueffs.h"
#include "db/rawcsv.h"
#include "tests/helpers/phasor_testcsv.h"

/* A realistic range for each effect's parameters (where its signature is
 * plainly visible in the default plan, and the physics stays sane:
 * magnetic_stiffness keeps the plunger stable at 1.5 A). */
/* Under AddressSanitizer (make asan, 3-10 times slower) one draw per
 * effect, one noise seed where there are several, two of the misfits, no
 * triple and no out-of-catalogue session here (tests/e2e_diagnose.sh runs
 * one through the sanitized binary): that build checks memory on every
 * path, the default build the statistics; CI's 90 minutes hold both. */
#ifdef __SANITIZE_ADDRESS__
#define SANITIZED 1
#define SAN_DRAWS(n) 1
#else
#define SANITIZED 0
#define SAN_DRAWS(n) (n)
#endif

static const struct {
    const char *name;
    double lo[3], hi[3];
    int draws;
} ranges[] = {
    {"square_law", {2.0}, {6.0}, 1},
    {"core_saturation", {0.3}, {1.2}, 1},
    {"magnetic_stiffness", {0.5}, {2.5}, 1},
    {"eddy_lag", {3e-4}, {3e-3}, 1},
    {"bottom_out", {0.15}, {0.4}, 1},
    {"turbulent_track", {3e-13}, {3e-12}, 1},
    {"rubber_viscoelastic", {10, 3e-3}, {60, 2e-2}, 1},
    {"fixture_compliance", {2000}, {2e4}, 1},
    {"sensor_delay", {1e-4}, {1e-3}, 1},
    /* friction a few per cent of the drive: heavier makes the plunger
     * stick at its turnarounds, which the prediction does not describe */
    {"coulomb_friction", {0.01}, {0.04}, 2},
    {"stiffness_drift", {3e-4}, {3e-3}, 2},
    {"interference", {0.01, 20, -3}, {0.2, 300, 3}, 2},
};

/* Every diagnosis here predicts its steps on two threads (the answer is
 * the same on any number: test_threads_identical). */
#define TEST_THREADS 2

static diag_report diag_on(const dataset *d, int threads)
{
    ml_err e = {0};
    diag_data *dd = NULL;
    if (diagnose_prepare(d, &dd, &e) != ML_OK)
        fail_msg("prepare: %s", e.msg);
    diagnose_set_threads(dd, threads);
    mount_params p = params_nominal();
    effect_set none = effects_none();
    diag_report r;
    if (diagnose_run(dd, &p, &none, NULL, &r, &e) != ML_OK)
        fail_msg("diagnose: %s", e.msg);
    diagnose_free(dd);
    print_message("  -> %s: %s\n", diagnose_verdict_name(r.verdict), r.summary);
    return r;
}

static diag_report diag_of(const dataset *d) { return diag_on(d, TEST_THREADS); }

static diag_report run_diag_noise(const mount_params *ptrue, const effect_set *hidden, const char *plan_name,
                                  uint64_t seed, double noise)
{
    synth_plan plan;
    ml_err e = {0};
    assert_int_equal(synth_plan_named(plan_name, &plan, &e), ML_OK);
    synth_noise nz = synth_noise_default();
    nz.force_n *= noise, nz.disp_mm *= noise, nz.current_a *= noise;
    dataset *d = NULL;
    if (synth_session(ptrue, hidden, &plan, &nz, seed, &d, &e) != ML_OK)
        fail_msg("synth: %s", e.msg);
    diag_report r = diag_of(d);
    ds_free(d);
    return r;
}

static diag_report run_diag(const mount_params *ptrue, const effect_set *hidden, const char *plan_name,
                            uint64_t seed)
{
    return run_diag_noise(ptrue, hidden, plan_name, seed, 1.0);
}

/* The reported interval holds the truth (a phase modulo 2 pi). */
static int inside(const diag_effect *de, int k, double truth)
{
    if (de->id == EFF_INTERFERENCE && k == 2) {
        double mid = 0.5 * (de->ci_lo[k] + de->ci_hi[k]), half = 0.5 * (de->ci_hi[k] - de->ci_lo[k]);
        return fabs(remainder(truth - mid, 2 * M_PI)) <= half;
    }
    return truth >= de->ci_lo[k] && truth <= de->ci_hi[k];
}

static void test_shared_gaps(void **state)
{
    (void)state;
    const struct {
        const char *file;
        double gap;
    } cases[] = {{"nominal.csv.gz", 1.09}, {"eddy_lag.csv.gz", 234}, {"turbulent_track.csv.gz", 235}};
    for (size_t i = 0; i < 3; i++) {
        char path[512];
        ml_err e = {0};
        dataset *d = phasor_testcsv_read_gz(phasor_testcsv_data_path(cases[i].file, path, sizeof path), &e);
        if (!d)
            fail_msg("%s: %s", cases[i].file, e.msg);
        diag_data *dd = NULL;
        assert_int_equal(diagnose_prepare(d, &dd, &e), ML_OK);
        mount_params p = params_nominal();
        effect_set none = effects_none();
        double g;
        assert_int_equal(diagnose_gap(dd, &p, &none, 1, &g, &e), ML_OK);
        print_message("%s: nominal gap (fundamentals) %.4g, README %.4g\n", cases[i].file, g, cases[i].gap);
        assert_true(fabs(g - cases[i].gap) <= 0.03 * cases[i].gap);
        diagnose_free(dd);
        ds_free(d);
    }
}

static void test_none_without_effect(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set none = effects_none();
    for (uint64_t seed = 101; seed <= (SANITIZED ? 101 : 103); seed++) {
        print_message("nothing hidden, seed %llu\n", (unsigned long long)seed);
        diag_report r = run_diag(&p, &none, "full", seed);
        assert_int_equal(r.verdict, DIAG_NONE);
        assert_int_equal(r.neffects, 0);
        assert_true(r.gap_before > 0.8 && r.gap_before < DIAG_GAP_NOISE);
        assert_true(r.nlimits >= 10);
        int finite = 0;
        for (int i = 0; i < r.nlimits; i++)
            finite += r.limits[i].shown && isfinite(r.limits[i].v);
        assert_true(finite >= 8);
    }
}

static double draw_v(rng *g, double lo, double hi, int log_scale)
{
    double u = rng_uniform(g);
    return log_scale ? lo * pow(hi / lo, u) : lo + u * (hi - lo);
}

static void check_named(const diag_report *r, int id, const effect_set *hid)
{
    const effect_desc *d = &effects_table[id];
    assert_int_equal(r->verdict, DIAG_EFFECT);
    assert_int_equal(r->neffects, 1);
    assert_int_equal(r->effects[0].id, id);
    for (int k = 0; k < d->nparams; k++) {
        print_message("  %s = %.5g in [%.5g, %.5g]?\n", d->p[k].name, hid->v[id][k], r->effects[0].ci_lo[k],
                      r->effects[0].ci_hi[k]);
        assert_true(inside(&r->effects[0], k, hid->v[id][k]));
    }
    if (id == EFF_INTERFERENCE) { /* in the samples: the phasors see it only near a harmonic */
        assert_true(r->line.found && r->line.named);
        assert_true(r->gap_after <= r->gap_before + 1e-9);
        assert_true(r->line.sigma_clean < r->line.sigma_raw);
    } else {
        assert_true(r->gap_before > 1.5);
    }
    assert_true(r->gap_after < DIAG_GAP_CLOSE);
}

static void test_each_effect_named(void **state)
{
    (void)state;
    rng g;
    rng_seed(&g, 2026);
    mount_params p = params_nominal();
    assert_int_equal(sizeof ranges / sizeof ranges[0], EFF_COUNT);
    for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++) {
        int id = effects_find(ranges[i].name);
        assert_true(id >= 0);
        const effect_desc *d = &effects_table[id];
        for (int draw = 0; draw < ranges[i].draws; draw++) {
            effect_set hid = effects_none();
            effects_enable(&hid, (effect_id)id);
            char desc[160];
            int w = snprintf(desc, sizeof desc, "%s:", d->name);
            for (int k = 0; k < d->nparams; k++) {
                hid.v[id][k] = draw_v(&g, ranges[i].lo[k], ranges[i].hi[k], d->p[k].log_scale);
                if (id == EFF_STIFFNESS_DRIFT && draw == 1)
                    hid.v[id][k] = -hid.v[id][k]; /* a softening rubber too */
                w += snprintf(desc + w, sizeof desc - (size_t)w, "%s%s=%.5g", k ? "," : "", d->p[k].name,
                              hid.v[id][k]);
            }
            uint64_t seed = rng_u64(&g) % 100000;
            if (draw >= SAN_DRAWS(ranges[i].draws)) /* the draws are made all the same: the next effect's stay */
                continue;
            print_message("hidden %s, noise seed %llu\n", desc, (unsigned long long)seed);
            diag_report r = run_diag(&p, &hid, "full", seed);
            check_named(&r, id, &hid);
        }
    }
}

/* Issue 17: a nominal parameter off, nothing else: `refit` naming it, on
 * every seed, never an effect. */
static void test_misfits_refit(void **state)
{
    (void)state;
    const struct {
        const char *name;
        double factor;
    } cases[] = {{"K_r", 1.2}, {"B_r", 1.3}, {"G_s", 0.75}, {"k_s", 1.3}, {"C1", 1.25}};
    effect_set none = effects_none();
    for (size_t i = 0; i < (SANITIZED ? 2 : sizeof cases / sizeof cases[0]); i++)
        for (uint64_t seed = 1; seed <= (SANITIZED ? 1 : 2); seed++) {
            mount_params p = params_nominal();
            int idx = params_find(cases[i].name);
            params_set(&p, idx, params_get(&p, idx) * cases[i].factor);
            print_message("%s x %.2f, seed %llu\n", cases[i].name, cases[i].factor,
                          (unsigned long long)(seed + 10 * i));
            diag_report r = run_diag(&p, &none, "full", seed + 10 * i);
            assert_int_equal(r.verdict, DIAG_REFIT);
            assert_int_equal(r.neffects, 0);
            int found = 0;
            for (int j = 0; j < r.nrefit; j++)
                if (r.refit_idx[j] == idx) {
                    found = 1;
                    assert_true(fabs(r.refit_val[j] / params_get(&p, idx) - 1) < 0.03);
                }
            assert_true(found);
            assert_true(r.gap_after < DIAG_GAP_CLOSE);
        }
}

static void test_two_effects_both_named(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set hid = effects_none();
    assert_int_equal(effects_parse(&hid, "eddy_lag:tau_e=0.0012", NULL), ML_OK);
    assert_int_equal(effects_parse(&hid, "turbulent_track:R_q=8e-13", NULL), ML_OK);
    print_message("hidden eddy_lag:tau_e=0.0012 and turbulent_track:R_q=8e-13\n");
    diag_report r = run_diag(&p, &hid, "full", 5);
    assert_int_equal(r.verdict, DIAG_EFFECT);
    assert_int_equal(r.neffects, 2);
    int seen = 0;
    for (int j = 0; j < r.neffects; j++) {
        seen |= 1 << r.effects[j].id;
        double truth = r.effects[j].id == EFF_EDDY_LAG ? 0.0012 : 8e-13;
        assert_true(truth >= r.effects[j].ci_lo[0] && truth <= r.effects[j].ci_hi[0]);
    }
    assert_int_equal(seen, (1 << EFF_EDDY_LAG) | (1 << EFF_TURBULENT_TRACK));
    assert_true(r.gap_after < DIAG_GAP_CLOSE);
}

/* Issue 17's triple: all three named, each inside its interval. */
static void test_triple_named(void **state)
{
    (void)state;
    if (SANITIZED)
        skip(); /* the triple's search is left to the default build (the sanitizers check memory) */
    mount_params p = params_nominal();
    effect_set hid = effects_none();
    assert_int_equal(effects_parse(&hid, "sensor_delay:tau_d=0.0002", NULL), ML_OK);
    assert_int_equal(effects_parse(&hid, "turbulent_track:R_q=1e-12", NULL), ML_OK);
    assert_int_equal(effects_parse(&hid, "rubber_viscoelastic:k_m=20,tau_m=0.005", NULL), ML_OK);
    print_message(
        "hidden sensor_delay:tau_d=0.0002, turbulent_track:R_q=1e-12, rubber_viscoelastic:k_m=20,tau_m=0.005\n");
    diag_report r = run_diag(&p, &hid, "full", 17);
    assert_int_equal(r.verdict, DIAG_EFFECT);
    assert_int_equal(r.neffects, 3);
    unsigned seen = 0;
    for (int j = 0; j < r.neffects; j++) {
        int id = r.effects[j].id;
        seen |= 1u << id;
        for (int k = 0; k < effects_table[id].nparams; k++) {
            print_message("  %s.%s = %.5g in [%.5g, %.5g]?\n", effects_table[id].name, effects_table[id].p[k].name,
                          hid.v[id][k], r.effects[j].ci_lo[k], r.effects[j].ci_hi[k]);
            assert_true(inside(&r.effects[j], k, hid.v[id][k]));
        }
    }
    assert_int_equal(seen, hid.on);
    assert_true(r.npath >= 3); /* the path went through one, two, three */
    assert_true(r.gap_after < DIAG_GAP_CLOSE);
}

/* ---- a mechanism outside the catalogue, simulated here ------------------ */

/* physics.md's equations with a quadratic plunger damper -b2*v_s*|v_s| on
 * the plunger (its reaction in F_T), integrated by RK4 at 10 kHz from rest
 * and settled 1.5 s per step (the slowest mode, the track's, decays at
 * 45 1/s): independent of core/sim. */
typedef struct qsim {
    mount_params p;
    double b2, om, xamp, iamp;
} qsim;

static void q_rhs(const qsim *m, double t, const double *z, double *dz, double *ft)
{
    const mount_params *p = &m->p;
    double xe = m->xamp * sin(m->om * t), ve = m->xamp * m->om * cos(m->om * t);
    double fmag = -p->G_s * m->iamp * sin(m->om * t);
    double p1 = z[0], p2 = z[1], q = z[2], xs = z[3], vs = z[4], fq = m->b2 * vs * fabs(vs);
    dz[0] = (-p->A_r * ve + p->A_s * vs - q) / p->C1;
    dz[1] = q / p->C2;
    dz[2] = (p1 - p2 - p->R_i * q) / p->I_i;
    dz[3] = vs;
    dz[4] = (fmag - p->A_s * p1 - p->k_s * xs - p->b_s * vs - fq) / p->m_s;
    if (ft)
        *ft = p->K_r * xe + p->B_r * ve - p->A_r * p1 + p->k_s * xs + p->b_s * vs + fq - fmag;
}

static dataset *outside_session(double b2, uint64_t seed)
{
    synth_plan plan = synth_plan_default();
    synth_noise nz = synth_noise_default();
    rng g;
    rng_seed(&g, seed);
    dataset *d = NULL;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    d->sample_rate_hz = plan.sample_rate_hz;
    double t0 = 0, h = 1e-4;
    for (int i = 0; i < plan.nruns; i++) {
        const synth_run *run = &plan.runs[i];
        ds_run *dr = ds_add_run(d, i + 1, run->test);
        assert_non_null(dr);
        for (int k = 0; k < plan.npoints; k++) {
            double f = plan.f_lo * pow(plan.f_hi / plan.f_lo, (double)k / (plan.npoints - 1));
            f = round(f * 1e6) / 1e6;
            ds_step *st = ds_add_step(dr, k + 1, f, run->bias_a, run->test == TEST_ACTUATOR ? run->osc_a : 0,
                                      run->test == TEST_STIFFNESS ? run->disp_mm : 0);
            assert_non_null(st);
            qsim m = {params_nominal(), b2, 2 * M_PI * f, run->test == TEST_STIFFNESS ? run->disp_mm : 0,
                      run->test == TEST_ACTUATOR ? run->osc_a : 0};
            double z[5] = {0}, k1[5], k2[5], k3[5], k4[5], y[5], t = 0, ft;
            long nset = 15000,
                 nwin = (long)ceil(fmax(plan.window_s, plan.window_cycles / f) * plan.sample_rate_hz);
            long per = (long)lround(1 / (h * plan.sample_rate_hz));
            for (long n = 0; n < nset + nwin * per; n++) {
                q_rhs(&m, t, z, k1, NULL);
                for (int j = 0; j < 5; j++)
                    y[j] = z[j] + 0.5 * h * k1[j];
                q_rhs(&m, t + 0.5 * h, y, k2, NULL);
                for (int j = 0; j < 5; j++)
                    y[j] = z[j] + 0.5 * h * k2[j];
                q_rhs(&m, t + 0.5 * h, y, k3, NULL);
                for (int j = 0; j < 5; j++)
                    y[j] = z[j] + h * k3[j];
                q_rhs(&m, t + h, y, k4, NULL);
                for (int j = 0; j < 5; j++)
                    z[j] += h / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
                t += h;
                long w = n + 1 - nset;
                if (w <= 0 || w % per)
                    continue;
                q_rhs(&m, t, z, k1, &ft);
                double tt = t0 + (double)(w / per - 1) / plan.sample_rate_hz;
                double xe = m.xamp * sin(m.om * t), cur = run->bias_a + m.iamp * sin(m.om * t);
                assert_int_equal(ds_add_sample(d, st, tt, cur + nz.current_a * rng_normal(&g),
                                               xe + nz.disp_mm * rng_normal(&g), ft + nz.force_n * rng_normal(&g),
                                               NULL),
                                 ML_OK);
            }
            t0 += (double)nwin / plan.sample_rate_hz;
        }
    }
    return d;
}

#define OUTSIDE_B2 0.002 /* N*s^2/mm^2: the plunger's loss grows with its speed */

static void test_outside_unexplained(void **state)
{
    (void)state;
    if (SANITIZED)
        skip(); /* tests/e2e_diagnose.sh diagnoses such a session through the sanitized binary */
    for (uint64_t seed = 1; seed <= 1; seed++) { /* a second seed in tests/e2e_diagnose.sh */
        print_message("quadratic plunger damping b2 = %g N*s^2/mm^2 (outside the catalogue), seed %llu\n",
                      OUTSIDE_B2, (unsigned long long)seed);
        dataset *d = outside_session(OUTSIDE_B2, seed);
        diag_report r = diag_of(d);
        ds_free(d);
        for (int i = 0; i < r.nwhere; i++)
            print_message("  remains: %s %g-%g Hz: %s\n", mount_test_name(r.where[i].test), r.where[i].f_lo,
                          r.where[i].f_hi, r.where[i].what);
        assert_int_equal(r.verdict, DIAG_UNEXPLAINED);
        assert_int_equal(r.neffects, 0);
        assert_true(r.gap_before > 3 && r.gap_best > DIAG_GAP_CLOSE && r.gap_best < r.gap_before);
        assert_true(r.nwhere >= 1); /* the residual described */
        assert_non_null(strstr(r.summary, "no refit and no combination"));
        ml_err e = {0};
        assert_int_equal(diagnose_adoptable(&r, &e), ML_EINVAL);
        assert_non_null(strstr(e.msg, "unexplained"));
        char js[16384];
        diagnose_json(&r, js, sizeof js);
        assert_non_null(strstr(js, "\"verdict\": \"unexplained\", \"effects\": [], \"refit\": {}"));
    }
}

/* Thirty times the noise, a small eddy_lag hidden (the bottom of its
 * range): `none`, and the detection limit says why (it is above the hidden
 * value). */
static void test_noisy_none_limit(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set hid = effects_none();
    assert_int_equal(effects_parse(&hid, "eddy_lag:tau_e=0.00001", NULL), ML_OK);
    print_message("eddy_lag:tau_e=1e-5 hidden under thirty times the noise\n");
    diag_report r = run_diag_noise(&p, &hid, "full", 23, 30.0);
    assert_int_equal(r.verdict, DIAG_NONE);
    assert_true(fabs(r.gap_before - 1) < 5 * r.gap_sd);
    int found = 0;
    for (int i = 0; i < r.nlimits; i++)
        if (r.limits[i].id == EFF_EDDY_LAG) {
            found = 1;
            print_message("  eddy_lag detection limit %.3g s (hidden 1e-5)\n", r.limits[i].v);
            assert_true(r.limits[i].shown && !r.limits[i].whole_range && r.limits[i].v > 1e-5 &&
                        r.limits[i].v < 2e-3);
        }
    assert_true(found);
    char js[16384];
    diagnose_json(&r, js, sizeof js);
    assert_non_null(strstr(js, "\"detection_limits\": {"));
}

static void test_unrevealable_not_named(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set hid = effects_none();
    assert_int_equal(effects_parse(&hid, "eddy_lag:tau_e=0.002", NULL), ML_OK);
    print_message("eddy_lag hidden, stiffness runs only\n");
    diag_report r = run_diag(&p, &hid, "stiffness", 9);
    assert_int_not_equal(r.verdict, DIAG_EFFECT);
    assert_int_equal(r.neffects, 0);
}

/* core/fit, the diagnosis's fitter, on an analytic problem: y = a e^{-b t}
 * with unit Gaussian noise (weights 1): the truth inside the 95% intervals,
 * chi2/dof about 1, BIC = chi2 + k ln n; a truth beyond a bound ends on the
 * bound, flagged. */
typedef struct expctx {
    double y[200];
} expctx;

static ml_status exp_resid(const double *x, double *r, void *ctx, ml_err *e)
{
    (void)e;
    const expctx *c = ctx;
    for (int i = 0; i < 200; i++)
        r[i] = c->y[i] - x[0] * exp(-x[1] * i * 0.02);
    return ML_OK;
}

static void test_fit_helper(void **state)
{
    (void)state;
    expctx c;
    rng g;
    rng_seed(&g, 99);
    for (int i = 0; i < 200; i++)
        c.y[i] = 50 * exp(-0.8 * i * 0.02) + rng_normal(&g);
    fit_param p[2] = {{"a", 5, 1, 1000, 1}, {"b", 0.1, 0.01, 10, 0}};
    fit_result fr;
    ml_err e = {0};
    assert_int_equal(fit_run(p, 2, 200, exp_resid, &c, NULL, &fr, &e), ML_OK);
    print_message("fit: a = %.4g [%.4g, %.4g], b = %.4g [%.4g, %.4g], chi2/dof %.3f\n", fr.x[0], fr.ci_lo[0],
                  fr.ci_hi[0], fr.x[1], fr.ci_lo[1], fr.ci_hi[1], fr.redchi2);
    assert_true(50 >= fr.ci_lo[0] && 50 <= fr.ci_hi[0]);
    assert_true(0.8 >= fr.ci_lo[1] && 0.8 <= fr.ci_hi[1]);
    assert_true(fr.ci_hi[1] - fr.ci_lo[1] < 0.2); /* and informative */
    assert_true(fabs(fr.redchi2 - 1) < 0.25);
    assert_true(fabs(fr.bic - (fr.chi2 + 2 * log(200.0))) < 1e-9);
    assert_false(fr.at_bound[0] || fr.at_bound[1]);
    fit_param q[2] = {{"a", 5, 1, 30, 0}, {"b", 0.1, 0.01, 10, 0}}; /* a's truth, 50, out of bounds */
    assert_int_equal(fit_run(q, 2, 200, exp_resid, &c, NULL, &fr, &e), ML_OK);
    assert_true(fr.x[0] <= 30 && fr.x[0] > 29.99 && fr.at_bound[0]);
    fit_param bad[1] = {{"a", 0.5, 1, 30, 0}};
    assert_int_equal(fit_run(bad, 1, 200, exp_resid, &c, NULL, &fr, &e), ML_EINVAL);
}

/* A step whose input is lost (a dropped shaker window) is left out, not
 * allowed to stop the diagnosis of the rest. */
static void test_dead_step_left_out(void **state)
{
    (void)state;
    synth_plan plan;
    ml_err e = {0};
    assert_int_equal(synth_plan_named("actuator", &plan, &e), ML_OK);
    mount_params p = params_nominal();
    effect_set none = effects_none();
    dataset *d = NULL;
    assert_int_equal(synth_session(&p, &none, &plan, NULL, 3, &d, &e), ML_OK);
    ds_step *st = &d->runs[1].steps[4];
    for (size_t k = 0; k < st->n; k++)
        st->current_a[k] = st->bias_a; /* no oscillation recorded */
    diag_data *dd = NULL;
    assert_int_equal(diagnose_prepare(d, &dd, &e), ML_OK);
    assert_int_equal(diagnose_nskipped(dd), 1);
    assert_int_equal(diagnose_nsteps(dd), 6 * 16 - 1);
    diag_report r;
    assert_int_equal(diagnose_run(dd, &p, &none, NULL, &r, &e), ML_OK);
    assert_int_equal(r.verdict, DIAG_NONE);
    assert_int_equal(r.nskipped, 1);
    diagnose_free(dd);
    /* every step dead: refused, saying why */
    for (size_t i = 0; i < d->nruns; i++)
        for (size_t j = 0; j < d->runs[i].nsteps; j++)
            for (size_t k = 0; k < d->runs[i].steps[j].n; k++)
                d->runs[i].steps[j].current_a[k] = 1.0;
    assert_int_equal(diagnose_prepare(d, &dd, &e), ML_EINVAL);
    assert_null(dd);
    assert_non_null(strstr(e.msg, "noise"));
    ds_free(d);
}

static void test_json_contract(void **state)
{
    (void)state;
    diag_report r;
    memset(&r, 0, sizeof r);
    r.verdict = DIAG_EFFECT;
    r.neffects = 1;
    r.effects[0] = (diag_effect){EFF_EDDY_LAG, {0.0015}, {0.00149}, {0.00151}};
    r.nrefit = 1;
    r.refit_idx[0] = params_find("G_s");
    r.refit_val[0] = 6.5;
    r.gap_before = 220.5;
    r.gap_after = 1.01;
    r.nwhere = 1;
    r.where[0] = (diag_where){TEST_ACTUATOR, 35, 80, 0.5, 1.5, "phase \"lag\""};
    r.ncand = 2;
    r.cand[0] = (diag_candidate){
        .id = EFF_EDDY_LAG, .ok = 1, .gap = 1.01, .gap_held = 1.0, .bic = -12.5, .dbic = -40, .pinned = 1};
    r.cand[1] = (diag_candidate){.id = EFF_SENSOR_DELAY, .ok = 1, .gap = INFINITY, .gap_held = 1.0, .bic = 99};
    snprintf(r.summary, sizeof r.summary, "gap 220 -> 1.01");
    char buf[4096];
    int n = diagnose_json(&r, buf, sizeof buf);
    assert_int_equal(n, (int)strlen(buf));
    assert_string_equal(buf,
                        "{\"verdict\": \"effect\", \"effects\": [{\"name\": \"eddy_lag\", \"params\": {\"tau_e\": "
                        "0.0015}, \"ci95\": {\"tau_e\": [0.00149, 0.00151]}}], \"refit\": {\"G_s\": 6.5}, "
                        "\"gap_before\": 220.5, \"gap_after\": 1.01, \"where\": [{\"test\": \"actuator\", "
                        "\"freq_hz\": [35, 80], \"bias_a\": [0.5, 1.5], \"what\": \"phase \\\"lag\\\"\"}], "
                        "\"candidates\": [{\"name\": \"eddy_lag\", \"predictor\": \"closed form\", \"gap\": 1.01, "
                        "\"bic\": -12.5, \"dbic\": -40, "
                        "\"pinned\": true}, {\"name\": \"sensor_delay\", \"predictor\": \"closed form\", \"gap\": "
                        "null, \"bic\": 99, \"dbic\": 0, "
                        "\"pinned\": false}], \"summary\": \"gap 220 -> 1.01\"}");
    char small[16];
    assert_int_equal(diagnose_json(&r, small, sizeof small), n); /* the length it needs */
    assert_int_equal(strlen(small), sizeof small - 1);
    r.verdict = DIAG_NONE; /* effects are listed only for an effect verdict */
    diagnose_json(&r, buf, sizeof buf);
    assert_non_null(strstr(buf, "\"verdict\": \"none\", \"effects\": [], "));
    /* unexplained: no effects, no refit, gap_after the best any model reached */
    r.verdict = DIAG_UNEXPLAINED;
    r.gap_best = 7.5;
    diagnose_json(&r, buf, sizeof buf);
    assert_non_null(strstr(buf,
                           "\"verdict\": \"unexplained\", \"effects\": [], \"refit\": {}, \"gap_before\": 220.5, "
                           "\"gap_after\": 7.5, "));
    assert_non_null(strstr(buf, "\"best\": {\"effects\": [], "));
}

/* --write-outside FILE SEED: the out-of-catalogue session as raw CSV. */
static int write_outside(const char *path, const char *seed)
{
    dataset *d = outside_session(OUTSIDE_B2, strtoull(seed, NULL, 10));
    FILE *f = fopen(path, "w");
    ml_err e = {0};
    int rc = f && rawcsv_write(f, d, &e) == ML_OK ? 0 : 1;
    if (f && fclose(f) != 0)
        rc = 1;
    ds_free(d);
    if (rc)
        fprintf(stderr, "test_diagnose: cannot write %s: %s\n", path, e.msg);
    return rc;
}

/* The steps' predictions on 1 and on 3 threads (more than this machine
 * may have): the same report, byte for byte, for a closed-form effect (the
 * independent simulator's eddy_lag) and for one the time-domain predictor
 * follows from warm start to warm start (dry friction, synthesised). */
static void test_threads_identical(void **state)
{
    (void)state;
    char path[512];
    ml_err e = {0};
    dataset *d[2] = {phasor_testcsv_read_gz(phasor_testcsv_data_path("eddy_lag.csv.gz", path, sizeof path), &e),
                     NULL};
    if (!d[0])
        fail_msg("eddy_lag.csv.gz: %s", e.msg);
    synth_plan plan;
    assert_int_equal(synth_plan_named("full", &plan, &e), ML_OK);
    mount_params p = params_nominal();
    effect_set hid = effects_none();
    assert_int_equal(effects_parse(&hid, "coulomb_friction:F_c=0.03", NULL), ML_OK);
    synth_noise nz = synth_noise_default();
    assert_int_equal(synth_session(&p, &hid, &plan, &nz, 77, &d[1], &e), ML_OK);
    for (int k = 0; k < 2; k++) {
        static char js[2][16384];
        for (int t = 0; t < 2; t++) {
            diag_report r = diag_on(d[k], t ? 3 : 1);
            assert_int_equal(r.verdict, DIAG_EFFECT);
            assert_true(diagnose_json(&r, js[t], sizeof js[t]) > 0);
        }
        print_message("%s: %zu bytes of report on 1 thread and on 3\n", k ? "coulomb_friction 0.03" : "eddy_lag",
                      strlen(js[0]));
        assert_string_equal(js[0], js[1]);
        ds_free(d[k]);
    }
}

/* A step that fails part way through the session: the same error on 1
 * thread and on 3, and every step after it as it was (3 threads predict
 * some of them before the failure is known; 1 never reaches them): the
 * steps' warm starts compared field by field, their work counters among
 * them, and the next evaluations, warm-started from them, to the bit. */
static void test_threads_failure_identical(void **state)
{
    (void)state;
    static const char text[] = "effect trap\n"
                               "param g N range 0 1 start 0.01\n"
                               "param h A range 0 20 start 10\n"
                               "plunger += g / (i_bias - 1.5 + h)\n";
    char path[512];
    ml_err e = {0};
    dataset *d = phasor_testcsv_read_gz(phasor_testcsv_data_path("eddy_lag.csv.gz", path, sizeof path), &e);
    if (!d)
        fail_msg("eddy_lag.csv.gz: %s", e.msg);
    mount_params p = params_nominal();
    diag_data *dd[2] = {NULL, NULL};
    effect_set eff = effects_none();
    ueffs keep = {0};
    int id;
    assert_int_equal(ueffs_add_text(&keep, "trap.eff", text, strlen(text), &eff, &id, &e), ML_OK);
    effects_enable(&eff, id);
    char msg[2][sizeof e.msg];
    for (int t = 0; t < 2; t++) {
        assert_int_equal(diagnose_prepare(d, &dd[t], &e), ML_OK);
        diagnose_set_threads(dd[t], t ? 3 : 1);
        double g;
        eff.v[id][1] = 10; /* every step solved once: each has a warm start */
        assert_int_equal(diagnose_gap(dd[t], &p, &eff, 0, &g, &e), ML_OK);
        eff.v[id][1] = 0; /* 1/0 at the 1.5 A steps */
        ml_err fe = {0};
        assert_int_equal(diagnose_gap(dd[t], &p, &eff, 0, &g, &fe), ML_ENUMERIC);
        snprintf(msg[t], sizeof msg[t], "%s", fe.msg);
    }
    print_message("1 thread: %s\n3 threads: %s\n", msg[0], msg[1]);
    assert_string_equal(msg[0], msg[1]);
    size_t n = dd[0]->n;
    for (size_t i = 0; i < n; i++) {
        const predict_warm *a = &dd[0]->s[i].warm, *b = &dd[1]->s[i].warm;
        assert_int_equal(a->td_valid, b->td_valid);
        assert_int_equal(a->td_nsub, b->td_nsub);
        assert_int_equal(a->td_periods, b->td_periods);
        assert_memory_equal(a->td_z, b->td_z, sizeof a->td_z);
        assert_memory_equal(dd[0]->s[i].pred, dd[1]->s[i].pred, sizeof dd[0]->s[i].pred);
    }
    double gap[2][2];
    for (int t = 0; t < 2; t++) {
        eff.v[id][1] = 10;
        assert_int_equal(diagnose_gap(dd[t], &p, &eff, 0, &gap[t][0], &e), ML_OK);
        eff.v[id][0] = 0.02;
        assert_int_equal(diagnose_gap(dd[t], &p, &eff, 0, &gap[t][1], &e), ML_OK);
        eff.v[id][0] = 0.01;
        diagnose_free(dd[t]);
    }
    print_message("%zu steps' warm starts alike; the gaps after %.17g %.17g | %.17g %.17g\n", n, gap[0][0],
                  gap[0][1], gap[1][0], gap[1][1]);
    assert_memory_equal(gap[0], gap[1], sizeof gap[0]);
    ueffs_free(&keep);
    ds_free(d);
}

int main(int argc, char **argv)
{
    if (argc == 4 && strcmp(argv[1], "--write-outside") == 0)
        return write_outside(argv[2], argv[3]);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_json_contract),
        cmocka_unit_test(test_threads_identical),
        cmocka_unit_test(test_threads_failure_identical),
        cmocka_unit_test(test_dead_step_left_out),
        cmocka_unit_test(test_fit_helper),
        cmocka_unit_test(test_shared_gaps),
        cmocka_unit_test(test_none_without_effect),
        cmocka_unit_test(test_each_effect_named),
        cmocka_unit_test(test_misfits_refit),
        cmocka_unit_test(test_two_effects_both_named),
        cmocka_unit_test(test_triple_named),
        cmocka_unit_test(test_outside_unexplained),
        cmocka_unit_test(test_noisy_none_limit),
        cmocka_unit_test(test_unrevealable_not_named),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
