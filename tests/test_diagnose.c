/*
 * test_diagnose.c - the discrepancy workflow on data in which the answer is hidden.
 *
 * Scenarios guarded (sessions synthesised by core/synth with the shared
 * data's plan and noise, effects hidden at parameter values drawn at random
 * from a realistic range, with a fixed draw seed so a failure reproduces;
 * the draws are printed):
 *  - the gap of the nominal model on the shared example data reproduces the
 *    data README's figures (fundamentals only: 1.09, 234, 235) to 3%;
 *  - no effect hidden: verdict `none` on three noise seeds, gap about 1;
 *  - each effect of the catalogue hidden: the verdict names it (and only
 *    it), the hidden values lie inside the reported 95% intervals, and the
 *    gap falls from well above the noise to below DIAG_GAP_CLOSE;
 *  - C1 off by 25%: verdict `refit`, naming C1, its value within 2%;
 *  - two effects hidden together (eddy_lag with turbulent_track): both named;
 *  - a sweep that cannot reveal the effect (stiffness runs only, eddy_lag
 *    hidden): it is not named;
 *  - a step with no input left is left out, a session of such steps refused;
 *  - core/fit (its fitter) recovers an analytic model within its intervals,
 *    stops on a bound the truth lies beyond, refuses a start out of bounds;
 *  - the JSON object has cli.md's keys, in order, and round-trips the numbers.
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
#include "core/rng.h"
#include "core/synth.h"
#include "tests/helpers/phasor_testcsv.h"

/* A realistic range for each effect's parameters (where its signature is
 * plainly visible in the default plan, and the physics stays sane:
 * magnetic_stiffness keeps the plunger stable at 1.5 A). */
static const struct {
    const char *name;
    double lo[2], hi[2];
} ranges[] = {
    {"square_law", {2.0}, {6.0}},
    {"core_saturation", {0.3}, {1.2}},
    {"magnetic_stiffness", {0.5}, {2.5}},
    {"eddy_lag", {3e-4}, {3e-3}},
    {"bottom_out", {0.15}, {0.4}},
    {"turbulent_track", {3e-13}, {3e-12}},
    {"rubber_viscoelastic", {10, 3e-3}, {60, 2e-2}},
    {"fixture_compliance", {2000}, {2e4}},
    {"sensor_delay", {1e-4}, {1e-3}},
};

static diag_report run_diag(const mount_params *ptrue, const effect_set *hidden, const char *plan_name, uint64_t seed)
{
    synth_plan plan;
    ml_err e = {0};
    assert_int_equal(synth_plan_named(plan_name, &plan, &e), ML_OK);
    dataset *d = NULL;
    if (synth_session(ptrue, hidden, &plan, NULL, seed, &d, &e) != ML_OK)
        fail_msg("synth: %s", e.msg);
    diag_data *dd = NULL;
    if (diagnose_prepare(d, &dd, &e) != ML_OK)
        fail_msg("prepare: %s", e.msg);
    mount_params p = params_nominal();
    effect_set none = effects_none();
    diag_report r;
    if (diagnose_run(dd, &p, &none, NULL, &r, &e) != ML_OK)
        fail_msg("diagnose: %s", e.msg);
    diagnose_free(dd);
    ds_free(d);
    print_message("  -> %s: %s\n", diagnose_verdict_name(r.verdict), r.summary);
    return r;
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
    for (uint64_t seed = 101; seed <= 103; seed++) {
        print_message("nothing hidden, seed %llu\n", (unsigned long long)seed);
        diag_report r = run_diag(&p, &none, "full", seed);
        assert_int_equal(r.verdict, DIAG_NONE);
        assert_int_equal(r.neffects, 0);
        assert_true(r.gap_before > 0.8 && r.gap_before < DIAG_GAP_NOISE);
    }
}

static double draw(rng *g, double lo, double hi, int log_scale)
{
    double u = rng_uniform(g);
    return log_scale ? lo * pow(hi / lo, u) : lo + u * (hi - lo);
}

