/*
 * test_proto.c - the wire protocol: CRC, COBS, every message's round trip,
 * and a decoder fed hostile bytes (corrupted, truncated, duplicated,
 * reordered, garbage) that must never accept a bad frame and must count
 * every loss.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/rng.h"
#include "drivers/link.h"
#include "drivers/proto.h"
#include "drivers/rig.h"

/* The standard check value of CRC-32C ("123456789"), and incremental use. */
static void test_crc32c_check_value(void **st)
{
    (void)st;
    assert_int_equal(proto_crc32c(0, "123456789", 9), 0xE3069283u);
    uint32_t c = proto_crc32c(0, "1234", 4);
    assert_int_equal(proto_crc32c(c, "56789", 5), 0xE3069283u);
}

/* COBS round trips at the block boundaries (253/254/255 non-zero runs) and
 * with zeros everywhere; the encoding never contains 0x00. */
static void test_cobs_round_trip_boundaries(void **st)
{
    (void)st;
    static const size_t lens[] = {0, 1, 2, 253, 254, 255, 256, 508, 509, 600};
    rng r;
    rng_seed(&r, 7);
    uint8_t in[600], enc[700], dec[700];
    for (size_t li = 0; li < sizeof lens / sizeof lens[0]; li++)
        for (int pattern = 0; pattern < 3; pattern++) {
            size_t n = lens[li];
            for (size_t i = 0; i < n; i++)
                in[i] = pattern == 0 ? 0x55 : pattern == 1 ? 0 : (uint8_t)(rng_u64(&r) % 4);
            size_t m = proto_cobs_encode(in, n, enc, sizeof enc);
            assert_true(m >= n + 1 && m <= n + n / 254 + 1);
            assert_null(memchr(enc, 0, m));
            size_t k = proto_cobs_decode(enc, m, dec, sizeof dec);
            assert_int_equal(k, n);
            assert_memory_equal(dec, in, n);
        }
    /* a code byte that points past the end is refused */
    uint8_t bad[] = {5, 1, 2};
    assert_int_equal(proto_cobs_decode(bad, 3, dec, sizeof dec), (size_t)-1);
}

/* One frame of every message in the table, filled with distinctive values. */
static proto_frame sample_frame(uint8_t id, uint16_t seq)
{
    proto_frame f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.seq = seq;
    switch (id) {
    case PROTO_HELLO:
        f.u.hello_version = PROTO_VERSION;
        break;
    case PROTO_DESCRIPTOR:
        f.u.desc =
            (proto_desc){PROTO_VERSION, 4,   25,  0x0F, 0x07, 3, 10000, "vrig-test", {1e-4, 6e-5, 0.015, 0.02},
                         2.6,           2.2, 2.0, 500,  3.0};
        break;
    case PROTO_HEARTBEAT:
        f.u.hb = (proto_heartbeat){123456, 5, 1, 7, 99999};
        break;
    case PROTO_ACK:
        f.u.ack = (proto_ack){4242, PROTO_SET_BIAS, PROTO_ST_INTERLOCK, 777, 2.2};
        break;
    case PROTO_SAMPLES:
        f.u.samples.first_index = 0xFFFFFFF0u;
        f.u.samples.count = PROTO_MAX_BATCH;
        f.u.samples.nchannels = 4;
        for (int k = 0; k < PROTO_MAX_BATCH; k++)
            for (int c = 0; c < 4; c++)
                f.u.samples.v[k][c] = (int16_t)(k * 1000 - c * 9000 + (k & 1 ? -32768 : 32767) / 3);
        break;
    case PROTO_FAULT:
        f.u.fault = (proto_fault){PROTO_FAULT_WATCHDOG, 1, 3, 5000, 0.31, 0.3};
        break;
    case PROTO_ANC_STATUS:
        f.u.anc = (proto_anc_status){3, 0, 123456, 0.1, -1.0 / 3.0, 2.5e-3, -7.0, 0.95, 1.25};
        break;
    default:
        f.u.cmd.id = id;
        f.u.cmd.tag = 0xBEEF;
        if (id == PROTO_SET_TEST)
            f.u.cmd.u.test = 2;
        else if (id == PROTO_STREAM)
            f.u.cmd.u.on = 1;
        else if (id == PROTO_SET_ANC)
            f.u.cmd.u.anc = (proto_anc){1, 0.2, -1.0 / 3.0, 2.75};
        else if (id == PROTO_SET_SOS) {
            f.u.cmd.u.sos.nsec = 2;
            f.u.cmd.u.sos.gain = 0.0123;
            for (int k = 0; k < PROTO_SOS_MAX; k++)
                for (int j = 0; j < 3; j++) {
                    f.u.cmd.u.sos.b[k][j] = 0.1 * (k + 1) + j;
                    f.u.cmd.u.sos.a[k][j] = j == 0 ? 1.0 : -0.97 / (j + k);
                }
        } else
            f.u.cmd.u.value = 1.0 / 3.0; /* not representable in float: binary64 survives */
    }
    return f;
}

