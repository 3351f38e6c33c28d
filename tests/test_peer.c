/*
 * test_peer.c - drivers/peer: every descriptor rule refuses what it should,
 * names the field, the value and the range; the firmware name becomes
 * valid UTF-8 without losing a byte of a good name; descriptor comparison
 * names the field that changed.
 *
 * Each refusal row is a case from issue 14 (a hostile rig): rate_hz 4e9
 * and 1, 0 or 200 channels, scales of 1e-320 or NaN, NaN limits.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "drivers/peer.h"
#include "drivers/rig.h"

/* The virtual rig's descriptor, as rig.c builds it. */
static proto_desc good(void)
{
    proto_desc d = {
        PROTO_VERSION,
        4,
        RIG_BATCH,
        0x0F,
        PROTO_CAP_ACCEL | PROTO_CAP_SOS | PROTO_CAP_SHAKER,
        3,
        10000,
        "mountlab-vrig 1",
        {RIG_RANGE_A / 32767.0, RIG_RANGE_MM / 32767.0, RIG_RANGE_N / 32767.0, RIG_RANGE_MS2 / 32767.0},
        RIG_COIL_A,
        RIG_GAP_A,
        RIG_TRAVEL_MM,
        RIG_PLUNGER_MM,
        RIG_FREQ_MAX_HZ};
    return d;
}

static void test_good_descriptor_accepted(void **st)
{
    (void)st;
    proto_desc d = good();
    ml_err e = {0};
    assert_int_equal(peer_desc_check(&d, &e), ML_OK);
    /* a 3-channel rig without the acceleration bit, its 4th scale unused */
    d.nchannels = 3;
    d.caps = PROTO_CAP_SHAKER;
    d.scale[3] = 0;
    assert_int_equal(peer_desc_check(&d, &e), ML_OK);
    /* the virtual rig's five channels (issue 24: F_e last) and a four-channel
     * rig with F_e but no accelerometer */
    d = good();
    d.caps |= PROTO_CAP_FORCE_E;
    d.nchannels = 5;
    assert_int_equal(peer_desc_check(&d, &e), ML_OK);
    assert_int_equal(proto_channel_fe(&d), 4);
    d.caps &= (uint8_t)~PROTO_CAP_ACCEL;
    d.nchannels = 4;
    d.scale[3] = 0;
    assert_int_equal(peer_desc_check(&d, &e), ML_OK);
    assert_int_equal(proto_channel_fe(&d), 3);
    assert_int_equal(proto_channel_accel(&d), -1);
    /* the ends of each range are accepted */
    d = good();
    d.rate_hz = 1000;
    assert_int_equal(peer_desc_check(&d, &e), ML_OK);
    d.rate_hz = 100000;
    assert_int_equal(peer_desc_check(&d, &e), ML_OK);
}

typedef struct bad_case {
    const char *what;
    void (*spoil)(proto_desc *d);
    const char *field; /* must appear in the message */
    const char *range; /* ... and so must the range */
} bad_case;

static void rate_4e9(proto_desc *d) { d->rate_hz = 4000000000u; }
static void rate_1(proto_desc *d) { d->rate_hz = 1; }
static void rate_0(proto_desc *d) { d->rate_hz = 0; }
static void ch_0(proto_desc *d) { d->nchannels = 0; }
static void ch_200(proto_desc *d) { d->nchannels = 200; }
static void ch_3_accel(proto_desc *d) { d->nchannels = 3; }
/* issue 24: the engine-force channel is the fifth only with its caps bit,
 * and five channels must fit a SAMPLES frame */
