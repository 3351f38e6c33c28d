/*
 * peer.c - the ranges a rig's descriptor must keep, the firmware name made
 * text, and descriptor comparison (peer.h).
 *
 * The table is the code: peer_desc_check walks it, docs/protocol.md prints
 * it and tests/test_proto.c compares the two.  Cross-field rules (a limit
 * bounded by another field) follow the table in the check.
 */
#include "drivers/peer.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/json.h"
#include "core/mount.h"

#define FS_COUNTS 32767.0 /* an i16 channel's full scale in counts */

const peer_rule peer_desc_rules[PEER_R_COUNT] = {
    [PEER_R_NCHANNELS] = {"nchannels", "", 3, PROTO_MAX_CHANNELS, 0},
    [PEER_R_MAX_BATCH] = {"max_batch", "", 1, PROTO_MAX_BATCH, 0},
    [PEER_R_SOS_MAX] = {"sos_max", "", 0, PROTO_SOS_MAX, 0},
    [PEER_R_RATE] = {"rate_hz", "Hz", 1000, 100000, 0},
    [PEER_R_FS_CURRENT] = {"scale[0]", "A", 1, 100, 0},
    [PEER_R_FS_DISP] = {"scale[1]", "mm", 0.1, 100, 0},
    [PEER_R_FS_FORCE] = {"scale[2]", "N", 1, 100000, 0},
    [PEER_R_FS_ACCEL] = {"scale[3]", "m/s^2", 1, 1000000, 0},
    [PEER_R_COIL] = {"coil_limit_a", "A", 0, MOUNT_COIL_RATING_A, 1},
    [PEER_R_GAP] = {"gap_current_a", "A", 0, MOUNT_COIL_RATING_A, 1},
    [PEER_R_TRAVEL] = {"travel_mm", "mm", 0, 10, 1},
    [PEER_R_PLUNGER] = {"plunger_travel_mm", "mm", 0, 10, 1},
    [PEER_R_FREQ_MAX] = {"freq_max_hz", "Hz", 0, 25000, 1},
};

static double rule_value(const proto_desc *d, peer_rule_id id)
{
    switch (id) {
    case PEER_R_NCHANNELS:
        return d->nchannels;
    case PEER_R_MAX_BATCH:
        return d->max_batch;
    case PEER_R_SOS_MAX:
        return d->sos_max;
    case PEER_R_RATE:
        return d->rate_hz;
    case PEER_R_FS_CURRENT:
        return d->scale[0] * FS_COUNTS;
    case PEER_R_FS_DISP:
        return d->scale[1] * FS_COUNTS;
    case PEER_R_FS_FORCE:
        return d->scale[2] * FS_COUNTS;
    case PEER_R_FS_ACCEL:
        return d->scale[3] * FS_COUNTS;
    case PEER_R_COIL:
        return d->coil_limit_a;
    case PEER_R_GAP:
        return d->gap_current_a;
    case PEER_R_TRAVEL:
        return d->travel_mm;
    case PEER_R_PLUNGER:
        return d->plunger_travel_mm;
    case PEER_R_FREQ_MAX:
        return d->freq_max_hz;
    default:
        return NAN;
    }
}

static int in_rule(const peer_rule *r, double v)
{
    if (!isfinite(v))
        return 0;
    return (r->lo_open ? v > r->lo : v >= r->lo) && v <= r->hi;
}

static ml_status refuse(ml_err *e, const peer_rule *r, peer_rule_id id, const proto_desc *d, double v)
{
    const char *sp = r->unit[0] ? " " : "";
    char shown[64];
    if (id >= PEER_R_FS_CURRENT && id <= PEER_R_FS_ACCEL)
        snprintf(shown, sizeof shown, "%.6g (full scale %.6g%s%s)", d->scale[id - PEER_R_FS_CURRENT], v, sp,
                 r->unit);
    else
        snprintf(shown, sizeof shown, "%.10g%s%s", v, sp, r->unit);
    const char *what = id >= PEER_R_FS_CURRENT && id <= PEER_R_FS_ACCEL ? "full scale " : "";
    return ml_err_set(e, ML_EPROTO, "the rig's descriptor is unusable: %s = %s; accepted %s%s%.6g..%.6g%s%s",
                      r->field, shown, what, r->lo_open ? "> " : "", r->lo, r->hi, sp, r->unit);
}