static void assert_frames_equal(const proto_frame *a, const proto_frame *b)
{
    assert_int_equal(a->id, b->id);
    assert_int_equal(a->seq, b->seq);
    switch (a->id) {
    case PROTO_HELLO:
        assert_int_equal(a->u.hello_version, b->u.hello_version);
        break;
    case PROTO_DESCRIPTOR:
        assert_memory_equal(&a->u.desc, &b->u.desc, sizeof a->u.desc);
        break;
    case PROTO_HEARTBEAT:
        assert_memory_equal(&a->u.hb, &b->u.hb, sizeof a->u.hb);
        break;
    case PROTO_ACK:
        assert_int_equal(a->u.ack.tag, b->u.ack.tag);
        assert_int_equal(a->u.ack.status, b->u.ack.status);
        assert_int_equal(a->u.ack.sample_index, b->u.ack.sample_index);
        assert_true(a->u.ack.detail == b->u.ack.detail);
        break;
    case PROTO_SAMPLES:
        assert_int_equal(a->u.samples.first_index, b->u.samples.first_index);
        assert_int_equal(a->u.samples.count, b->u.samples.count);
        for (int k = 0; k < a->u.samples.count; k++)
            assert_memory_equal(a->u.samples.v[k], b->u.samples.v[k], 2 * a->u.samples.nchannels);
        break;
    case PROTO_FAULT:
        assert_int_equal(a->u.fault.code, b->u.fault.code);
        assert_true(a->u.fault.value == b->u.fault.value && a->u.fault.limit == b->u.fault.limit);
        break;
    case PROTO_ANC_STATUS:
        assert_true(a->u.anc.state == b->u.anc.state && a->u.anc.sample_index == b->u.anc.sample_index &&
                    a->u.anc.w_im == b->u.anc.w_im && a->u.anc.ft_im == b->u.anc.ft_im &&
                    a->u.anc.w_max == b->u.anc.w_max);
        break;
    default:
        assert_int_equal(a->u.cmd.tag, b->u.cmd.tag);
        if (a->id == PROTO_SET_ANC)
            assert_true(a->u.cmd.u.anc.on == b->u.cmd.u.anc.on && a->u.cmd.u.anc.tau_s == b->u.cmd.u.anc.tau_s &&
                        a->u.cmd.u.anc.s_re == b->u.cmd.u.anc.s_re && a->u.cmd.u.anc.s_im == b->u.cmd.u.anc.s_im);
        else if (a->id == PROTO_SET_SOS)
            assert_memory_equal(&a->u.cmd.u.sos, &b->u.cmd.u.sos, sizeof a->u.cmd.u.sos);
        else if (a->id == PROTO_SET_TEST || a->id == PROTO_STREAM)
            assert_int_equal(a->u.cmd.u.test, b->u.cmd.u.test);
        else if (a->id != PROTO_ZERO && a->id != PROTO_SAFE)
            assert_true(a->u.cmd.u.value == b->u.cmd.u.value);
    }
}

/* Every row of the message table encodes, decodes byte by byte to the same
 * values, and its wire size is what the table says. */
