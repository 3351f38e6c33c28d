/*
 * test_nextexp.c - the next experiment (core/nextexp.h) closed in-process:
 * a session synthesised with an effect hidden (core/synth), its diagnosis,
 * the proposal, the proposal's steps synthesised from the same truth with
 * fresh noise and appended to the session's data, the diagnosis again.
 *
 * Scenarios guarded:
 *  - a short actuator sweep (4 steps, 5 to 12 Hz) hiding sensor_delay or
 *    eddy_lag: verdict `ambiguous` listing both (adoption refused); the
 *    proposal separates them in both directions; after it the diagnosis names
 *    the hidden one, over three seeds each;
 *  - an effect named but loosely pinned (a short low-frequency actuator
 *    sweep hiding eddy_lag): over five seeds, the 95% interval the proposal
 *    expects agrees with the one the diagnosis reports after it within a
 *    factor of two (widths), and is narrower than before;
 *  - verdict `none` with eddy_lag hidden below its detection limit (a
 *    stiffness-only session: it cannot show there): the proposal for it
 *    lowers the limit below the hidden value; after it eddy_lag is named
 *    with tau_e within 25%;
 *  - a property over many random sessions, verdicts and budgets: every
 *    proposed step passes the interlocks, the script parses, its rig time
 *    is the proposal's and within the budget, detection limits never rise;
 *  - refusals: a budget too small for one step, --for interference or an
 *    effect already in the model, an unexplained verdict with nothing close.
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
#include "core/nextexp.h"
#include "core/rng.h"
#include "core/script.h"
#include "core/synth.h"

/* A plan of one run. */
static synth_plan one_run(mount_test t, double bias, double osc, double amp, double f_lo, double f_hi, int n)
{
    synth_plan p = synth_plan_default();
    p.nruns = 1;
    memset(&p.runs[0], 0, sizeof p.runs[0]);
    p.runs[0].test = t;
    p.runs[0].bias_a = bias;
    p.runs[0].osc_a = osc;
    p.runs[0].disp_mm = amp;
    p.npoints = n;
    p.f_lo = f_lo;
    p.f_hi = f_hi;
    return p;
}

static dataset *session(const effect_set *hidden, const synth_plan *plan, uint64_t seed)
{
    mount_params p = params_nominal();
    dataset *d = NULL;
    ml_err e = {0};
    if (synth_session(&p, hidden, plan, NULL, seed, &d, &e) != ML_OK)
        fail_msg("synth: %s", e.msg);
    return d;
}

/* Append run r of src to d as run run_no, its time shifted by dt. */
static void copy_run(dataset *d, const ds_run *r, int run_no, double dt)
{
    ds_run *o = ds_add_run(d, run_no, r->test);
    assert_non_null(o);
    for (size_t i = 0; i < r->nsteps; i++) {
        const ds_step *s = &r->steps[i];
        ds_step *q = ds_add_step(o, s->step_no, s->freq_hz, s->bias_a, s->osc_a, s->disp_amp_mm);
        assert_non_null(q);
        for (size_t m = 0; m < s->n; m++)
            assert_int_equal(
                ds_add_sample(d, q, s->t[m] + dt, s->current_a[m], s->disp_mm[m], s->force_n[m], NULL), ML_OK);
    }
}

static double last_t(const dataset *d)
{
    double t = 0;
    for (size_t i = 0; i < d->nruns; i++)
        for (size_t k = 0; k < d->runs[i].nsteps; k++)
            if (d->runs[i].steps[k].n)
                t = fmax(t, d->runs[i].steps[k].t[d->runs[i].steps[k].n - 1]);
    return t;
}

/* The session grown by the proposal's steps, each synthesised from the
 * same truth with its own window and fresh noise. */
static dataset *grow(const dataset *d0, const nx_plan *pl, const effect_set *hidden, uint64_t seed)
{
    dataset *d = NULL;
    ml_err e = {0};
    assert_int_equal(ds_new(&d, &e), ML_OK);
    d->sample_rate_hz = d0->sample_rate_hz;
    int run = 0;
    for (size_t i = 0; i < d0->nruns; i++)
        copy_run(d, &d0->runs[i], ++run, 0);
    for (int k = 0; k < pl->nsteps; k++) {
        const nx_step *s = &pl->step[k];
        synth_plan p = one_run(s->test, s->bias_a, s->osc_a, s->amp_mm, s->freq_hz, s->freq_hz, 1);
        p.window_s = s->window_s;
        p.window_cycles = 1;
        dataset *one = session(hidden, &p, seed * 1000 + (uint64_t)k);
        copy_run(d, &one->runs[0], ++run, last_t(d) + 1);
        ds_free(one);
    }
    return d;
}

