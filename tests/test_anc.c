/*
 * test_anc.c - the narrowband filtered-x LMS of core/anc.c against a plant
 * whose answer is known: F_T = Re((D + S W) e^{j theta}) (a static secondary
 * path S, a disturbance D), so W must go to -D/S.
 *
 * Guards (issue 24): with the true path the error's envelope falls as
 * e^{-t/tau} after the priming (30 dB in about 3.5 tau); with the estimate
 * 60 degrees wrong it still converges, at about half the rate; 120 degrees
 * wrong it stops itself and says why; an optimum beyond the interlocks' disc
 * is held on the disc, never beyond, and says it is saturated; bad
 * configurations are refused.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <complex.h>
#include <math.h>
#include <stdio.h>

#include "core/anc.h"

#define FS 10000.0
#define F 20.0

typedef struct run_out {
    double t_30db; /* s from the start to the first CONVERGED, or -1 */
    double w_max_seen;
    anc_state final;
    anc_why why;
    double w_re, w_im;
} run_out;

/* D = 1 + 0.3j N, S = -3 + 2j N/A: W_opt = -D/S, |W_opt| = 0.29 A. */
static run_out run(double skew_deg, double w_max, double d_scale, double seconds)
{
    const double s_re = -3, s_im = 2, d_re = 1.0 * d_scale, d_im = 0.3 * d_scale;
    double k = skew_deg * M_PI / 180;
    anc_config c = {FS, 0.2, s_re * cos(k) - s_im * sin(k), s_re * sin(k) + s_im * cos(k), w_max, 3, 1};
    anc a;
    assert_int_equal(anc_init(&a, &c), 0);
    anc_start(&a);
    run_out r = {-1, 0, ANC_OFF, ANC_WHY_NONE, 0, 0};
    double th = 0;
    for (long n = 0; n < (long)(seconds * FS); n++) {
        double cs = cos(th), sn = sin(th);
        double u = anc_output(&a, cs, sn);
        double pr = d_re + s_re * a.w_re - s_im * a.w_im, pi = d_im + s_re * a.w_im + s_im * a.w_re;
        double ft = pr * cs - pi * sn + 5; /* with a static preload the envelope must ignore */
        (void)u;
        anc_update(&a, ft, cs, sn);
        r.w_max_seen = fmax(r.w_max_seen, hypot(a.w_re, a.w_im));
        if (r.t_30db < 0 && a.state == ANC_CONVERGED)
            r.t_30db = n / FS;
        th = fmod(th + 2 * M_PI * F / FS, 2 * M_PI);
    }
    r.final = a.state;
    r.why = a.why;
    r.w_re = a.w_re;
    r.w_im = a.w_im;
    return r;
}

static void test_true_path_converges_at_its_rate(void **st)
{
    (void)st;
    run_out r = run(0, 0.9, 1, 4);
    fprintf(stderr, "# true path: -30 dB at %.3f s\n", r.t_30db);
    assert_int_equal(r.final, ANC_CONVERGED);
    /* priming 0.5 s, then 3.45 tau = 0.69 s; the envelope's own lag (two 0.1 s poles) on top */
    assert_true(r.t_30db > 0.5 + 0.6 && r.t_30db < 0.5 + 1.2);
    /* W is the optimum -D/S (to the ripple that the preload's running mean leaves at 4 s) */
    double complex w = r.w_re + I * r.w_im, want = -(1.0 + 0.3 * I) / (-3.0 + 2.0 * I);
    fprintf(stderr, "# W %.6f%+.6fj, -D/S %.6f%+.6fj\n", creal(w), cimag(w), creal(want), cimag(want));
    assert_true(cabs(w - want) < 5e-3 * cabs(want)); /* the preload filter's last 2% ripples W by ~1e-3 */
}

static void test_sixty_degrees_wrong_still_converges(void **st)
{
    (void)st;
    run_out r0 = run(0, 0.9, 1, 4), r = run(60, 0.9, 1, 6);
    fprintf(stderr, "# 60 degrees wrong: -30 dB at %.3f s (true path %.3f s)\n", r.t_30db, r0.t_30db);
    assert_int_equal(r.final, ANC_CONVERGED);
    assert_true(r.t_30db > r0.t_30db); /* cos 60 = 0.5: slower */
    assert_true(r.t_30db < 0.5 + 2 * (r0.t_30db - 0.5) + 0.3);
}

static void test_wrong_beyond_ninety_stops_itself(void **st)
{
    (void)st;
    run_out r = run(120, 0.9, 1, 6);
    fprintf(stderr, "# 120 degrees wrong: %s (%s), |W| at most %.3f A\n", anc_state_name(r.final),
            anc_why_name(r.why), r.w_max_seen);
    assert_int_equal(r.final, ANC_DIVERGED);
    assert_true(r.why == ANC_WHY_GREW || r.why == ANC_WHY_PINNED);
    assert_true(r.w_re == 0 && r.w_im == 0);  /* output 0 once stopped */
    assert_true(r.w_max_seen <= 0.9 + 1e-12); /* never beyond the disc meanwhile */
}

static void test_optimum_beyond_the_limit_saturates(void **st)
{
    (void)st;
    /* |W_opt| = 0.29 x 5 = 1.45 A against a 0.5 A disc */
    run_out r = run(0, 0.5, 5, 5);
    fprintf(stderr, "# optimum 1.45 A, limit 0.5 A: %s, |W| at most %.6f A\n", anc_state_name(r.final),
            r.w_max_seen);
    assert_int_equal(r.final, ANC_SATURATED);
    assert_true(r.w_max_seen <= 0.5 + 1e-12);
    assert_true(fabs(hypot(r.w_re, r.w_im) - 0.5) < 1e-9);
}

static void test_bad_config_refused(void **st)
{
    (void)st;
    anc a;
    anc_config good = {FS, 0.2, -3, 2, 0.9, 3, 1}, c;
    assert_int_equal(anc_init(&a, &good), 0);
    c = good, c.tau_s = 0;
    assert_int_equal(anc_init(&a, &c), -1);
    c = good, c.s_re = c.s_im = 0;
    assert_int_equal(anc_init(&a, &c), -1);
    c = good, c.w_max_a = -1;
    assert_int_equal(anc_init(&a, &c), -1);
    c = good, c.diverge_ratio = 1;
    assert_int_equal(anc_init(&a, &c), -1);
    assert_int_equal(a.state, ANC_OFF);
    assert_true(anc_output(&a, 1, 0) == 0);
    assert_string_equal(anc_state_name(ANC_SATURATED), "saturated");
    assert_string_equal(anc_why_name(ANC_WHY_PINNED), "pinned");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_true_path_converges_at_its_rate),
        cmocka_unit_test(test_sixty_degrees_wrong_still_converges),
        cmocka_unit_test(test_wrong_beyond_ninety_stops_itself),
        cmocka_unit_test(test_optimum_beyond_the_limit_saturates),
        cmocka_unit_test(test_bad_config_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