static void test_each_effect_named(void **state)
{
    (void)state;
    rng g;
    rng_seed(&g, 2026);
    mount_params p = params_nominal();
    for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++) {
        int id = effects_find(ranges[i].name);
        assert_true(id >= 0);
        const effect_desc *d = &effects_table[id];
        effect_set hid = effects_none();
        effects_enable(&hid, (effect_id)id);
        char desc[128];
        int w = snprintf(desc, sizeof desc, "%s:", d->name);
        for (int k = 0; k < d->nparams; k++) {
            hid.v[id][k] = draw(&g, ranges[i].lo[k], ranges[i].hi[k], d->p[k].log_scale);
            w += snprintf(desc + w, sizeof desc - (size_t)w, "%s%s=%.4g", k ? "," : "", d->p[k].name, hid.v[id][k]);
        }
        uint64_t seed = rng_u64(&g) % 100000;
        print_message("hidden %s, noise seed %llu\n", desc, (unsigned long long)seed);
        diag_report r = run_diag(&p, &hid, "full", seed);
        assert_int_equal(r.verdict, DIAG_EFFECT);
        assert_int_equal(r.neffects, 1);
        assert_int_equal(r.effects[0].id, id);
        for (int k = 0; k < d->nparams; k++) {
            print_message("  %s = %.4g in [%.4g, %.4g]?\n", d->p[k].name, hid.v[id][k], r.effects[0].ci_lo[k],
                          r.effects[0].ci_hi[k]);
            assert_true(hid.v[id][k] >= r.effects[0].ci_lo[k] && hid.v[id][k] <= r.effects[0].ci_hi[k]);
        }
        assert_true(r.gap_before > 3);
        assert_true(r.gap_after < DIAG_GAP_CLOSE);
    }
}

static void test_refit_names_c1(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    p.C1 *= 1.25;
    effect_set none = effects_none();
    print_message("C1 = %.4g (nominal x 1.25)\n", p.C1);
    diag_report r = run_diag(&p, &none, "full", 77);
    assert_int_equal(r.verdict, DIAG_REFIT);
    int found = 0;
    for (int j = 0; j < r.nrefit; j++)
        if (strcmp(params_table[r.refit_idx[j]].name, "C1") == 0) {
            found = 1;
            assert_true(fabs(r.refit_val[j] / p.C1 - 1) < 0.02);
        }
    assert_true(found);
    assert_true(r.gap_before > 10 && r.gap_after < DIAG_GAP_CLOSE);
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
    r.cand[0] = (diag_candidate){EFF_EDDY_LAG, 1, 1.01, 1.0, -12.5, {0}};
    r.cand[1] = (diag_candidate){EFF_SENSOR_DELAY, 1, INFINITY, 1.0, 99, {0}};
    char buf[4096];
    int n = diagnose_json(&r, buf, sizeof buf);
    assert_int_equal(n, (int)strlen(buf));
    assert_string_equal(buf, "{\"verdict\": \"effect\", \"effects\": [{\"name\": \"eddy_lag\", \"params\": {\"tau_e\": "
                             "0.0015}, \"ci95\": {\"tau_e\": [0.00149, 0.00151]}}], \"refit\": {\"G_s\": 6.5}, "
                             "\"gap_before\": 220.5, \"gap_after\": 1.01, \"where\": [{\"test\": \"actuator\", "
                             "\"freq_hz\": [35, 80], \"bias_a\": [0.5, 1.5], \"what\": \"phase \\\"lag\\\"\"}], "
                             "\"candidates\": [{\"name\": \"eddy_lag\", \"gap\": 1.01, \"bic\": -12.5}, {\"name\": "
                             "\"sensor_delay\", \"gap\": null, \"bic\": 99}]}");
    char small[16];
    assert_int_equal(diagnose_json(&r, small, sizeof small), n); /* the length it needs */
    assert_int_equal(strlen(small), sizeof small - 1);
    r.verdict = DIAG_NONE; /* effects are listed only for an effect verdict */
    diagnose_json(&r, buf, sizeof buf);
    assert_non_null(strstr(buf, "\"verdict\": \"none\", \"effects\": [], "));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_json_contract),
        cmocka_unit_test(test_dead_step_left_out),
        cmocka_unit_test(test_fit_helper),
        cmocka_unit_test(test_shared_gaps),
        cmocka_unit_test(test_none_without_effect),
        cmocka_unit_test(test_each_effect_named),
        cmocka_unit_test(test_refit_names_c1),
        cmocka_unit_test(test_two_effects_both_named),
        cmocka_unit_test(test_unrevealable_not_named),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