static void ch_5_no_fe(proto_desc *d) { d->nchannels = 5; }
static void fe_batch_32(proto_desc *d)
{
    d->caps |= PROTO_CAP_FORCE_E;
    d->nchannels = 5;
    d->max_batch = 32;
}
static void batch_0(proto_desc *d) { d->max_batch = 0; }
static void batch_33(proto_desc *d) { d->max_batch = PROTO_MAX_BATCH + 1; }
static void sos_4(proto_desc *d) { d->sos_max = PROTO_SOS_MAX + 1; }
static void scale_tiny(proto_desc *d) { d->scale[2] = 1e-320; }
static void scale_nan(proto_desc *d) { d->scale[0] = NAN; }
static void scale_neg(proto_desc *d) { d->scale[1] = -1e-4; }
static void scale_huge(proto_desc *d) { d->scale[3] = 1e300; }
static void coil_nan(proto_desc *d) { d->coil_limit_a = NAN; }
static void coil_big(proto_desc *d) { d->coil_limit_a = 50; }
static void gap_inf(proto_desc *d) { d->gap_current_a = INFINITY; }
static void gap_over_coil(proto_desc *d) { d->coil_limit_a = 1.0, d->gap_current_a = 1.5; }
static void travel_0(proto_desc *d) { d->travel_mm = 0; }
static void plunger_neg(proto_desc *d) { d->plunger_travel_mm = -3; }
static void fmax_rate(proto_desc *d) { d->rate_hz = 1000, d->freq_max_hz = 400; }
static void fmax_nan(proto_desc *d) { d->freq_max_hz = NAN; }
static void fs_below_coil(proto_desc *d) { d->scale[0] = 2.0 / 32767.0; }
static void version_2(proto_desc *d) { d->version = PROTO_VERSION + 1; }