static void test_every_message_round_trips(void **st)
{
    (void)st;
    proto_decoder d;
    proto_decoder_init(&d);
    for (size_t i = 0; i < proto_nmsgs; i++) {
        proto_frame f = sample_frame(proto_msgs[i].id, (uint16_t)(65530 + i)), g;
        uint8_t wire[PROTO_MAX_WIRE];
        size_t n = 0;
        assert_int_equal(proto_encode(&f, wire, sizeof wire, &n), PROTO_OK);
        assert_int_equal(wire[n - 1], 0);
        assert_null(memchr(wire, 0, n - 1));
        proto_rc rc = PROTO_NEED_MORE;
        memset(&g, 0, sizeof g); /* struct padding compares equal */
        for (size_t k = 0; k < n; k++) {
            rc = proto_decoder_push(&d, wire[k], &g);
            if (k + 1 < n)
                assert_int_equal(rc, PROTO_NEED_MORE);
        }
        assert_int_equal(rc, PROTO_OK);
        assert_frames_equal(&f, &g);
        uint8_t raw[PROTO_MAX_RAW];
        size_t m = proto_cobs_decode(wire, n - 1, raw, sizeof raw);
        size_t payload = proto_msgs[i].size;
        if (proto_msgs[i].per_item)
            payload += (size_t)PROTO_MAX_BATCH * 4 * proto_msgs[i].per_item;
        assert_int_equal(m, PROTO_HDR + payload + PROTO_CRC);
    }
    assert_int_equal(d.frames, proto_nmsgs);
    assert_int_equal(d.crc_errors + d.bad_frames, 0);
}

/* The encoder refuses ids outside the table and fields outside their domain. */
static void test_encoder_refuses_bad_frames(void **st)
{
    (void)st;
    uint8_t wire[PROTO_MAX_WIRE];
    size_t n;
    proto_frame f = sample_frame(PROTO_SAMPLES, 1);
    f.u.samples.count = 0;
    assert_int_equal(proto_encode(&f, wire, sizeof wire, &n), PROTO_E_VALUE);
    f.u.samples.count = PROTO_MAX_BATCH + 1;
    assert_int_equal(proto_encode(&f, wire, sizeof wire, &n), PROTO_E_VALUE);
    f = sample_frame(PROTO_SET_SOS, 1);
    f.u.cmd.u.sos.nsec = PROTO_SOS_MAX + 1;
    assert_int_equal(proto_encode(&f, wire, sizeof wire, &n), PROTO_E_VALUE);
    f.id = 0x7F;
    assert_int_equal(proto_encode(&f, wire, sizeof wire, &n), PROTO_E_UNKNOWN);
    f = sample_frame(PROTO_SAMPLES, 1);
    assert_int_equal(proto_encode(&f, wire, 100, &n), PROTO_E_SPACE);
}

/* A frame with a correct CRC but a payload length the table does not allow
 * (a peer on another protocol revision) is rejected, not misread. */
static void test_wrong_size_with_good_crc_is_rejected(void **st)
{
    (void)st;
    uint8_t raw[32] = {PROTO_SET_BIAS, 1, 0, 0xEF, 0xBE, 1, 2, 3}; /* 5 payload bytes, needs 10 */
    uint32_t c = proto_crc32c(0, raw, 8);
    for (int k = 0; k < 4; k++)
        raw[8 + k] = (uint8_t)(c >> (8 * k));
    proto_frame f;
    assert_int_equal(proto_decode_raw(raw, 12, &f), PROTO_E_SIZE);
    raw[0] = 0x7E;
    c = proto_crc32c(0, raw, 8);
    for (int k = 0; k < 4; k++)
        raw[8 + k] = (uint8_t)(c >> (8 * k));
    assert_int_equal(proto_decode_raw(raw, 12, &f), PROTO_E_UNKNOWN);
    assert_int_equal(proto_decode_raw(raw, 5, &f), PROTO_E_SHORT);
}

/* Build a stream of nframes SAMPLES frames whose counts encode their own
 * index, so any accepted frame can be checked against what was sent. */
