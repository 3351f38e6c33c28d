/*
 * test_proto_json.c - the DESCRIPTOR as stored JSON (drivers/proto_json.c).
 *
 * Guards issue 14: a firmware id holding '"' or '\' made the stored
 * descriptor invalid JSON (every run refused), invalid UTF-8 was stored raw,
 * NaN limits printed nan; and issue 13's promise that a sane rig's descriptor
 * is byte-identical to the text the console always stored (so the store
 * recognises the rig it already has).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "drivers/proto_json.h"

static proto_desc sane(void)
{
    proto_desc d = {.version = 1,
                    .nchannels = 4,
                    .max_batch = 25,
                    .tests = 15,
                    .caps = 1,
                    .sos_max = 3,
                    .rate_hz = 10000,
                    .fw = "mountlab-vrig 1",
                    .coil_limit_a = 2.6,
                    .gap_current_a = 2,
                    .travel_mm = 2,
                    .plunger_travel_mm = 3,
                    .freq_max_hz = 250};
    return d;
}

static char *desc_json(const proto_desc *d, json_w *w)
{
    json_init(w, JSON_SPACED);
    proto_json_desc(d, w);
    return (char *)json_finish(w, NULL);
}

static void test_sane_rig_unchanged(void **state)
{
    (void)state;
    proto_desc d = sane();
    char old[512]; /* the console's format before the writer */
    snprintf(old, sizeof old,
             "{\"fw\": \"%s\", \"version\": %u, \"rate_hz\": %u, \"tests\": %u, \"caps\": %u, "
             "\"coil_limit_a\": %.17g, \"gap_current_a\": %.17g, \"travel_mm\": %.17g, \"freq_max_hz\": %.17g}",
             d.fw, (unsigned)d.version, (unsigned)d.rate_hz, (unsigned)d.tests, (unsigned)d.caps, d.coil_limit_a,
             d.gap_current_a, d.travel_mm, d.freq_max_hz);
    json_w w;
    assert_string_equal(desc_json(&d, &w), old);
    json_free(&w);
}

static void test_hostile_firmware_id(void **state)
{
    (void)state;
    proto_desc d = sane();
    memcpy(d.fw, "a\"b\\c\n\xFF\xC0\xA2xyzwvut", PROTO_FW_LEN); /* 16 bytes, no NUL */
    d.coil_limit_a = NAN;
    d.freq_max_hz = INFINITY;
    json_w w;
    assert_string_equal(desc_json(&d, &w),
                        "{\"fw\": \"a\\\"b\\\\c\\u000a\xEF\xBF\xBD\xEF\xBF\xBD\xEF\xBF\xBDxyzwvut\", "
                        "\"version\": 1, \"rate_hz\": 10000, \"tests\": 15, \"caps\": 1, \"coil_limit_a\": null, "
                        "\"gap_current_a\": 2, \"travel_mm\": 2, \"freq_max_hz\": null}");
    json_free(&w);
    char name[PROTO_FW_LEN * 3 + 1];
    assert_string_equal(proto_json_fw_name(&d, name, sizeof name),
                        "a\"b\\c\n\xEF\xBF\xBD\xEF\xBF\xBD\xEF\xBF\xBDxyzwvut"); /* all 16, nothing cut */
    assert_true(json_utf8_valid(name, strlen(name)));
    memset(d.fw, 0xFF, PROTO_FW_LEN); /* the worst case fits the documented size */
    assert_int_equal(strlen(proto_json_fw_name(&d, name, sizeof name)), PROTO_FW_LEN * 3);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sane_rig_unchanged),
        cmocka_unit_test(test_hostile_firmware_id),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
