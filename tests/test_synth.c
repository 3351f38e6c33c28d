/*
 * test_synth.c - synthetic sessions: the plan, the noise, the physics.
 *
 * Scenarios guarded:
 *  - the default plan is exactly the shared data's (9 runs: stiffness at
 *    0.05/0.25/0.5 mm, 1 A; actuator at 0.5/1/1.5 A x 0.2/0.4 A; 16
 *    log-spaced 5..80 Hz; windows of max(0.4 s, 6 cycles) at 1 kHz; time
 *    rising through the file);
 *  - named plans select runs; an unknown name is refused;
 *  - without noise, every step's measured transfer function is the closed
 *    form to 5e-6 (simulation, decimation and window are right);
 *  - with noise, the force residual's RMS is the 0.05 N asked for (to 5%);
 *  - a seed reproduces its samples exactly; another seed differs.
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/mount.h"
#include "core/phasor.h"
#include "core/synth.h"

static dataset *make(const char *plan_name, const char *effect, const synth_noise *nz, uint64_t seed)
{
    synth_plan plan;
    ml_err e = {0};
    assert_int_equal(synth_plan_named(plan_name, &plan, &e), ML_OK);
    effect_set eff = effects_none();
    if (effect)
        assert_int_equal(effects_parse(&eff, effect, &e), ML_OK);
    mount_params p = params_nominal();
    dataset *d = NULL;
    if (synth_session(&p, &eff, &plan, nz, seed, &d, &e) != ML_OK)
        fail_msg("synth: %s", e.msg);
    return d;
}

static void test_default_plan(void **state)
{
    (void)state;
    dataset *d = make("full", NULL, NULL, 1);
    assert_int_equal(d->nruns, 9);
    assert_true(d->sample_rate_hz == 1000);
    const double amps[3] = {0.05, 0.25, 0.5}, bias[3] = {0.5, 1.0, 1.5}, osc[2] = {0.2, 0.4};
    double tlast = -1;
    for (size_t r = 0; r < d->nruns; r++) {
        const ds_run *run = &d->runs[r];
        assert_int_equal(run->run_no, (int)r + 1);
        assert_int_equal(run->nsteps, 16);
        assert_int_equal(run->test, r < 3 ? TEST_STIFFNESS : TEST_ACTUATOR);
        for (size_t i = 0; i < run->nsteps; i++) {
            const ds_step *s = &run->steps[i];
            double f = 5 * pow(16, i / 15.0);
            assert_true(fabs(s->freq_hz - f) < 1e-6);
            if (r < 3) {
                assert_true(s->disp_amp_mm == amps[r] && s->bias_a == 1.0 && s->osc_a == 0);
            } else {
                assert_true(s->bias_a == bias[(r - 3) / 2] && s->osc_a == osc[(r - 3) % 2] && s->disp_amp_mm == 0);
            }
            size_t want = (size_t)ceil(fmax(0.4, 6 / f) * 1000 - 1e-9);
            assert_int_equal(s->n, want);
            for (size_t k = 0; k < s->n; k++) {
                assert_true(s->t[k] > tlast);
                tlast = s->t[k];
            }
        }
    }
    assert_string_equal(ds_get_meta(d, "effects"), "none");
    ds_free(d);
}

static void test_named_plans(void **state)
{
    (void)state;
    synth_plan p;
    ml_err e = {0};
    assert_int_equal(synth_plan_named("stiffness", &p, &e), ML_OK);
    assert_int_equal(p.nruns, 3);
    assert_int_equal(synth_plan_named("actuator", &p, &e), ML_OK);
    assert_int_equal(p.nruns, 6);
    for (int i = 0; i < p.nruns; i++)
        assert_int_equal(p.runs[i].test, TEST_ACTUATOR);
    assert_int_equal(synth_plan_named("tuning", &p, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "tuning"));
}

static void test_noise_free_is_closed_form(void **state)
{
    (void)state;
    synth_noise zero = {0, 0, 0};
    dataset *d = make("full", "eddy_lag:tau_e=0.001", &zero, 1);
    effect_set eff = effects_none();
    effects_parse(&eff, "eddy_lag:tau_e=0.001", NULL);
    mount_params p = params_nominal();
    double worst = 0;
    for (size_t r = 0; r < d->nruns; r++)
        for (size_t i = 0; i < d->runs[r].nsteps; i++) {
            phasor_step ps;
            ml_err e = {0};
            assert_int_equal(phasor_analyse(d, &d->runs[r], &d->runs[r].steps[i], 1, &ps, &e), ML_OK);
            mount_drive dr = {ps.bias_a, ps.in_amp, 0};
            double complex m = mount_response(&p, &eff, d->runs[r].test, I * ps.omega, &dr);
            worst = fmax(worst, cabs(ps.h[0].v - m) / cabs(m));
        }
    print_message("worst relative error, noise-free synthetic vs closed form: %.2e\n", worst);
    assert_true(worst < 5e-6);
    ds_free(d);
}

static void test_noise_level(void **state)
{
    (void)state;
    dataset *d = make("stiffness", NULL, NULL, 7);
    double s2 = 0;
    size_t n = 0;
    for (size_t i = 0; i < d->runs[0].nsteps; i++) {
        phasor_step ps;
        ml_err e = {0};
        assert_int_equal(phasor_analyse(d, &d->runs[0], &d->runs[0].steps[i], 1, &ps, &e), ML_OK);
        s2 += ps.out.sigma * ps.out.sigma * (double)ps.out.n;
        n += ps.out.n;
    }
    double rms = sqrt(s2 / (double)n);
    print_message("force residual RMS %.4f N (asked 0.05)\n", rms);
    assert_true(fabs(rms - 0.05) < 0.0025);
    ds_free(d);
}

static void test_seeds(void **state)
{
    (void)state;
    dataset *a = make("actuator", NULL, NULL, 11), *b = make("actuator", NULL, NULL, 11),
            *c = make("actuator", NULL, NULL, 12);
    const ds_step *sa = &a->runs[2].steps[5], *sb = &b->runs[2].steps[5], *sc = &c->runs[2].steps[5];
    assert_int_equal(sa->n, sb->n);
    assert_memory_equal(sa->force_n, sb->force_n, sa->n * sizeof(double));
    assert_memory_equal(sa->current_a, sb->current_a, sa->n * sizeof(double));
    assert_memory_not_equal(sa->force_n, sc->force_n, sa->n * sizeof(double));
    ds_free(a);
    ds_free(b);
    ds_free(c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_default_plan),
        cmocka_unit_test(test_named_plans),
        cmocka_unit_test(test_noise_free_is_closed_form),
        cmocka_unit_test(test_noise_level),
        cmocka_unit_test(test_seeds),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