static size_t build_stream(uint8_t *buf, size_t cap, int nframes, size_t *ends)
{
    size_t n = 0;
    for (int i = 0; i < nframes; i++) {
        proto_frame f = sample_frame(PROTO_SAMPLES, (uint16_t)i);
        f.u.samples.first_index = (uint32_t)i * PROTO_MAX_BATCH;
        for (int k = 0; k < PROTO_MAX_BATCH; k++)
            f.u.samples.v[k][0] = (int16_t)(i * 7 + k);
        size_t m;
        assert_int_equal(proto_encode(&f, buf + n, cap - n, &m), PROTO_OK);
        n += m;
        ends[i] = n;
    }
    return n;
}

static int frame_is_genuine(const proto_frame *g)
{
    if (g->id != PROTO_SAMPLES)
        return 0;
    proto_frame f = sample_frame(PROTO_SAMPLES, g->seq);
    f.u.samples.first_index = (uint32_t)g->seq * PROTO_MAX_BATCH;
    for (int k = 0; k < PROTO_MAX_BATCH; k++)
        f.u.samples.v[k][0] = (int16_t)(g->seq * 7 + k);
    return g->u.samples.first_index == f.u.samples.first_index && g->u.samples.count == f.u.samples.count &&
           memcmp(g->u.samples.v, f.u.samples.v, sizeof f.u.samples.v) == 0;
}

/* Random byte corruption (flips, insertions, deletions) over 400 frames:
 * every accepted frame is one that was sent, unchanged; every frame touched
 * is lost and counted (CRC or framing), and untouched frames all arrive. */
static void test_corruption_never_accepts_bad_frames(void **st)
{
    (void)st;
    enum { NF = 400 };
    static uint8_t clean[NF * PROTO_MAX_WIRE], dirty[NF * PROTO_MAX_WIRE * 2];
    size_t ends[NF];
    size_t n = build_stream(clean, sizeof clean, NF, ends);
    rng r;
    rng_seed(&r, 2024);
    size_t m = 0;
    int touched[NF] = {0};
    int fi = 0;
    for (size_t i = 0; i < n; i++) {
        while (fi < NF && i >= ends[fi])
            fi++;
        double u = rng_uniform(&r);
        if (u < 0.0005) { /* bit flip */
            dirty[m++] = clean[i] ^ (uint8_t)(1u << (rng_u64(&r) % 8));
            touched[fi] = 1;
            if (clean[i] == 0 && fi + 1 < NF)
                touched[fi + 1] = 1; /* a flipped delimiter merges two frames */
        } else if (u < 0.0008) {     /* deletion */
            touched[fi] = 1;
            if (clean[i] == 0 && fi + 1 < NF)
                touched[fi + 1] = 1; /* a lost delimiter merges two frames */
        } else if (u < 0.0011) {     /* insertion of a random byte */
            dirty[m++] = (uint8_t)rng_u64(&r);
            dirty[m++] = clean[i];
            touched[fi] = 1;
        } else {
            dirty[m++] = clean[i];
        }
    }
    proto_decoder d;
    proto_decoder_init(&d);
    proto_frame g;
    int got[NF] = {0}, accepted = 0;
    for (size_t i = 0; i < m; i++)
        if (proto_decoder_push(&d, dirty[i], &g) == PROTO_OK) {
            assert_true(frame_is_genuine(&g));
            assert_true(g.seq < NF);
            got[g.seq] = 1;
            accepted++;
        }
    int untouched = 0, ntouched = 0;
    for (int i = 0; i < NF; i++) {
        if (!touched[i]) {
            untouched++;
            assert_true(got[i]); /* resynchronised: only touched frames are lost */
        } else
            ntouched++;
    }
    assert_true(ntouched > 10); /* the scenario did inject damage */
    assert_true(d.crc_errors + d.bad_frames >= 1);
    assert_int_equal(accepted, d.frames);
    assert_true(accepted >= untouched);
}

/* A frame cut short and followed by the next one: exactly the cut frame is
 * lost; garbage with no delimiter longer than any frame is skipped. */
