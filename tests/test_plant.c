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
 * the channel's peak: out[0] current, [1] displacement, [2] force, [3] accel.
 * The run's first sample has index i0 on the session clock (sample i at
 * i/rate): core/sim.c gets clock0_s = (i0 - 1)*dt, as drivers/rig.c gives
 * it, the plant the index of each sample, as firmware/analog_plant.c does. */
static void compare_at(int test, int eff, const sim_ctrl_sos *sos, uint32_t i0, double rel[4])
{
    sim_config c = sim_config_default();
    c.drive.test = (mount_test)test;
    c.drive.bias_a = 1.0;
    c.drive.osc_a = test == TEST_ACTUATOR || test == TEST_PLUNGER ? 0.4 : 0;
    c.drive.disp_mm = test == TEST_STIFFNESS || test == TEST_TUNING ? 0.5 : 0;
    c.drive.force_n = test == TEST_TRANSMISSIBILITY ? 10 : 0;
    c.drive.freq_hz = FREQ;
    c.current_limit_a = 2.6;
    if (eff >= 0)
        effects_enable(&c.eff, (effect_id)eff);
    if (sos)
        c.sos = *sos;
    double dt = 1 / RATE;
    c.clock0_s = ((double)i0 - 1) * dt;
    sim *s = NULL;
    assert_int_equal(sim_new(&s, &c, dt, NULL), ML_OK);
    static plant p;
    plant_init(&p, &c.p, &c.eff, dt, 2.6f);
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
        plant_drive d = {.test = test,
                         .bias_a = 1.0f,
                         .ctrl_a = (float)u,
                         .osc_a = (float)c.drive.osc_a,
                         .amp_mm = (float)c.drive.disp_mm,
                         .force_n = (float)c.drive.force_n,
                         .phase = (float)ph,
                         .dphase = (float)dph,
                         .index = i0 + (uint32_t)k};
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

static void compare(int test, int eff, const sim_ctrl_sos *sos, double rel[4])
{
    compare_at(test, eff, sos, 0, rel);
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

/* Every effect of the catalogue, in the stiffness and the actuator test,
 * at the session's start and 600 s into it (sample 3,000,000 at 5 kHz):
 * there stiffness_drift's default rate (1e-3/s) has moved K_r by 60%, and
 * interference's 50 Hz line is 30,000 cycles along, where a float clock
 * (ulp 6e-5 s) would have lost its phase and a clock one sample off puts
 * it 0.063 rad out (3e-4 of the force's peak). */
static void test_plant_matches_sim_with_each_effect(void **st)
{
    (void)st;
    const uint32_t starts[2] = {0, 3000000};
    for (int e = 0; e < EFF_COUNT; e++)
        for (int t = 0; t < 2; t++)
            for (int c = 0; c < 2; c++) {
                double rel[4];
                compare_at(t, e, NULL, starts[c], rel);
                for (int j = 0; j < 4; j++)
                    if (!(rel[j] < 2e-5)) {
                        print_error("%s, test %d, clock at sample %u, channel %d: relative difference %g\n",
                                    effects_table[e].name, t, (unsigned)starts[c], j, rel[j]);
                        fail();
                    }
            }
}

/* The clock convention itself: the plant one sample off the session clock
 * (index i0 + 1 where core/sim.c is at i0) must show, for interference. */
static void test_plant_clock_is_the_sample_index(void **st)
{
    (void)st;
    double rel[4];
    compare_at(TEST_STIFFNESS, EFF_INTERFERENCE, NULL, 3000000, rel);
    assert_true(rel[2] < 2e-5);
    /* shift only the plant: same sim clock, plant indices one ahead */
    sim_config c = sim_config_default();
    effects_enable(&c.eff, EFF_INTERFERENCE);
    static plant p;
    plant_init(&p, &c.p, &c.eff, 1 / RATE, 0);
    plant_reset(&p, TEST_STIFFNESS);
    plant_drive d = {.test = TEST_STIFFNESS, .bias_a = 1.0f, .index = 3000000};
    plant_sample a, b;
    plant_step(&p, &d, &a);
    plant_init(&p, &c.p, &c.eff, 1 / RATE, 0);
    plant_reset(&p, TEST_STIFFNESS);
    d.index = 3000001;
    plant_step(&p, &d, &b);
    /* at rest, the force channel is the line alone: 0.1*sin(2*pi*50*t), t = 600 s and 600.0002 s */
    assert_true(fabs(a.force_n - 0.1 * sin(2 * M_PI * 50 * 600.0)) < 1e-6);
    assert_true(fabs(b.force_n - 0.1 * sin(2 * M_PI * 50 * 600.0002)) < 1e-6);
    assert_true(fabs(a.force_n - b.force_n) > 1e-3);
}

/* Issue 24: the engine mass on the mount, driven by 10 N of engine force
 * from rest (its slow mode included), every channel and F_e. */
static void test_plant_matches_sim_transmissibility(void **st)
{
    (void)st;
    double rel[4];
    compare(TEST_TRANSMISSIBILITY, -1, NULL, rel);
    for (int j = 0; j < 4; j++)
        if (!(rel[j] < 2e-5)) {
            print_error("transmissibility channel %d: relative difference %g\n", j, rel[j]);
            fail();
        }
    compare(TEST_TRANSMISSIBILITY, EFF_EDDY_LAG, NULL, rel);
    for (int j = 0; j < 4; j++)
        assert_true(rel[j] < 2e-5);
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
        cmocka_unit_test(test_plant_clock_is_the_sample_index),
        cmocka_unit_test(test_plant_matches_sim_with_controller),
        cmocka_unit_test(test_plant_matches_sim_transmissibility),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
