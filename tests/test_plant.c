/*
 * test_plant.c - firmware/plant.c (the emulated board's mount, in float)
 * against core/sim.c (the reference, in double): the same physics, so the
 * same sensor readings to single-precision rounding, in every rig test, with
 * each effect of the catalogue switched on in turn, and with an uploaded
 * controller in the tuning test.  Both start from rest (no warm start).
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/sim.h"
#include "firmware/plant.h"

#define RATE 5000.0
#define FREQ 40.0

/* Worst difference of each channel over the last half of 0.6 s, relative to
 * the channel's peak: out[0] current, [1] displacement, [2] force, [3] accel. */
static void compare(int test, int eff, const sim_ctrl_sos *sos, double rel[4])
{
    sim_config c = sim_config_default();
    c.drive.test = (mount_test)test;
    c.drive.bias_a = 1.0;
    c.drive.osc_a = test == TEST_ACTUATOR || test == TEST_PLUNGER ? 0.4 : 0;
    c.drive.disp_mm = test == TEST_STIFFNESS || test == TEST_TUNING ? 0.5 : 0;
    c.drive.freq_hz = FREQ;
    c.current_limit_a = 2.6;
    if (eff >= 0)
        effects_enable(&c.eff, (effect_id)eff);
    if (sos)
        c.sos = *sos;
    double dt = 1 / RATE;
    sim *s = NULL;
    assert_int_equal(sim_new(&s, &c, dt, NULL), ML_OK);
    static plant p;
    plant_init(&p, &c.p, &c.eff, (float)dt, 2.6f);
    plant_reset(&p, test);
    assert_int_equal(plant_substeps(&p), sim_substeps(s));
    double st[SIM_SOS_MAX][2] = {{0}};
    double dph = 2 * M_PI * FREQ * dt, ph = 0, dmax[4] = {0}, amax[4] = {0};
    int n = (int)(0.6 * RATE);
    for (int k = 0; k < n; k++) {
        double u = 0;
        if (sos) { /* the controller as core/sim.c runs it: on x at the step's start */
            double y = 0.5 * sin(ph) * sos->gain;
            for (int j = 0; j < sos->nsec; j++) {
                double in = y;
                y = sos->b[j][0] * in + st[j][0];
                st[j][0] = sos->b[j][1] * in - sos->a[j][1] * y + st[j][1];
                st[j][1] = sos->b[j][2] * in - sos->a[j][2] * y;
            }
            u = y;
        }
        sim_sample o;
        sim_step(s, &o);
        plant_drive d = {test, 1.0f, (float)u, (float)c.drive.osc_a, (float)c.drive.disp_mm, (float)ph, (float)dph};
        plant_sample q;
        plant_step(&p, &d, &q);
        ph = fmod(ph + dph, 2 * M_PI);
        if (k < n / 2)
            continue;
        double a[4] = {o.current_a, o.disp_mm, o.force_n, o.accel_ms2};
        double b[4] = {q.current_a, q.disp_mm, q.force_n, q.accel_ms2};
        for (int j = 0; j < 4; j++) {
            dmax[j] = fmax(dmax[j], fabs(a[j] - b[j]));
            amax[j] = fmax(amax[j], fabs(a[j]));
        }
    }
    for (int j = 0; j < 4; j++)
        rel[j] = amax[j] > 0 ? dmax[j] / amax[j] : dmax[j];
    sim_free(s);
}

/* Nominal mount, each rig test: agreement to 2e-5 of each channel's peak
 * (measured: a few 1e-7; the sensor noise is ~5e-4 of the force). */
static void test_plant_matches_sim_nominal(void **st)
{
    (void)st;
    for (int t = 0; t < TEST_RIG_COUNT; t++) {
        double rel[4];
        compare(t, -1, NULL, rel);
        for (int j = 0; j < 4; j++)
            if (!(rel[j] < 2e-5)) {
                print_error("test %d channel %d: relative difference %g\n", t, j, rel[j]);
                fail();
            }
    }
}

/* Every effect of the catalogue, in the stiffness and the actuator test. */
static void test_plant_matches_sim_with_each_effect(void **st)
{
    (void)st;
    for (int e = 0; e < EFF_COUNT; e++)
        for (int t = 0; t < 2; t++) {
            double rel[4];
            compare(t, e, NULL, rel);
            for (int j = 0; j < 4; j++)
                if (!(rel[j] < 2e-5)) {
                    print_error("%s, test %d, channel %d: relative difference %g\n", effects_table[e].name, t,
                                j, rel[j]);
                    fail();
                }
        }
}

/* The tuning test with a controller's held output (a lead-lag biquad). */
static void test_plant_matches_sim_with_controller(void **st)
{
    (void)st;
    sim_ctrl_sos so = {.nsec = 1, .gain = 0.2, .b = {{1, -1.8, 0.82}}, .a = {{1, -1.6, 0.65}}};
    double rel[4];
    compare(TEST_TUNING, -1, &so, rel);
    for (int j = 0; j < 4; j++)
        if (!(rel[j] < 2e-5)) {
            print_error("tuning channel %d: relative difference %g\n", j, rel[j]);
            fail();
        }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_plant_matches_sim_nominal),
        cmocka_unit_test(test_plant_matches_sim_with_each_effect),
        cmocka_unit_test(test_plant_matches_sim_with_controller),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