static void test_truncation_and_garbage_resync(void **st)
{
    (void)st;
    static uint8_t s[4 * PROTO_MAX_WIRE + 2000];
    size_t ends[3];
    uint8_t clean[3 * PROTO_MAX_WIRE];
    build_stream(clean, sizeof clean, 3, ends);
    size_t m = 0;
    for (int i = 0; i < 1000; i++)
        s[m++] = (uint8_t)(1 + i % 251); /* no delimiter: overflow path */
    s[m++] = 0;
    memcpy(s + m, clean, ends[0] - 20); /* frame 0 truncated */
    m += ends[0] - 20;
    memcpy(s + m, clean + ends[0], ends[2] - ends[0]); /* frames 1 and 2 whole */
    m += ends[2] - ends[0];
    proto_decoder d;
    proto_decoder_init(&d);
    proto_frame g;
    int seen = 0;
    uint16_t seqs[3];
    for (size_t i = 0; i < m; i++)
        if (proto_decoder_push(&d, s[i], &g) == PROTO_OK) {
            assert_true(frame_is_genuine(&g));
            seqs[seen++] = g.seq;
        }
    /* the garbage run is one error, frame 0's head glued to frame 1 another;
     * frame 2 decodes */
    assert_int_equal(seen, 1);
    assert_int_equal(seqs[0], 2);
    assert_int_equal(d.bad_frames + d.crc_errors, 2);
}

/* Sequence numbers: gaps counted, duplicates and reordered frames dropped,
 * wrap-around at 65536 is not a gap. */
static void test_sequence_gaps_duplicates_wrap(void **st)
{
    (void)st;
    proto_seq s = {0};
    uint32_t gap;
    assert_int_equal(proto_seq_check(&s, 65533, &gap), 1);
    assert_int_equal(gap, 0);
    assert_int_equal(proto_seq_check(&s, 65534, &gap), 1);
    assert_int_equal(gap, 0);
    assert_int_equal(proto_seq_check(&s, 1, &gap), 1); /* 65535 and 0 lost */
    assert_int_equal(gap, 2);
    assert_int_equal(proto_seq_check(&s, 1, &gap), 0);     /* duplicate */
    assert_int_equal(proto_seq_check(&s, 65535, &gap), 0); /* late, reordered */
    assert_int_equal(proto_seq_check(&s, 2, &gap), 1);
    assert_int_equal(gap, 0);
}

/* Duplicated and swapped frames decode (they are well formed); the
 * sequence check is what rejects them: feed a stream with frame 5 repeated
 * and frames 8/9 swapped and count what is accepted. */
static void test_duplicates_and_reorder_rejected_by_seq(void **st)
{
    (void)st;
    static uint8_t clean[12 * PROTO_MAX_WIRE], s[14 * PROTO_MAX_WIRE];
    size_t ends[12];
    build_stream(clean, sizeof clean, 12, ends);
    int order[] = {0, 1, 2, 3, 4, 5, 5, 6, 7, 9, 8, 10, 11};
    size_t m = 0;
    for (size_t k = 0; k < sizeof order / sizeof order[0]; k++) {
        int i = order[k];
        size_t a = i ? ends[i - 1] : 0;
        memcpy(s + m, clean + a, ends[i] - a);
        m += ends[i] - a;
    }
    proto_decoder d;
    proto_decoder_init(&d);
    proto_seq q = {0};
    proto_frame g;
    int accepted = 0, stale = 0;
    uint32_t gaps = 0, gap;
    uint32_t last_index = 0;
    for (size_t i = 0; i < m; i++)
        if (proto_decoder_push(&d, s[i], &g) == PROTO_OK) {
            if (proto_seq_check(&q, g.seq, &gap)) {
                if (accepted)
                    assert_true(g.u.samples.first_index > last_index); /* never backwards */
                last_index = g.u.samples.first_index;
                accepted++;
                gaps += gap;
            } else
                stale++;
        }
    assert_int_equal(accepted, 11); /* 8 arrives after 9: dropped as stale */
    assert_int_equal(stale, 2);     /* the duplicate 5 and the late 8 */
    assert_int_equal(gaps, 1);      /* 8 counted lost when 9 came */
}

