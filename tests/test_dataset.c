/*
 * test_dataset.c - the in-memory session shape of core/dataset.c.
 *
 * Guards: samples appended across many reallocations keep their values and
 * order in every channel; extra channels grow with the others; metadata is
 * set, replaced and bounded; totals count what was added.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <string.h>

#include "core/dataset.h"

/* Scenario: 10000 samples into one step (many doublings) in two runs; every
 * value read back exactly, pointers of earlier runs still usable. */
static void test_append_and_read_back(void **state)
{
    (void)state;
    dataset *d;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    d->nextra = 1;
    strcpy(d->extra_name[0], "accel_ms2");
    ds_run *r = ds_add_run(d, 1, TEST_STIFFNESS);
    assert_non_null(r);
    ds_step *s = ds_add_step(r, 1, 5.0, 1.0, 0.0, 0.05);
    assert_non_null(s);
    for (int i = 0; i < 10000; i++) {
        double x = 0.5 * i;
        assert_int_equal(ds_add_sample(d, s, 1e-3 * i, 1.0 + x, -x, 2 * x, &x), ML_OK);
    }
    ds_step *s2 = ds_add_step(r, 2, 6.0, 1.0, 0.0, 0.05);
    assert_non_null(s2);
    double x = 9;
    assert_int_equal(ds_add_sample(d, s2, 10.0, 1, 2, 3, &x), ML_OK);
    for (int k = 2; k <= 20; k++) /* forces the runs array to move */
        assert_non_null(ds_add_run(d, k, TEST_ACTUATOR));

    const ds_step *a = &d->runs[0].steps[0];
    assert_int_equal(a->n, 10000);
    for (int i = 0; i < 10000; i++) {
        double v = 0.5 * i;
        assert_true(a->t[i] == 1e-3 * i);
        assert_true(a->current_a[i] == 1.0 + v);
        assert_true(a->disp_mm[i] == -v);
        assert_true(a->force_n[i] == 2 * v);
        assert_true(a->extra[0][i] == v);
    }
    assert_int_equal(d->runs[0].steps[1].step_no, 2);
    assert_true(d->runs[0].steps[1].freq_hz == 6.0);
    assert_int_equal(d->nruns, 20);
    assert_int_equal(d->runs[19].test, TEST_ACTUATOR);
    assert_int_equal(ds_count_steps(d), 2);
    assert_int_equal(ds_count_samples(d), 10001);
    ds_free(d);
}

/* Scenario: a caller forgets the extra values of a dataset that declares
 * extra channels; the sample is refused instead of reading NULL. */
static void test_extra_required(void **state)
{
    (void)state;
    dataset *d;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    d->nextra = 1;
    ds_step *s = ds_add_step(ds_add_run(d, 1, TEST_STIFFNESS), 1, 5, 1, 0, 0.05);
    assert_int_equal(ds_add_sample(d, s, 0, 1, 2, 3, NULL), ML_EINVAL);
    assert_int_equal(s->n, 0);
    ds_free(d);
}

/* Scenario: metadata replaced keeps one entry; over-long keys and more
 * than DS_MAX_META keys are refused. */
static void test_meta(void **state)
{
    (void)state;
    dataset *d;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    assert_int_equal(ds_set_meta(d, "sample_rate_hz", "1000"), ML_OK);
    assert_int_equal(ds_set_meta(d, "sample_rate_hz", "2000"), ML_OK);
    assert_int_equal(d->nmeta, 1);
    assert_string_equal(ds_get_meta(d, "sample_rate_hz"), "2000");
    assert_null(ds_get_meta(d, "rig"));
    char key[DS_NAME_LEN + 1];
    memset(key, 'k', DS_NAME_LEN);
    key[DS_NAME_LEN] = 0;
    assert_int_equal(ds_set_meta(d, key, "x"), ML_EINVAL);
    for (int k = 1; k < DS_MAX_META; k++) {
        char kk[16];
        snprintf(kk, sizeof kk, "k%d", k);
        assert_int_equal(ds_set_meta(d, kk, "v"), ML_OK);
    }
    assert_int_equal(ds_set_meta(d, "one_too_many", "v"), ML_ERANGE);
    ds_free(d);
    ds_free(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_append_and_read_back),
        cmocka_unit_test(test_extra_required),
        cmocka_unit_test(test_meta),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
