/*
 * test_rawcsv.c - the raw CSV reader and writer (db/rawcsv.c) against
 * docs/raw-csv.md.
 *
 * Guards: a valid file with metadata, an extra column and CRLF ends is read
 * whole; each kind of malformed file is refused with ML_EPARSE, "NAME:LINE:"
 * of the first offending line and no dataset; the writer's text reads back
 * to the same doubles bit for bit, including values that need 17 digits.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "db/rawcsv.h"

#define HDR "run,test,step,freq_hz,bias_a,osc_a,disp_amp_mm,t_s,current_a,displacement_mm,force_n"

static const char good[] = "# mountlab-raw v1\n"
                           "# sample_rate_hz=1000\n"
                           "# rig=bay 2\n"
                           "# a plain comment is ignored\n" HDR ",accel_ms2\n"
                           "1,stiffness,1,5,1,0,0.05,0.000000,1.00035,-6.70096e-05,0.724623,0.5\n"
                           "1,stiffness,1,5,1,0,0.05,0.001000,1.00035,-6.70096e-05,0.724623,0.25\n"
                           "# operator=ada\n"
                           "1,stiffness,2,6.5,1,0,0.05,1.5,1,2,3,4\n"
                           "2,actuator,1,5,1.5,0.4,0,2.5,1,2,3,4\n";

static dataset *parse(const char *text, ml_err *e)
{
    dataset *d = NULL;
    ml_status s = rawcsv_parse(text, strlen(text), "f.csv", &d, e);
    if (s != ML_OK)
        assert_null(d);
    return d;
}

/* Scenario: the documented example shape with every optional part. */
static void test_good_file(void **state)
{
    (void)state;
    ml_err e = {0};
    dataset *d = parse(good, &e);
    assert_non_null(d);
    assert_true(d->sample_rate_hz == 1000);
    assert_int_equal(d->nextra, 1);
    assert_string_equal(d->extra_name[0], "accel_ms2");
    assert_int_equal(d->nmeta, 2);
    assert_string_equal(ds_get_meta(d, "rig"), "bay 2");
    assert_string_equal(ds_get_meta(d, "operator"), "ada");
    assert_int_equal(d->nruns, 2);
    assert_int_equal(d->runs[0].nsteps, 2);
    assert_int_equal(d->runs[1].test, TEST_ACTUATOR);
    const ds_step *s = &d->runs[0].steps[0];
    assert_int_equal(s->n, 2);
    assert_true(s->freq_hz == 5 && s->bias_a == 1 && s->osc_a == 0 && s->disp_amp_mm == 0.05);
    assert_true(s->t[1] == 0.001 && s->disp_mm[0] == -6.70096e-05 && s->extra[0][1] == 0.25);
    assert_true(d->runs[1].steps[0].osc_a == 0.4);
    assert_int_equal(ds_count_samples(d), 4);
    ds_free(d);

    /* CRLF line ends and no final newline */
    const char crlf[] = "# mountlab-raw v1\r\n" HDR "\r\n1,plunger,1,5,1,0.2,0,0,1,2,3";
    d = parse(crlf, &e);
    assert_non_null(d);
    assert_int_equal(d->runs[0].test, TEST_PLUNGER);
    assert_true(d->runs[0].steps[0].force_n[0] == 3);
    ds_free(d);
}