typedef struct diag {
    diag_data *dd;
    diag_report r;
} diag;

static diag *diagnose(const dataset *d)
{
    diag *g = calloc(1, sizeof *g);
    assert_non_null(g);
    ml_err e = {0};
    mount_params p = params_nominal();
    effect_set none = effects_none();
    if (diagnose_prepare(d, &g->dd, &e) != ML_OK || diagnose_run(g->dd, &p, &none, NULL, &g->r, &e) != ML_OK)
        fail_msg("diagnose: %s", e.msg);
    print_message("  -> %s: %.300s\n", diagnose_verdict_name(g->r.verdict), g->r.summary);
    return g;
}

static void diag_free(diag *g)
{
    diagnose_free(g->dd);
    free(g);
}

static nx_plan *propose(diag *g, double budget, int for_id)
{
    nx_plan *pl = calloc(1, sizeof *pl);
    assert_non_null(pl);
    nx_opts o = {budget, for_id, NULL};
    ml_err e = {0};
    if (nextexp_design(g->dd, &g->r, &o, pl, &e) != ML_OK)
        fail_msg("design: %s", e.msg);
    print_message("  proposal: %s\n", pl->summary);
    return pl;
}

static effect_set hide(const char *spec)
{
    effect_set h = effects_none();
    ml_err e = {0};
    if (effects_parse(&h, spec, &e) != ML_OK)
        fail_msg("%s: %s", spec, e.msg);
    return h;
}

static int names_only(const diag_report *r, effect_id id)
{
    return r->verdict == DIAG_EFFECT && r->neffects == 1 && r->effects[0].id == id;
}

/* ---- ambiguous, then told apart ---------------------------------------- */

static void test_ambiguous_told_apart(void **state)
{
    (void)state;
    const char *spec[2] = {"sensor_delay:tau_d=0.0005", "eddy_lag:tau_e=0.0005"};
    effect_id id[2] = {EFF_SENSOR_DELAY, EFF_EDDY_LAG};
    for (int h = 0; h < 2; h++)
        for (uint64_t seed = 1; seed <= 3; seed++) {
            effect_set hidden = hide(spec[h]);
            synth_plan p = one_run(TEST_ACTUATOR, 1.0, 0.2, 0, 5, 12, 4);
            dataset *d = session(&hidden, &p, 100 + seed);
            diag *g = diagnose(d);
            assert_int_equal(g->r.verdict, DIAG_AMBIGUOUS);
            assert_true(g->r.nalt >= 2);
            unsigned m = 0;
            for (int a = 0; a < g->r.nalt; a++)
                m |= g->r.alt[a].mask;
            assert_true(m >> EFF_SENSOR_DELAY & 1u);
            assert_true(m >> EFF_EDDY_LAG & 1u);
            assert_true(g->r.separate[0] != 0);
            ml_err ae = {0};
            assert_int_equal(diagnose_adoptable(&g->r, &ae), ML_EINVAL);
            assert_non_null(strstr(ae.msg, "ambiguous"));
            nx_plan *pl = propose(g, 0, -1);
            assert_int_equal(pl->goal, NX_SEPARATE);
            assert_true(pl->dchi2_after_ab >= 3 * DIAG_DBIC);
            assert_true(pl->dchi2_after_ba >= 3 * DIAG_DBIC);
            dataset *d2 = grow(d, pl, &hidden, seed);
            diag *g2 = diagnose(d2);
            assert_true(names_only(&g2->r, id[h]));
            diag_free(g2);
            ds_free(d2);
            free(pl);
            diag_free(g);
            ds_free(d);
        }
}

/* ---- loosely pinned: the interval expected and reported ---------------- */