/* docs/protocol.md lists the message table row for row: id, name, payload
 * size and direction exactly as proto_msgs[] has them (one source of truth). */
static void test_docs_follow_the_table(void **st)
{
    (void)st;
    FILE *f = fopen("docs/protocol.md", "rb");
    assert_non_null(f);
    static char doc[64 * 1024];
    size_t n = fread(doc, 1, sizeof doc - 1, f);
    fclose(f);
    doc[n] = 0;
    for (size_t i = 0; i < proto_nmsgs; i++) {
        const proto_msg_desc *m = &proto_msgs[i];
        char row[128];
        const char *dir = m->dir == (PROTO_DIR_C2R | PROTO_DIR_R2C) ? "both"
                          : m->dir == PROTO_DIR_C2R                 ? "C->R"
                                                                    : "R->C";
        if (m->per_item)
            snprintf(row, sizeof row, "| 0x%02X | %s | %u + %u x count x nch | %s |", m->id, m->name, m->size,
                     m->per_item, dir);
        else
            snprintf(row, sizeof row, "| 0x%02X | %s | %u | %s |", m->id, m->name, m->size, dir);
        if (!strstr(doc, row))
            fprintf(stderr, "docs/protocol.md lacks the row: %s\n", row);
        assert_non_null(strstr(doc, row));
    }
}

static const char *read_doc(void)
{
    FILE *f = fopen("docs/protocol.md", "rb");
    assert_non_null(f);
    static char doc[64 * 1024];
    size_t n = fread(doc, 1, sizeof doc - 1, f);
    fclose(f);
    doc[n] = 0;
    return doc;
}

static void doc_has(const char *doc, const char *row)
{
    if (!strstr(doc, row))
        fprintf(stderr, "docs/protocol.md lacks: %s\n", row);
    assert_non_null(strstr(doc, row));
}

/* Every number docs/protocol.md states as a constant is the code's: the
 * constants table, the sizes (PROTO_MAX_WIRE was documented as 280 while
 * the code said 272), the status, fault, heartbeat-flag and capability
 * codes, and the virtual rig's scales. */