static void test_each_rule_refuses_naming_field_value_range(void **st)
{
    (void)st;
    const bad_case cases[] = {
        {"rate 4e9 (the sweep waited for ever)", rate_4e9, "rate_hz = 4000000000 Hz", "1000..100000 Hz"},
        {"rate 1 (one-sample steps)", rate_1, "rate_hz = 1 Hz", "1000..100000 Hz"},
        {"rate 0", rate_0, "rate_hz = 0 Hz", "1000..100000"},
        {"no channels", ch_0, "nchannels = 0", "3..5"},
        {"5 channels without the engine-force bit", ch_5_no_fe, "nchannels = 5", "engine-force bit"},
        {"5 channels of 32 samples", fe_batch_32, "max_batch 32 x nchannels 5", "at most 128"},
        {"200 channels", ch_200, "nchannels = 200", "3..5"},
        {"3 channels with the accel bit", ch_3_accel, "nchannels = 3", "caps"},
        {"batch 0", batch_0, "max_batch = 0", "1..32"},
        {"batch 33", batch_33, "max_batch = 33", "1..32"},
        {"4 controller sections", sos_4, "sos_max = 4", "0..3"},
        {"force scale 1e-320 (printed nan)", scale_tiny, "scale[2] = 9.99989e-321", "full scale 1..100000 N"},
        {"NaN current scale", scale_nan, "scale[0] = nan", "full scale 1..100 A"},
        {"negative scale", scale_neg, "scale[1] = -0.0001", "full scale 0.1..100 mm"},
        {"huge scale", scale_huge, "scale[3] = 1e+300", "full scale 1..1e+06 m/s^2"},
        {"NaN coil limit", coil_nan, "coil_limit_a = nan A", "> 0..2.6 A"},
        {"coil limit above the rating", coil_big, "coil_limit_a = 50 A", "> 0..2.6 A"},
        {"infinite gap current", gap_inf, "gap_current_a = inf A", "> 0..2.6 A"},
        {"gap above the coil limit", gap_over_coil, "gap_current_a = 1.5 A", "coil_limit_a"},
        {"no shaker travel", travel_0, "travel_mm = 0 mm", "> 0..10 mm"},
        {"negative plunger travel", plunger_neg, "plunger_travel_mm = -3 mm", "> 0..10 mm"},
        {"highest frequency above rate/4", fmax_rate, "freq_max_hz = 400 Hz", "rate_hz / 4 = 250 Hz"},
        {"NaN highest frequency", fmax_nan, "freq_max_hz = nan Hz", "> 0..25000 Hz"},
        {"current full scale below the coil limit", fs_below_coil, "current full scale 2 A", "coil_limit_a"},
        {"another protocol version", version_2, "version 2", "this console 1"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        proto_desc d = good();
        cases[i].spoil(&d);
        ml_err e = {0};
        ml_status s = peer_desc_check(&d, &e);
        fprintf(stderr, "# %s: %s\n", cases[i].what, e.msg);
        assert_int_equal(s, ML_EPROTO);
        assert_non_null(strstr(e.msg, cases[i].field));
        assert_non_null(strstr(e.msg, cases[i].range));
    }
}

static void test_firmware_name_sanitised(void **st)
{
    (void)st;
    char out[PEER_FW_TEXT];
    /* all 16 bytes of a 16-character name are kept (the decoder cut it to 15) */
    assert_int_equal(peer_text_sanitise("0123456789abcdef", PROTO_FW_LEN, out, sizeof out), 16);
    assert_string_equal(out, "0123456789abcdef");
    /* stops at the NUL padding */
    peer_text_sanitise("vrig\0\0\0\0\0\0\0\0\0\0\0\0", PROTO_FW_LEN, out, sizeof out);
    assert_string_equal(out, "vrig");
    /* valid UTF-8 kept: "Prüfstand µ" */
    peer_text_sanitise("Pr\xC3\xBC"
                       "fstand \xC2\xB5",
                       PROTO_FW_LEN, out, sizeof out);
    assert_string_equal(out, "Pr\xC3\xBC"
                             "fstand \xC2\xB5");
    /* invalid bytes and controls become U+FFFD, one per byte */
    peer_text_sanitise("a\xFF"
                       "b\xC0\xAF"
                       "c\x1B[2Jd\x7F",
                       PROTO_FW_LEN, out, sizeof out);
    assert_string_equal(out, "a\xEF\xBF\xBD"
                             "b\xEF\xBF\xBD\xEF\xBF\xBD"
                             "c\xEF\xBF\xBD[2Jd\xEF\xBF\xBD");
    /* a surrogate (3 subparts), beyond U+10FFFF (4), a C1 control, a truncated
       sequence at the end (one maximal subpart) */
    peer_text_sanitise("\xED\xA0\x80\xF4\x90\x80\x80\xC2\x85\xE2\x82", PROTO_FW_LEN, out, sizeof out);
    for (const char *p = out; *p; p += 3)
        assert_memory_equal(p, "\xEF\xBF\xBD", 3);
    assert_int_equal(strlen(out), 3 * 9);
    /* sixteen bad bytes: 48 bytes of text, the worst case fits */
    char bad[16];
    memset(bad, 0xFE, sizeof bad);
    assert_int_equal(peer_text_sanitise(bad, 16, out, sizeof out), 48);
    /* a small buffer cuts between characters, never inside one */
    char small[6];
    peer_text_sanitise("\xC3\xBC\xC3\xBC\xC3\xBC", 6, small, sizeof small);
    assert_string_equal(small, "\xC3\xBC\xC3\xBC");
    /* quotes and backslashes are text, kept for the JSON writer to escape */
    peer_text_sanitise("a\"b\\c", 5, out, sizeof out);
    assert_string_equal(out, "a\"b\\c");
}

static void test_descriptor_diff_names_the_field(void **st)
{
    (void)st;
    proto_desc a = good(), b = good();
    char why[160];
    assert_int_equal(peer_desc_diff(&a, &b, why, sizeof why), 0);
    b.rate_hz = 20000;
    assert_int_equal(peer_desc_diff(&a, &b, why, sizeof why), 1);
    assert_string_equal(why, "rate_hz 10000 -> 20000");
    b = good();
    b.scale[2] *= 2;
    assert_int_equal(peer_desc_diff(&a, &b, why, sizeof why), 1);
    assert_non_null(strstr(why, "scale[2]"));
    b = good();
    memcpy(b.fw, "mountlab-vrig 2", 16);
    assert_int_equal(peer_desc_diff(&a, &b, NULL, 0), 1);
}

/* The table's rows are what docs/protocol.md prints in its validation table. */
static void test_docs_list_every_rule(void **st)
{
    (void)st;
    FILE *f = fopen("docs/protocol.md", "rb");
    assert_non_null(f);
    static char doc[64 * 1024];
    size_t n = fread(doc, 1, sizeof doc - 1, f);
    fclose(f);
    doc[n] = 0;
    for (int i = 0; i < PEER_R_COUNT; i++) {
        const peer_rule *r = &peer_desc_rules[i];
        char row[160];
        snprintf(row, sizeof row, "| %s | %s%g | %g | %s |", r->field, r->lo_open ? "> " : "", r->lo, r->hi,
                 r->unit[0] ? r->unit : "-");
        if (!strstr(doc, row))
            fprintf(stderr, "docs/protocol.md lacks the row: %s\n", row);
        assert_non_null(strstr(doc, row));
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_good_descriptor_accepted),
        cmocka_unit_test(test_each_rule_refuses_naming_field_value_range),
        cmocka_unit_test(test_firmware_name_sanitised),
        cmocka_unit_test(test_descriptor_diff_names_the_field),
        cmocka_unit_test(test_docs_list_every_rule),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