ml_status peer_desc_check(const proto_desc *d, ml_err *e)
{
    if (d->version != PROTO_VERSION)
        return ml_err_set(e, ML_EPROTO, "the rig speaks protocol version %u, this console %u", d->version,
                          PROTO_VERSION);
    for (int i = 0; i < PEER_R_COUNT; i++) {
        if (i == PEER_R_FS_ACCEL && !(d->caps & PROTO_CAP_ACCEL))
            continue; /* a rig without the accelerometer: its fourth scale means nothing */
        double v = rule_value(d, (peer_rule_id)i);
        if (!in_rule(&peer_desc_rules[i], v))
            return refuse(e, &peer_desc_rules[i], (peer_rule_id)i, d, v);
    }
    int accel = (d->caps & PROTO_CAP_ACCEL) != 0;
    if ((int)d->nchannels != proto_channels_for(d->caps))
        return ml_err_set(e, ML_EPROTO,
                          "the rig's descriptor is unusable: nchannels = %u but caps 0x%02x %s the acceleration "
                          "bit 0x%02x and %s the engine-force bit 0x%02x; accepted %d channels",
                          d->nchannels, d->caps, accel ? "has" : "lacks", PROTO_CAP_ACCEL,
                          (d->caps & PROTO_CAP_FORCE_E) ? "has" : "lacks", PROTO_CAP_FORCE_E,
                          proto_channels_for(d->caps));
    if ((int)d->max_batch * d->nchannels > PROTO_MAX_VALUES)
        return ml_err_set(
            e, ML_EPROTO,
            "the rig's descriptor is unusable: max_batch %u x nchannels %u = %d values; accepted at most "
            "%d a SAMPLES frame",
            d->max_batch, d->nchannels, d->max_batch * d->nchannels, PROTO_MAX_VALUES);
    if (d->scale[0] * FS_COUNTS < d->coil_limit_a)
        return ml_err_set(e, ML_EPROTO,
                          "the rig's descriptor is unusable: current full scale %.6g A is below coil_limit_a "
                          "%.6g A; accepted full scale >= coil_limit_a (a clamp must be measurable)",
                          d->scale[0] * FS_COUNTS, d->coil_limit_a);
    if (d->gap_current_a > d->coil_limit_a)
        return ml_err_set(e, ML_EPROTO,
                          "the rig's descriptor is unusable: gap_current_a = %.6g A exceeds coil_limit_a %.6g A; "
                          "accepted > 0..coil_limit_a",
                          d->gap_current_a, d->coil_limit_a);
    if (d->freq_max_hz > d->rate_hz / 4.0)
        return ml_err_set(e, ML_EPROTO,
                          "the rig's descriptor is unusable: freq_max_hz = %.6g Hz exceeds rate_hz / 4 = %.6g Hz; "
                          "accepted > 0..rate_hz / 4 (four samples a cycle)",
                          d->freq_max_hz, d->rate_hz / 4.0);
    return ML_OK;
}

size_t peer_text_sanitise(const char *in, size_t n, char *out, size_t cap)
{
    static const char repl[] = "\xEF\xBF\xBD"; /* U+FFFD */
    if (cap == 0)
        return 0;
    size_t end = 0;
    while (end < n && in[end])
        end++;
    /* core/json's cleaner is the project's one UTF-8 rule (each maximal
     * ill-formed subpart becomes U+FFFD); controls are then replaced too, so
     * a rig's name cannot move the cursor or clear the console's screen. */
    char clean[3 * 64 + 1];
    if (end > 64)
        end = 64;
    json_utf8_clean(clean, sizeof clean, in, end);
    size_t o = 0;
    for (const unsigned char *p = (const unsigned char *)clean; *p;) {
        size_t len = *p < 0x80 ? 1 : *p < 0xE0 ? 2 : *p < 0xF0 ? 3 : 4;
        int control = (len == 1 && (*p < 0x20 || *p == 0x7F)) || (len == 2 && p[0] == 0xC2 && p[1] <= 0x9F);
        const char *src = control ? repl : (const char *)p;
        size_t w = control ? 3 : len;
        if (o + w + 1 > cap)
            break; /* cut between characters, never inside one */
        memcpy(out + o, src, w);
        o += w;
        p += len;
    }
    out[o] = 0;
    return o;
}