static void test_pin_expected_interval(void **state)
{
    (void)state;
    int agree = 0, n = 0;
    for (uint64_t seed = 1; seed <= 5; seed++) {
        effect_set hidden = hide("eddy_lag:tau_e=0.0006");
        synth_plan p = one_run(TEST_ACTUATOR, 1.0, 0.2, 0, 5, 60, 8);
        dataset *d = session(&hidden, &p, 200 + seed);
        diag *g = diagnose(d);
        assert_true(names_only(&g->r, EFF_EDDY_LAG));
        nx_plan *pl = propose(g, 20, -1);
        assert_int_equal(pl->goal, NX_PIN);
        assert_true(pl->npin >= 1);
        const nx_pin *pn = &pl->pin[0];
        assert_int_equal(pn->effect, EFF_EDDY_LAG);
        double w_now = pn->hi_now - pn->lo_now, w_exp = pn->hi_after - pn->lo_after;
        assert_true(w_exp < w_now);
        dataset *d2 = grow(d, pl, &hidden, seed);
        diag *g2 = diagnose(d2);
        assert_true(names_only(&g2->r, EFF_EDDY_LAG));
        double w_after = g2->r.effects[0].ci_hi[0] - g2->r.effects[0].ci_lo[0];
        double ratio = w_exp / w_after;
        print_message("  seed %d: 95%% width now %.3g, expected %.3g, after %.3g (ratio %.2f)\n", (int)seed, w_now,
                      w_exp, w_after, ratio);
        n++;
        agree += ratio >= 0.5 && ratio <= 2;
        diag_free(g2);
        ds_free(d2);
        free(pl);
        diag_free(g);
        ds_free(d);
    }
    assert_int_equal(agree, n);
}

/* ---- none, below the limit, then found ------------------------------- */

static void test_detect_then_named(void **state)
{
    (void)state;
    for (uint64_t seed = 1; seed <= 2; seed++) {
        const double tau = 4e-4;
        effect_set hidden = hide("eddy_lag:tau_e=0.0004");
        synth_plan p = one_run(TEST_STIFFNESS, 1.0, 0, 0.25, 5, 80, 8);
        dataset *d = session(&hidden, &p, 300 + seed);
        diag *g = diagnose(d);
        assert_int_equal(g->r.verdict, DIAG_NONE);
        nx_plan *pl = propose(g, 30, EFF_EDDY_LAG);
        assert_int_equal(pl->goal, NX_DETECT);
        assert_int_equal(pl->nlim, 1);
        assert_int_equal(pl->lim[0].id, EFF_EDDY_LAG);
        assert_false(pl->lim[0].shown_before); /* a stiffness test cannot show it */
        assert_true(pl->lim[0].shown_after);
        assert_true(pl->lim[0].after < tau);
        assert_true(pl->seconds <= 30);
        dataset *d2 = grow(d, pl, &hidden, seed);
        diag *g2 = diagnose(d2);
        assert_true(names_only(&g2->r, EFF_EDDY_LAG));
        assert_true(fabs(g2->r.effects[0].v[0] / tau - 1) <= 0.25);
        diag_free(g2);
        ds_free(d2);
        free(pl);
        diag_free(g);
        ds_free(d);
    }
}

/* ---- every proposal inside the interlocks and the budget ------------- */

static void check_plan(const nx_plan *pl, const diag_report *r, double budget)
{
    sweep_interlock il = sweep_interlock_default();
    double sum = 0;
    assert_true(pl->nsteps >= 1);
    for (int i = 0; i < pl->nsteps; i++) {
        const nx_step *s = &pl->step[i];
        ml_err e = {0};
        double dyn = s->test == TEST_ACTUATOR ? s->osc_a : 0;
        if (sweep_interlock_check(&il, s->bias_a, dyn, s->amp_mm, s->freq_hz, &e) != ML_OK)
            fail_msg("step %d: %s", i, e.msg);
        assert_true(s->test == TEST_STIFFNESS || s->test == TEST_ACTUATOR);
        assert_true(s->window_s * s->freq_hz >= 6 - 1e-9);
        sum += s->seconds;
    }
    assert_true(sum <= budget + 1e-9);
    assert_true(fabs(sum - pl->seconds) < 1e-9);
    int n = nextexp_script(pl, r, NULL, 0);
    char *text = malloc((size_t)n + 1);
    assert_non_null(text);
    nextexp_script(pl, r, text, (size_t)n + 1);
    sweep_settings s0 = sweep_settings_default(&il);
    sweep_program prog = {0};
    ml_err e = {0};
    if (script_parse(text, "design", &s0, &il, &prog, NULL, &e) != ML_OK)
        fail_msg("the script does not parse: %s\n%s", e.msg, text);
    assert_int_equal(sweep_program_steps(&prog), pl->nsteps);
    double dur = sweep_program_duration(&prog, &s0);
    assert_true(dur <= budget + 1e-9);
    assert_true(fabs(dur - pl->seconds) < 1e-9 * fmax(1, dur));
    sweep_program_free(&prog);
    free(text);
}