/* Each bad file: its text, the line that must be named, a word of the why. */
static const struct bad {
    const char *text;
    int line;
    const char *why;
} bad[] = {
    {"", 1, "first line"},
    {"# mountlab-raw v2\n" HDR "\n", 1, "first line"},
    {"run,test\n", 1, "first line"},
    {"# mountlab-raw v1\n", 1, "no header"},
    {"# mountlab-raw v1\n" HDR "\n", 2, "no samples"},
    {"# mountlab-raw v1\nrun,test,step,freq_hz\n", 2, "missing"},
    {"# mountlab-raw v1\nrun,test,step,bias_a,freq_hz,osc_a,disp_amp_mm,t_s,current_a,"
     "displacement_mm,force_n\n",
     2, "column 4"},
    {"# mountlab-raw v1\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n", 2, "bad header"},
    {"# mountlab-raw v1\n" HDR ",a,b,c,d,e\n", 2, "extra"},
    {"# mountlab-raw v1\n" HDR ",force_n\n", 2, "twice"},
    {"# mountlab-raw v1\n" HDR ",acc el\n", 2, "identifier"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n\n", 4, "empty"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2\n", 3, "10 columns"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3,4\n", 3, "12 columns"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "1,stiffness,1,5,1,0,0.05,0.001,1,2,3,4,5,6,7,8,9\n",
     4, "columns"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "1,passive,1,5,1,0,0.05,0.001,1,2,3\n",
     4, "unknown test"},
    {"# mountlab-raw v1\n" HDR "\n1,Stiffness,1,5,1,0,0.05,0,1,2,3\n", 3, "unknown test"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,nan,3\n", 3, "displacement_mm"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,inf\n", 3, "force_n"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,1e999\n", 3, "force_n"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3x\n", 3, "force_n"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,,3\n", 3, "displacement_mm"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3 \n", 3, "force_n"},
    {"# mountlab-raw v1\n" HDR "\n0,stiffness,1,5,1,0,0.05,0,1,2,3\n", 3, "run"},
    {"# mountlab-raw v1\n" HDR "\n1.5,stiffness,1,5,1,0,0.05,0,1,2,3\n", 3, "run"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,-2,5,1,0,0.05,0,1,2,3\n", 3, "step"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "1,stiffness,1,5,1,0,0.05,0,1,2,3\n",
     4, "does not rise"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,1,1,2,3\n"
     "1,stiffness,2,6,1,0,0.05,0.5,1,2,3\n",
     4, "does not rise"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "1,stiffness,1,5,1.1,0,0.05,0.001,1,2,3\n",
     4, "bias_a changes"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "1,stiffness,1,5.0000001,1,0,0.05,0.001,1,2,3\n",
     4, "freq_hz changes"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "1,actuator,2,5,1,0,0.05,0.001,1,2,3\n",
     4, "test changes"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "2,stiffness,1,5,1,0,0.05,0.001,1,2,3\n1,stiffness,2,5,1,0,0.05,0.002,1,2,3\n",
     5, "appears again"},
    {"# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\n"
     "1,stiffness,2,5,1,0,0.05,0.001,1,2,3\n1,stiffness,1,5,1,0,0.05,0.002,1,2,3\n",
     5, "appears again"},
    {"# mountlab-raw v1\n# sample_rate_hz=fast\n" HDR "\n", 2, "sample_rate_hz"},
    {"# mountlab-raw v1\n# sample_rate_hz=-5\n" HDR "\n", 2, "sample_rate_hz"},
    {"# mountlab-raw v1\n# rig=a\n# rig=b\n" HDR "\n", 3, "twice"},
    {"# mountlab-raw v1\n# a_very_long_metadata_key_of_40_chars_x=1\n" HDR "\n", 2, "too long"},
};

/* Scenario: every kind of malformed file of the spec and of the brief. */
/* Scenario (issue 24, extension): a transmissibility file carries the
 * engine-force amplitude set-point force_amp_n (anywhere among the extra
 * columns, not a channel) and the engine force as the channel fe_n; it
 * reads, a set-point that changes within a step is refused, and the writer
 * puts force_amp_n right after force_n and reads back the same. */
static void test_transmissibility_columns(void **state)
{
    (void)state;
    static const char tr[] = "# mountlab-raw v1\n" HDR ",fe_n,force_amp_n\n"
                             "1,transmissibility,1,12,1,0,0,0.000,1,0.01,2.5,9.5,10\n"
                             "1,transmissibility,1,12,1,0,0,0.001,1,0.02,2.0,9.9,10\n"
                             "2,stiffness,1,5,1,0,0.05,0.002,1,0.01,3,0,0\n";
    ml_err e = {0};
    dataset *d = parse(tr, &e);
    assert_non_null(d);
    assert_int_equal(d->nextra, 1);
    assert_string_equal(d->extra_name[0], "fe_n");
    assert_int_equal(d->runs[0].test, TEST_TRANSMISSIBILITY);
    assert_true(d->runs[0].steps[0].force_amp_n == 10 && d->runs[1].steps[0].force_amp_n == 0);
    assert_true(d->runs[0].steps[0].extra[0][1] == 9.9);
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    assert_int_equal(rawcsv_write(f, d, &e), ML_OK);
    fclose(f);
    assert_non_null(strstr(buf, HDR ",force_amp_n,fe_n\n"));
    dataset *d2 = parse(buf, &e);
    assert_non_null(d2);
    assert_true(d2->runs[0].steps[0].force_amp_n == 10 && d2->runs[0].steps[0].extra[0][0] == 9.5);
    ds_free(d2);
    free(buf);
    ds_free(d);
    static const char moves[] = "# mountlab-raw v1\n" HDR ",force_amp_n,fe_n\n"
                                "1,transmissibility,1,12,1,0,0,0.000,1,0.01,2.5,10,9.5\n"
                                "1,transmissibility,1,12,1,0,0,0.001,1,0.01,2.5,11,9.5\n";
    assert_null(parse(moves, &e));
    assert_non_null(strstr(e.msg, "f.csv:4: set-point force_amp_n changes within the step"));
}

