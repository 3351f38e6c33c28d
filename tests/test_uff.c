/*
 * test_uff.c - dataset 58 as the published description lays it out.
 *
 * Guards: Fortran's Ew.d edit descriptor (mantissa 0.ddd, rounding that
 * carries into the exponent, three-digit exponents without the E, zero,
 * negative values, asterisks for what cannot be written), and the records
 * of one FRF checked column by column against lines worked out by hand from
 * the format strings (2(I5,I10),2(1X,10A1,I10,I4); 3I10,3E13.5;
 * I10,3I5,2(1X,20A1); E13.5,2E20.12), never wider than 80 columns;
 * refusals of an empty or non-finite function.
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "ui/uff.h"

static void expect_e(double v, int w, int d, const char *want)
{
    char buf[64];
    uff_fortran_e(v, w, d, buf);
    assert_string_equal(buf, want);
    assert_int_equal((int)strlen(buf), w);
}

static void test_fortran_e(void **state)
{
    (void)state;
    expect_e(12.3456, 13, 5, "  0.12346E+02");
    expect_e(0.0, 13, 5, "  0.00000E+00");
    expect_e(1.0, 13, 5, "  0.10000E+01");
    expect_e(-0.000123456789, 20, 12, " -0.123456789000E-03");
    expect_e(9.999996, 13, 5, "  0.10000E+02"); /* rounding carries into the exponent */
    expect_e(0.1, 13, 5, "  0.10000E+00");
    expect_e(189.731304226, 20, 12, "  0.189731304226E+03");
    expect_e(1e100, 13, 5, "  0.10000+101"); /* |exponent| > 99: no E */
    expect_e(-2.5e-120, 13, 5, " -0.25000-119");
    expect_e(NAN, 13, 5, "*************");
    expect_e(INFINITY, 20, 12, "********************");
}

static char *write_frf(const uff_frf *r, ml_status *st)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    ml_err e = {0};
    *st = uff_write_frf(f, r, &e);
    fclose(f);
    return buf;
}

static void test_records(void **state)
{
    (void)state;
    double fr[2] = {5, 80};
    double complex h[2] = {CMPLX(189.75, 14.625), CMPLX(-3.5, 0.001)};
    uff_frf r = {.id = {"session 1 run 2", NULL, "16-DEC-26 13:28:11", "", "operator ada"},
                 .func_id = 2,
                 .version = 1,
                 .resp_entity = "MOUNT",
                 .resp_node = 1,
                 .resp_dir = 3,
                 .ref_entity = "SHAKER",
                 .ref_node = 2,
                 .ref_dir = 3,
                 .z = 1.0,
                 .x = {UFF_DT_FREQUENCY, 0, 0, 0, "Frequency", "Hz"},
                 .num = {UFF_DT_REACTION_FORCE, 0, 1, 0, "Transmitted force", "N"},
                 .den = {UFF_DT_DISPLACEMENT, 1, 0, 0, "Engine displacement", "mm"},
                 .zax = {UFF_DT_UNKNOWN, 0, 0, 0, NULL, NULL},
                 .n = 2,
                 .freq_hz = fr,
                 .h = h};
    ml_status st;
    char *out = write_frf(&r, &st);
    assert_int_equal(st, ML_OK);
    const char *want[] = {
        "    -1",
        "    58",
        "session 1 run 2",
        "NONE",
        "16-DEC-26 13:28:11",
        "NONE",
        "operator ada",
        /* I5 I10 I5 I10, 1X 10A1 I10 I4, 1X 10A1 I10 I4 */
        "    4         2    1         0 MOUNT              1   3 SHAKER             2   3",
        /* 3I10, 3E13.5 */
        "         6         2         0  0.00000E+00  0.00000E+00  0.10000E+01",
        /* I10 3I5, 1X 20A1, 1X 20A1 */
        "        18    0    0    0 Frequency            Hz                  ",
        "         9    0    1    0 Transmitted force    N                   ",
        "         8    1    0    0 Engine displacement  mm                  ",
        "         0    0    0    0 NONE                 NONE                ",
        /* E13.5, 2E20.12 */
        "  0.50000E+01  0.189750000000E+03  0.146250000000E+02",
        "  0.80000E+02 -0.350000000000E+01  0.100000000000E-02",
        "    -1",
    };
    char *save = NULL, *line = strtok_r(out, "\n", &save);
    for (size_t i = 0; i < sizeof want / sizeof want[0]; i++) {
        assert_non_null(line);
        assert_true(strlen(line) <= UFF_LINE);
        assert_string_equal(line, want[i]);
        line = strtok_r(NULL, "\n", &save);
    }
    assert_null(line);
    free(out);
}

static void test_id_lines_cut_and_cleaned(void **state)
{
    (void)state;
    char longid[200];
    memset(longid, 'x', sizeof longid - 1);
    longid[sizeof longid - 1] = 0;
    longid[3] = '\n';
    longid[4] = (char)0xc3; /* UTF-8 lead byte: not ASCII */
    double fr[1] = {10};
    double complex h[1] = {1};
    uff_frf r = {.id = {longid}, .n = 1, .freq_hz = fr, .h = h};
    ml_status st;
    char *out = write_frf(&r, &st);
    assert_int_equal(st, ML_OK);
    char *id1 = strchr(strchr(out, '\n') + 1, '\n') + 1;
    size_t len = (size_t)(strchr(id1, '\n') - id1);
    assert_int_equal(len, UFF_LINE);
    assert_memory_equal(id1, "xxx??", 5);
    free(out);
}

static void test_refusals(void **state)
{
    (void)state;
    double fr[1] = {10};
    double complex h[1] = {CMPLX(NAN, 0)};
    uff_frf r = {.n = 0, .freq_hz = fr, .h = h};
    ml_status st;
    free(write_frf(&r, &st));
    assert_int_equal(st, ML_EINVAL);
    r.n = 1;
    free(write_frf(&r, &st));
    assert_int_equal(st, ML_EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fortran_e),
        cmocka_unit_test(test_records),
        cmocka_unit_test(test_id_lines_cut_and_cleaned),
        cmocka_unit_test(test_refusals),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