static void test_property_interlocks_budget(void **state)
{
    (void)state;
    static const char *specs[] = {"",
                                  "eddy_lag:tau_e=0.0008",
                                  "sensor_delay:tau_d=0.0003",
                                  "magnetic_stiffness:k_mag=1.2",
                                  "fixture_compliance:k_f=5000",
                                  "turbulent_track:R_q=1e-12",
                                  "core_saturation:i_sat=0.6",
                                  "bottom_out:x_gap=0.3"};
    rng r;
    rng_seed(&r, 77);
    int n = 0;
    for (int k = 0; k < 16; k++) {
        effect_set hidden = specs[k % 8][0] ? hide(specs[k % 8]) : effects_none();
        int test = (int)(rng_uniform(&r) * 2);
        synth_plan p =
            test ? one_run(TEST_ACTUATOR, 0.5 + rng_uniform(&r), 0.2, 0, 5, 60, 5)
                 : one_run(TEST_STIFFNESS, 0.5 + rng_uniform(&r), 0, 0.1 + 0.4 * rng_uniform(&r), 5, 60, 5);
        dataset *d = session(&hidden, &p, 400 + (uint64_t)k);
        diag *g = diagnose(d);
        double budget = 1 + 150 * rng_uniform(&r) * rng_uniform(&r);
        nx_goal goal;
        ml_err e = {0};
        if (nextexp_goal(&g->r, &goal, &e) != ML_OK) { /* unexplained with nothing close */
            diag_free(g);
            ds_free(d);
            continue;
        }
        nx_plan *pl = calloc(1, sizeof *pl);
        nx_opts o = {budget, -1, NULL};
        ml_status st = nextexp_design(g->dd, &g->r, &o, pl, &e);
        print_message("  session %d (%s, %s): budget %.1f s: %s\n", k, specs[k % 8][0] ? specs[k % 8] : "nothing",
                      diagnose_verdict_name(g->r.verdict), budget, st == ML_OK ? pl->summary : e.msg);
        if (st == ML_OK) {
            check_plan(pl, &g->r, budget);
            for (int i = 0; i < pl->nlim; i++) { /* more data never raises a limit */
                const nx_limit *L = &pl->lim[i];
                if (L->shown_before) {
                    assert_true(L->shown_after);
                    assert_true(L->below ? L->after >= L->before * (1 - 1e-9)
                                         : L->after <= L->before * (1 + 1e-9));
                }
            }
            n++;
        } else {
            assert_int_equal(st, ML_EINVAL); /* a refusal, said */
            assert_true(e.msg[0] != 0);
        }
        free(pl);
        diag_free(g);
        ds_free(d);
    }
    assert_true(n >= 12);
}

/* ---- refusals ----------------------------------------------------------- */

static void test_refusals(void **state)
{
    (void)state;
    effect_set none = effects_none();
    synth_plan p = one_run(TEST_STIFFNESS, 1.0, 0, 0.25, 5, 60, 5);
    dataset *d = session(&none, &p, 500);
    diag *g = diagnose(d);
    nx_plan *pl = calloc(1, sizeof *pl);
    ml_err e = {0};
    nx_opts o = {0.5, -1, NULL};
    assert_int_equal(nextexp_design(g->dd, &g->r, &o, pl, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "too small for one step"));
    nx_opts o2 = {60, EFF_INTERFERENCE, NULL};
    assert_int_equal(nextexp_design(g->dd, &g->r, &o2, pl, &e), ML_EINVAL);
    nx_opts o3 = {60, EFF_ALL + 3, NULL};
    assert_int_equal(nextexp_design(g->dd, &g->r, &o3, pl, &e), ML_EINVAL);
    diag_report u = g->r; /* unexplained and nothing close: nothing to test */
    u.verdict = DIAG_UNEXPLAINED;
    u.nalt = 0;
    nx_goal goal;
    assert_int_equal(nextexp_goal(&u, &goal, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "effect file"));
    free(pl);
    diag_free(g);
    ds_free(d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_refusals),
        cmocka_unit_test(test_property_interlocks_budget),
        cmocka_unit_test(test_ambiguous_told_apart),
        cmocka_unit_test(test_pin_expected_interval),
        cmocka_unit_test(test_detect_then_named),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