void peer_desc_json(json_w *w, const proto_desc *d, const char *fw_text)
{
    json_open_object(w);
    json_member_str(w, "firmware", fw_text);
    json_member_int(w, "version", d->version);
    json_member_int(w, "rate_hz", d->rate_hz);
    json_member_int(w, "channels", d->nchannels);
    json_member_bool(w, "accel", (d->caps & PROTO_CAP_ACCEL) != 0);
    if (d->caps & PROTO_CAP_FORCE_E)
        json_member_bool(w, "engine_force", 1); /* extension: F_e, the last channel, on the force scale */
    json_member_int(w, "caps", d->caps);
    json_member_int(w, "controller_sections", d->sos_max);
    json_member_int(w, "max_batch", d->max_batch);
    json_write_key(w, "tests");
    json_open_array(w);
    for (int t = 0; t < TEST_COUNT && t < 8; t++)
        if ((d->tests & (1u << t)) && mount_test_on_rig((mount_test)t))
            json_write_str(w, mount_test_name((mount_test)t));
    json_close_array(w);
    json_write_key(w, "scales");
    json_open_object(w);
    static const char *const names[PROTO_CHANNELS] = {"current_a", "disp_mm", "force_n", "accel_ms2"};
    for (int c = 0; c < PROTO_CHANNELS; c++)
        json_member_numf(w, names[c], "%.9g", d->scale[c]);
    json_close_object(w);
    json_member_num(w, "coil_limit_a", d->coil_limit_a);
    json_member_num(w, "gap_current_a", d->gap_current_a);
    json_member_num(w, "travel_mm", d->travel_mm);
    json_member_num(w, "plunger_travel_mm", d->plunger_travel_mm);
    json_member_num(w, "freq_max_hz", d->freq_max_hz);
    json_close_object(w);
}

int peer_desc_diff(const proto_desc *a, const proto_desc *b, char *buf, size_t len)
{
    char tmp[8];
    if (!buf)
        buf = tmp, len = sizeof tmp;
#define DIFF_U(f)     \
    if (a->f != b->f) \
    return snprintf(buf, len, #f " %lu -> %lu", (unsigned long)a->f, (unsigned long)b->f), 1
#define DIFF_D(f, name)                         \
    if (memcmp(&a->f, &b->f, sizeof a->f) != 0) \
    return snprintf(buf, len, name " %.9g -> %.9g", a->f, b->f), 1
    DIFF_U(version);
    DIFF_U(nchannels);
    DIFF_U(max_batch);
    DIFF_U(tests);
    DIFF_U(caps);
    DIFF_U(sos_max);
    DIFF_U(rate_hz);
    if (memcmp(a->fw, b->fw, PROTO_FW_LEN) != 0) {
        char x[PEER_FW_TEXT], y[PEER_FW_TEXT];
        peer_text_sanitise(a->fw, PROTO_FW_LEN, x, sizeof x);
        peer_text_sanitise(b->fw, PROTO_FW_LEN, y, sizeof y);
        snprintf(buf, len, "firmware \"%s\" -> \"%s\"", x, y);
        return 1;
    }
    DIFF_D(scale[0], "scale[0]");
    DIFF_D(scale[1], "scale[1]");
    DIFF_D(scale[2], "scale[2]");
    DIFF_D(scale[3], "scale[3]");
    DIFF_D(coil_limit_a, "coil_limit_a");
    DIFF_D(gap_current_a, "gap_current_a");
    DIFF_D(travel_mm, "travel_mm");
    DIFF_D(plunger_travel_mm, "plunger_travel_mm");
    DIFF_D(freq_max_hz, "freq_max_hz");
#undef DIFF_U
#undef DIFF_D
    return 0;
}