/* Scenario (issue 23): a session grown by `run --append` exports its
 * appended runs in appended_runs, and t_s restarts at them (each was
 * recorded on the rig's clock afresh); the runs carry the mark and their
 * start, and the writer writes them back the same.  A restart elsewhere, a
 * run the file lacks, a malformed time are refused. */
static void test_appended_runs(void **state)
{
    (void)state;
    static const char ap[] = "# mountlab-raw v1\n"
                             "# operator=ada\n"
                             "# appended_runs=2@2026-12-17T21:04:05Z\n" HDR "\n"
                             "1,stiffness,1,5,1,0,0.05,1.000,1,0.01,3\n"
                             "1,stiffness,1,5,1,0,0.05,1.001,1,0.01,3\n"
                             "2,stiffness,1,5,1,0,0.1,0.200,1,0.01,3\n"
                             "2,stiffness,1,5,1,0,0.1,0.201,1,0.01,3\n";
    ml_err e = {0};
    dataset *d = parse(ap, &e);
    assert_non_null(d);
    assert_int_equal(d->nmeta, 1); /* operator only: the runs carry the rest */
    assert_int_equal(d->runs[0].appended, 0);
    assert_int_equal(d->runs[0].started, 0);
    assert_int_equal(d->runs[1].appended, 1);
    assert_int_equal(d->runs[1].started, 1797541445); /* 2026-12-17T21:04:05Z */
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    assert_int_equal(rawcsv_write(f, d, &e), ML_OK);
    fclose(f);
    assert_non_null(strstr(buf, "# operator=ada\n# appended_runs=2@2026-12-17T21:04:05Z\n" HDR "\n"));
    ds_free(d);
    free(buf);
    static const struct {
        const char *meta, *why;
    } no[] = {
        {"", "t_s 0.20000000000000001 does not rise"},
        {"# appended_runs=3@2026-12-17T21:04:05Z\n", "t_s 0.20000000000000001 does not rise"},
        {"# appended_runs=2@2026-12-17T21:04:05Z,3@2026-12-17T21:04:06Z\n",
         "names run 3, which the file does not"},
        {"# appended_runs=2@2026-02-30T21:04:05Z\n", "is not RUN@YYYY-MM-DDTHH:MM:SSZ"},
        {"# appended_runs=2@2026-12-17 21:04:05\n", "is not RUN@YYYY-MM-DDTHH:MM:SSZ"},
        {"# appended_runs=2@2026-12-17T21:04:05Z,2@2026-12-17T21:04:05Z\n", "run 2 named twice"},
    };
    for (size_t i = 0; i < sizeof no / sizeof no[0]; i++) {
        char text[1024];
        snprintf(text, sizeof text, "# mountlab-raw v1\n%s%s", no[i].meta, strstr(ap, HDR));
        assert_null(parse(text, &e));
        if (!strstr(e.msg, no[i].why))
            fail_msg("case %zu: '%s', wanted '%s'", i, e.msg, no[i].why);
    }
}

static void test_bad_files(void **state)
{
    (void)state;
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        ml_err e = {0};
        dataset *d = (dataset *)1;
        ml_status s = rawcsv_parse(bad[i].text, strlen(bad[i].text), "f.csv", &d, &e);
        char want[32];
        snprintf(want, sizeof want, "f.csv:%d: ", bad[i].line);
        if (s != ML_EPARSE || d != NULL || strncmp(e.msg, want, strlen(want)) != 0 || !strstr(e.msg, bad[i].why))
            fail_msg("case %zu: status %d, message '%s'; wanted '%s...%s'", i, s, e.msg, want, bad[i].why);
    }
}

/* Scenario: a NUL byte inside a line (binary garbage) is refused, not
 * silently truncated at. */