static void test_docs_numbers_are_the_codes(void **st)
{
    (void)st;
    const char *doc = read_doc();
    char row[200];
    const struct {
        const char *name;
        double v;
    } k[] = {
        {"PROTO_VERSION", PROTO_VERSION},
        {"PROTO_CHANNELS", PROTO_CHANNELS},
        {"PROTO_MAX_BATCH", PROTO_MAX_BATCH},
        {"PROTO_SOS_MAX", PROTO_SOS_MAX},
        {"PROTO_FW_LEN", PROTO_FW_LEN},
        {"PROTO_MAX_PAYLOAD", PROTO_MAX_PAYLOAD},
        {"PROTO_MAX_RAW", PROTO_MAX_RAW},
        {"PROTO_MAX_WIRE", PROTO_MAX_WIRE},
        {"PROTO_HEARTBEAT_S", PROTO_HEARTBEAT_S},
        {"PROTO_LINK_TIMEOUT_S", PROTO_LINK_TIMEOUT_S},
        {"PROTO_WATCHDOG_S", PROTO_WATCHDOG_S},
        {"PROTO_ACK_TIMEOUT_S", PROTO_ACK_TIMEOUT_S},
        {"PROTO_RETRIES", PROTO_RETRIES},
        {"PROTO_HELLO_PERIOD_S", PROTO_HELLO_PERIOD_S},
        {"LINK_RESYNC_FRAMES", LINK_RESYNC_FRAMES},
        {"LINK_RESTART_FRAMES", LINK_RESTART_FRAMES},
        {"LINK_RESTART_UPTIME_MS", LINK_RESTART_UPTIME_MS},
        {"RIG_BATCH", RIG_BATCH},
        {"RIG_MAX_LAG_S", RIG_MAX_LAG_S},
    };
    for (size_t i = 0; i < sizeof k / sizeof k[0]; i++) {
        snprintf(row, sizeof row, "| `%s` | %g |", k[i].name, k[i].v);
        doc_has(doc, row);
    }
    snprintf(row, sizeof row, "Protocol version: **%d** (`PROTO_VERSION`)", PROTO_VERSION);
    doc_has(doc, row);
    snprintf(row, sizeof row, "272 bytes (`PROTO_MAX_WIRE`)");
    assert_int_equal(PROTO_MAX_WIRE, 272);
    doc_has(doc, row);
    snprintf(row, sizeof row, "%d + %d x %d x 2 = %d bytes", 6, PROTO_MAX_BATCH, PROTO_CHANNELS,
             PROTO_MAX_PAYLOAD);
    doc_has(doc, row);
    for (int s = 0; s < PROTO_ST_COUNT; s++) {
        snprintf(row, sizeof row, "| %d | %s |", s, proto_status_str((proto_status)s));
        doc_has(doc, row);
    }
    static const char *const fault_names[] = {"", "WATCHDOG", "CLAMP", "INTERLOCK", "TRAVEL", "OVERRUN", "MODEL"};
    assert_int_equal(PROTO_FAULT_COUNT, 7);
    for (int c = 1; c < PROTO_FAULT_COUNT; c++) {
        snprintf(row, sizeof row, "| %d | %s |", c, fault_names[c]);
        doc_has(doc, row);
    }
    assert_int_equal(PROTO_FAULT_WATCHDOG, 1);
    assert_int_equal(PROTO_FAULT_OVERRUN, 5);
    const struct {
        unsigned bit;
        const char *name;
    } flags[] = {{PROTO_HB_STREAMING, "STREAMING"}, {PROTO_HB_DRIVE, "DRIVE"}, {PROTO_HB_TRIPPED, "TRIPPED"}};
    for (size_t i = 0; i < 3; i++) {
        snprintf(row, sizeof row, "| 0x%02X | %s |", flags[i].bit, flags[i].name);
        doc_has(doc, row);
    }
    const struct {
        unsigned bit;
        const char *name;
    } caps[] = {{PROTO_CAP_ACCEL, "ACCEL"}, {PROTO_CAP_SOS, "SOS"}, {PROTO_CAP_SHAKER, "SHAKER"}};
    for (size_t i = 0; i < 3; i++) {
        snprintf(row, sizeof row, "| 0x%02X | %s:", caps[i].bit, caps[i].name);
        doc_has(doc, row);
    }
    /* the virtual rig's scales: full scale over 32767 counts, not "16 bits" */
    snprintf(row, sizeof row, "%g/32767 A, %g/32767 mm, %g/32767 N and %g/32767 m/s^2", RIG_RANGE_A, RIG_RANGE_MM,
             RIG_RANGE_N, RIG_RANGE_MS2);
    doc_has(doc, row);
    snprintf(row, sizeof row, "below the gap-closing current, %.1f A", RIG_GAP_A);
    doc_has(doc, row);
    snprintf(row, sizeof row, "within the coil rating, %.1f A", RIG_COIL_A);
    doc_has(doc, row);
    snprintf(row, sizeof row, "shaker amplitude within %.1f mm; frequency within 0..%g Hz", RIG_TRAVEL_MM,
             RIG_FREQ_MAX_HZ);
    doc_has(doc, row);
    snprintf(row, sizeof row, "plunger travel beyond +-%.1f mm", RIG_PLUNGER_MM);
    doc_has(doc, row);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc32c_check_value),
        cmocka_unit_test(test_cobs_round_trip_boundaries),
        cmocka_unit_test(test_every_message_round_trips),
        cmocka_unit_test(test_encoder_refuses_bad_frames),
        cmocka_unit_test(test_wrong_size_with_good_crc_is_rejected),
        cmocka_unit_test(test_corruption_never_accepts_bad_frames),
        cmocka_unit_test(test_truncation_and_garbage_resync),
        cmocka_unit_test(test_sequence_gaps_duplicates_wrap),
        cmocka_unit_test(test_duplicates_and_reorder_rejected_by_seq),
        cmocka_unit_test(test_docs_follow_the_table),
        cmocka_unit_test(test_docs_numbers_are_the_codes),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