static void test_nul_byte(void **state)
{
    (void)state;
    const char text[] = "# mountlab-raw v1\n" HDR "\n1,stiffness,1,5,1,0,0.05,0,1,2,3\0junk\n";
    dataset *d;
    ml_err e = {0};
    assert_int_equal(rawcsv_parse(text, sizeof text - 1, "f.csv", &d, &e), ML_EPARSE);
    assert_non_null(strstr(e.msg, "f.csv:3: NUL"));
}

static double rnd(unsigned *s)
{
    *s = *s * 1103515245u + 12345u;
    return (double)(*s >> 8) / (1 << 24);
}

/* Scenario: write then read back gives the same doubles bit for bit: random
 * values (many need 17 digits), tiny, huge, negative zero, and metadata. */
static void test_write_read_exact(void **state)
{
    (void)state;
    dataset *d;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    d->sample_rate_hz = 1000.0 / 3.0;
    d->nextra = 1;
    strcpy(d->extra_name[0], "accel_ms2");
    ds_set_meta(d, "operator", "ada lovelace");
    ds_set_meta(d, "notes", "x=1, y=2");
    unsigned seed = 7;
    double t = 0;
    for (int r = 1; r <= 2; r++) {
        ds_run *run = ds_add_run(d, r, r == 1 ? TEST_STIFFNESS : TEST_TUNING);
        for (int k = 1; k <= 3; k++) {
            ds_step *s = ds_add_step(run, k, 5 * pow(16, k / 15.0), 1.0 / 3.0, 0.1, 0.05);
            for (int i = 0; i < 500; i++) {
                t += 1e-3 * (1 + rnd(&seed));
                double ex = (i % 3 == 0) ? -0.0 : (i % 3 == 1) ? 1e-300 * rnd(&seed) : 1e300;
                ds_add_sample(d, s, t, rnd(&seed), rnd(&seed) - 0.5, 400 * (rnd(&seed) - 0.5), &ex);
            }
        }
    }
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    ml_err e = {0};
    assert_int_equal(rawcsv_write(f, d, &e), ML_OK);
    fclose(f);
    dataset *b;
    assert_int_equal(rawcsv_parse(buf, len, "mem", &b, &e), ML_OK);
    assert_true(b->sample_rate_hz == d->sample_rate_hz);
    assert_string_equal(ds_get_meta(b, "notes"), "x=1, y=2");
    assert_string_equal(ds_get_meta(b, "operator"), "ada lovelace");
    assert_int_equal(b->nruns, 2);
    for (size_t r = 0; r < 2; r++) {
        assert_int_equal(b->runs[r].test, d->runs[r].test);
        for (size_t k = 0; k < 3; k++) {
            const ds_step *x = &d->runs[r].steps[k], *y = &b->runs[r].steps[k];
            assert_true(x->freq_hz == y->freq_hz && x->bias_a == y->bias_a);
            assert_int_equal(x->n, y->n);
            size_t bytes = x->n * sizeof(double);
            assert_memory_equal(x->t, y->t, bytes);
            assert_memory_equal(x->current_a, y->current_a, bytes);
            assert_memory_equal(x->disp_mm, y->disp_mm, bytes);
            assert_memory_equal(x->force_n, y->force_n, bytes);
            assert_memory_equal(x->extra[0], y->extra[0], bytes); /* -0.0 keeps its sign */
        }
    }
    /* writing the parsed copy gives the same text */
    char *buf2 = NULL;
    size_t len2 = 0;
    f = open_memstream(&buf2, &len2);
    assert_int_equal(rawcsv_write(f, b, &e), ML_OK);
    fclose(f);
    assert_int_equal(len, len2);
    assert_memory_equal(buf, buf2, len);
    free(buf);
    free(buf2);
    ds_free(b);

    /* a metadata value with a newline would break the file: refused */
    ds_set_meta(d, "notes", "two\nlines");
    f = open_memstream(&buf, &len);
    assert_int_equal(rawcsv_write(f, d, &e), ML_EINVAL);
    fclose(f);
    free(buf);
    ds_free(d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_good_file),        cmocka_unit_test(test_transmissibility_columns),
        cmocka_unit_test(test_bad_files),        cmocka_unit_test(test_nul_byte),
        cmocka_unit_test(test_write_read_exact), cmocka_unit_test(test_appended_runs),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
