/*
 * test_fw.c - the firmware's deciding part (firmware/fw.c) on the host:
 * the rig-side rules of issue 14 and the interlocks of docs/firmware.md,
 * driven through the real protocol (frames encoded by drivers/proto.c fed
 * byte by byte, answers decoded from the TX ring), with no board.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/rng.h"
#include "core/sweep.h"
#include "drivers/rig.h"
#include "firmware/fw.h"

#define RATE 5000

typedef struct bench {
    fw f;
    uint16_t seq;
    proto_decoder dec;
    proto_frame got[256];
    int ngot;
    fw_in in;
    fw_out out;
    float max_coil, min_coil;
} bench;

static bench *bench_new(void)
{
    bench *b = calloc(1, sizeof *b);
    fw_config c = {.rate_hz = RATE, .scale = {4 / 32767.0, 2.5 / 32767.0, 500 / 32767.0, 500 / 32767.0}};
    memcpy(c.fw_name, "test-fw 1", 10);
    fw_init(&b->f, &c);
    proto_decoder_init(&b->dec);
    b->min_coil = 1e9f;
    return b;
}

static void send_raw(bench *b, proto_frame *fr)
{
    uint8_t w[PROTO_MAX_WIRE];
    size_t n;
    assert_int_equal(proto_encode(fr, w, sizeof w, &n), PROTO_OK);
    for (size_t i = 0; i < n; i++)
        fw_rx_byte(&b->f, w[i]);
}

static void send_cmd(bench *b, uint8_t id, uint16_t tag, double v)
{
    proto_frame fr = {.id = id, .seq = b->seq++};
    fr.u.cmd.id = id;
    fr.u.cmd.tag = tag;
    if (id == PROTO_SET_TEST)
        fr.u.cmd.u.test = (uint8_t)v;
    else if (id == PROTO_STREAM)
        fr.u.cmd.u.on = (uint8_t)v;
    else
        fr.u.cmd.u.value = v;
    send_raw(b, &fr);
}

static void hello(bench *b)
{
    proto_frame fr = {.id = PROTO_HELLO, .seq = b->seq++, .u.hello_version = PROTO_VERSION};
    send_raw(b, &fr);
}

/* Run n samples, collecting every frame the firmware sends and the extremes
 * of the coil command. */
static void run(bench *b, int n)
{
    for (int k = 0; k < n; k++) {
        fw_sample(&b->f, &b->in, &b->out, 0);
        if (b->out.coil_a > b->max_coil)
            b->max_coil = b->out.coil_a;
        if (b->out.coil_a < b->min_coil)
            b->min_coil = b->out.coil_a;
        uint32_t m;
        const uint8_t *p = fw_tx_peek(&b->f, &m);
        for (uint32_t i = 0; i < m; i++) {
            proto_frame fr;
            if (proto_decoder_push(&b->dec, p[i], &fr) == PROTO_OK && b->ngot < 256 && fr.id != PROTO_SAMPLES &&
                fr.id != PROTO_HEARTBEAT)
                b->got[b->ngot++] = fr;
        }
        fw_tx_take(&b->f, m);
    }
}

/* The last ACK for tag, or NULL. */
static const proto_ack *ack_for(const bench *b, uint16_t tag)
{
    for (int i = b->ngot - 1; i >= 0; i--)
        if (b->got[i].id == PROTO_ACK && b->got[i].u.ack.tag == tag)
            return &b->got[i].u.ack;
    return NULL;
}

static int count(const bench *b, uint8_t id)
{
    int n = 0;
    for (int i = 0; i < b->ngot; i++)
        n += b->got[i].id == id;
    return n;
}

static const proto_fault *last_fault(const bench *b, uint8_t code)
{
    for (int i = b->ngot - 1; i >= 0; i--)
        if (b->got[i].id == PROTO_FAULT && b->got[i].u.fault.code == code)
            return &b->got[i].u.fault;
    return NULL;
}

/* One source of truth: the firmware's descriptor carries the virtual rig's
 * limits (core/sweep.h's interlock table and the rig's plunger trip), so the
 * console refuses exactly what both rigs refuse. */
static void test_descriptor_limits_are_the_rigs(void **st)
{
    (void)st;
    bench *b = bench_new();
    const proto_desc *d = fw_desc(&b->f);
    assert_true(d->coil_limit_a == RIG_COIL_A && d->gap_current_a == RIG_GAP_A);
    assert_true(d->travel_mm == RIG_TRAVEL_MM && d->freq_max_hz == RIG_FREQ_MAX_HZ);
    assert_true(d->plunger_travel_mm == RIG_PLUNGER_MM && FW_PLUNGER_MM == RIG_PLUNGER_MM);
    assert_int_equal(d->version, PROTO_VERSION);
    assert_int_equal(d->nchannels, 4);
    assert_int_equal(d->max_batch, RIG_BATCH);
    free(b);
}

/* Issue 14: before the first HELLO nothing moves and nothing streams:
 * commands are ignored (no ACK), and the coil stays at 0 A. */
static void test_power_on_is_safe(void **st)
{
    (void)st;
    bench *b = bench_new();
    send_cmd(b, PROTO_SET_TEST, 1, 1);
    send_cmd(b, PROTO_SET_BIAS, 2, 1.0);
    send_cmd(b, PROTO_SET_OSC, 3, 0.4);
    send_cmd(b, PROTO_SET_FREQ, 4, 40);
    send_cmd(b, PROTO_STREAM, 5, 1);
    run(b, 100);
    assert_int_equal(count(b, PROTO_ACK), 0);
    assert_int_equal(b->f.st.ignored, 5);
    assert_true(b->max_coil == 0.0f);
    assert_int_equal(b->f.streaming, 0);
    /* after a HELLO the same commands are obeyed */
    hello(b);
    send_cmd(b, PROTO_SET_BIAS, 6, 1.0);
    run(b, 10);
    assert_int_equal(count(b, PROTO_DESCRIPTOR), 1);
    assert_non_null(ack_for(b, 6));
    assert_int_equal(ack_for(b, 6)->status, PROTO_ST_OK);
    assert_true(fabsf(b->out.coil_a - 1.0f) < 1e-6f);
    free(b);
}

/* Issue 14: the watchdog is armed from boot: 0.3 s of silence after power-on
 * raises WATCHDOG even before any console; a HELLO clears it. */
static void test_watchdog_armed_from_boot(void **st)
{
    (void)st;
    bench *b = bench_new();
    run(b, (int)(0.31 * RATE));
    const proto_fault *w = last_fault(b, PROTO_FAULT_WATCHDOG);
    assert_non_null(w);
    assert_int_equal(w->active, 1);
    assert_true(w->value > 0.3 && w->value < 0.32);
    assert_true(w->limit == PROTO_WATCHDOG_S);
    hello(b);
    run(b, 2);
    assert_int_equal(last_fault(b, PROTO_FAULT_WATCHDOG)->active, 0);
    free(b);
}

/* The watchdog zeroes the coil 0.3 s after the console falls silent, and the
 * drive stays off when the console speaks again (until commanded). */
static void test_watchdog_zeroes_coil(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    send_cmd(b, PROTO_SET_TEST, 1, 1);
    send_cmd(b, PROTO_SET_BIAS, 2, 1.0);
    send_cmd(b, PROTO_SET_OSC, 3, 0.4);
    send_cmd(b, PROTO_SET_FREQ, 4, 40);
    run(b, 200);
    assert_true(b->max_coil > 1.39f);
    int k = 200;
    while (b->out.coil_a != 0 && k < RATE)
        run(b, 1), k++;
    assert_true(k >= (int)(0.3 * RATE) - 10 && k <= (int)(0.3 * RATE) + 2);
    run(b, RATE / 2);
    assert_true(b->out.coil_a == 0.0f);
    proto_frame hb = {.id = PROTO_HEARTBEAT, .seq = b->seq++};
    send_raw(b, &hb);
    run(b, 100);
    assert_int_equal(last_fault(b, PROTO_FAULT_WATCHDOG)->active, 0);
    assert_true(b->out.coil_a == 0.0f);
    free(b);
}

/* Issue 14: a repeated tag is re-ACKed, not executed twice; a stale or
 * repeated seq is never executed (re-ACKed when it repeats the last command). */
static void test_seq_and_tag_checked(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    send_cmd(b, PROTO_SET_TEST, 1, 1);
    send_cmd(b, PROTO_SET_BIAS, 2, 1.0);
    run(b, 2);
    uint32_t refused = b->f.st.refused;
    /* the same frame again, same seq: stale, answered with the old ACK */
    b->seq--;
    send_cmd(b, PROTO_SET_BIAS, 2, 1.0);
    run(b, 2);
    assert_int_equal(b->f.st.stale, 1);
    assert_int_equal(b->f.st.reacks, 1);
    /* an old seq carrying a new command: dropped, never executed */
    b->seq -= 3;
    send_cmd(b, PROTO_SET_BIAS, 9, 0.2);
    b->seq += 2;
    run(b, 2);
    assert_int_equal(b->f.st.stale, 2);
    assert_null(ack_for(b, 9));
    assert_true(fabsf(b->f.bias - 1.0f) < 1e-6f);
    /* a fresh seq with the last tag (a resend after a lost ACK): re-ACKed */
    send_cmd(b, PROTO_SET_BIAS, 2, 1.7);
    run(b, 2);
    assert_int_equal(b->f.st.reacks, 2);
    assert_true(fabsf(b->f.bias - 1.0f) < 1e-6f);
    assert_int_equal(b->f.st.refused, refused);
    free(b);
}

/* Issue 14: SET_FREQ 0 with an oscillation stops it at its centre (no DC
 * offset: the coil carries exactly the bias), and the ACK's detail names the
 * suspended amplitude; a new frequency resumes it. */
static void test_set_freq_zero_stops_oscillation(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    send_cmd(b, PROTO_SET_TEST, 1, 1);
    send_cmd(b, PROTO_SET_BIAS, 2, 1.0);
    send_cmd(b, PROTO_SET_OSC, 3, 0.3);
    send_cmd(b, PROTO_SET_FREQ, 4, 37);
    run(b, 1234); /* stop at an arbitrary phase */
    send_cmd(b, PROTO_SET_FREQ, 5, 0);
    run(b, 1);
    b->max_coil = 0, b->min_coil = 1e9f;
    run(b, 500);
    assert_true(b->max_coil == 1.0f && b->min_coil == 1.0f);
    const proto_ack *a = ack_for(b, 5);
    assert_int_equal(a->status, PROTO_ST_OK);
    assert_true(fabs(a->detail - 0.3) < 1e-6);
    send_cmd(b, PROTO_SET_FREQ, 6, 50);
    b->max_coil = 0;
    run(b, 500);
    assert_true(b->max_coil > 1.29f);
    free(b);
}

/* Every interlock refuses with its status and raises FAULT INTERLOCK with
 * the quantity actually compared and the limit (docs/firmware.md). */
static void test_interlocks_report_what_they_compared(void **st)
{
    (void)st;
    struct {
        uint8_t id;
        double v;
        proto_status want;
        double value, limit;
    } cases[] = {
        {PROTO_SET_OSC, 0.9, PROTO_ST_INTERLOCK, 2.1, SWEEP_IL_GAP_A},   /* bias 1.2 + osc vs the gap */
        {PROTO_SET_OSC, 1.3, PROTO_ST_INTERLOCK, 1.3, 1.2},              /* osc vs the bias */
        {PROTO_SET_BIAS, 0.4, PROTO_ST_INTERLOCK, 0.4, 0.5},             /* bias vs osc 0.5 */
        {PROTO_SET_BIAS, 1.6, PROTO_ST_INTERLOCK, 2.1, SWEEP_IL_GAP_A},  /* bias + osc vs the gap */
        {PROTO_SET_BIAS, 2.5, PROTO_ST_RANGE, 3.0, MOUNT_COIL_RATING_A}, /* bias + osc vs the rating */
        {PROTO_SET_FREQ, 300, PROTO_ST_RANGE, 300, SWEEP_IL_FREQ_MAX_HZ},
        {PROTO_SET_SHAKER, 2.5, PROTO_ST_RANGE, 2.5, SWEEP_IL_SHAKER_MM},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        bench *b = bench_new();
        hello(b);
        send_cmd(b, PROTO_SET_TEST, 1, 1);
        send_cmd(b, PROTO_SET_BIAS, 2, cases[i].id == PROTO_SET_OSC ? 1.2 : 1.0);
        if (cases[i].id == PROTO_SET_BIAS)
            send_cmd(b, PROTO_SET_OSC, 3, 0.5);
        send_cmd(b, cases[i].id, 10, cases[i].v);
        run(b, 2);
        const proto_ack *a = ack_for(b, 10);
        assert_non_null(a);
        assert_int_equal(a->status, cases[i].want);
        assert_true(fabs(a->detail - cases[i].limit) < 1e-6);
        const proto_fault *f = last_fault(b, PROTO_FAULT_INTERLOCK);
        assert_non_null(f);
        assert_true(fabs(f->value - cases[i].value) < 1e-6);
        assert_true(fabs(f->limit - cases[i].limit) < 1e-6);
        free(b);
    }
}

/* Malformed set-points (NaN, negative, a controller with a0 != 1 or too many
 * sections) are refused as bad arguments and change nothing. */
static void test_bad_arguments_change_nothing(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    send_cmd(b, PROTO_SET_BIAS, 1, NAN);
    send_cmd(b, PROTO_SET_BIAS, 2, -1);
    send_cmd(b, PROTO_SET_OSC, 3, INFINITY);
    send_cmd(b, PROTO_SET_TEST, 4, 7);
    proto_frame fr = {.id = PROTO_SET_SOS, .seq = b->seq++};
    fr.u.cmd.id = PROTO_SET_SOS;
    fr.u.cmd.tag = 5;
    fr.u.cmd.u.sos.nsec = 1;
    fr.u.cmd.u.sos.gain = 1;
    fr.u.cmd.u.sos.a[0][0] = 2;
    send_raw(b, &fr);
    run(b, 3);
    assert_int_equal(ack_for(b, 1)->status, PROTO_ST_BADARG);
    assert_int_equal(ack_for(b, 2)->status, PROTO_ST_BADARG);
    assert_int_equal(ack_for(b, 3)->status, PROTO_ST_BADARG);
    assert_int_equal(ack_for(b, 4)->status, PROTO_ST_UNSUPPORTED);
    assert_int_equal(ack_for(b, 5)->status, PROTO_ST_BADARG);
    assert_true(b->f.bias == 0 && b->f.osc == 0 && b->f.nsec == 0);
    free(b);
}

/* A controller asking for more than the rating is clamped to [0, 2.6 A] and
 * raises CLAMP with the commanded current; the coil command never leaves the
 * range whatever the displacement does. */
static void test_controller_is_clamped(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    send_cmd(b, PROTO_SET_TEST, 1, 2);
    send_cmd(b, PROTO_SET_BIAS, 2, 1.0);
    proto_frame fr = {.id = PROTO_SET_SOS, .seq = b->seq++};
    fr.u.cmd.id = PROTO_SET_SOS;
    fr.u.cmd.tag = 3;
    fr.u.cmd.u.sos.nsec = 1;
    fr.u.cmd.u.sos.gain = 50; /* 50 A/mm */
    fr.u.cmd.u.sos.b[0][0] = 1;
    fr.u.cmd.u.sos.a[0][0] = 1;
    send_raw(b, &fr);
    run(b, 2);
    assert_int_equal(ack_for(b, 3)->status, PROTO_ST_OK);
    for (int k = 0; k < 2000; k++) {
        b->in.ch[1] = (int16_t)(k % 2 ? 20000 : -20000); /* +-1.5 mm */
        run(b, 1);
    }
    assert_true(b->max_coil == (float)MOUNT_COIL_RATING_A);
    assert_true(b->min_coil == 0.0f);
    const proto_fault *c = last_fault(b, PROTO_FAULT_CLAMP);
    assert_non_null(c);
    assert_true(c->value > MOUNT_COIL_RATING_A || c->value < 0);
    free(b);
}

/* Plunger travel beyond the limit turns the drive off (TRAVEL, with x_s). */
static void test_travel_turns_drive_off(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    send_cmd(b, PROTO_SET_BIAS, 1, 1.0);
    run(b, 2);
    b->in.plunger_mm = -3.2f;
    run(b, 1);
    assert_true(b->out.coil_a == 0.0f);
    const proto_fault *t = last_fault(b, PROTO_FAULT_TRAVEL);
    assert_non_null(t);
    assert_true(fabs(t->value + 3.2) < 1e-6 && t->limit == FW_PLUNGER_MM);
    free(b);
}

/* Streaming: consecutive SAMPLES indices with no gap, tare applied, and an
 * ACK's sample_index is the first sample taken with the command in effect. */
static void test_stream_tare_and_ack_index(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    b->in.ch[1] = 1000;
    b->in.ch[2] = -500;
    run(b, 3000);
    send_cmd(b, PROTO_ZERO, 1, 0);
    send_cmd(b, PROTO_STREAM, 2, 1);
    uint32_t want = b->f.index;
    /* the drive held until the next reading names that reading's index (the
     * emulated plant's session clock): the first streamed sample, stamped want */
    assert_int_equal(b->out.next_index, want);
    run(b, 1);
    assert_int_equal(b->out.next_index, want + 1);
    /* the first sample whose readings follow the command: the next one */
    assert_int_equal(ack_for(b, 2)->sample_index, want + 1);
    /* read the samples directly off the ring */
    proto_decoder d;
    proto_decoder_init(&d);
    uint32_t next = want, nsamp = 0;
    for (int k = 0; k < 500; k++) {
        uint32_t held = b->out.next_index;
        fw_sample(&b->f, &b->in, &b->out, 0);
        assert_int_equal(b->out.next_index, held + 1);
        uint32_t m;
        const uint8_t *p = fw_tx_peek(&b->f, &m);
        for (uint32_t i = 0; i < m; i++) {
            proto_frame fr;
            if (proto_decoder_push(&d, p[i], &fr) == PROTO_OK && fr.id == PROTO_SAMPLES) {
                assert_int_equal(fr.u.samples.first_index, next);
                for (int j = 0; j < fr.u.samples.count; j++) {
                    assert_true(abs(fr.u.samples.v[j][1]) <= 4 && abs(fr.u.samples.v[j][2]) <= 4);
                }
                next += fr.u.samples.count;
                nsamp += fr.u.samples.count;
            }
        }
        fw_tx_take(&b->f, m);
    }
    assert_true(nsamp >= 475);
    free(b);
}

/* A hostile console: random garbage, bit-flipped and random valid commands
 * at a flood rate; the coil command never leaves [0, rating], and bias + osc
 * never reaches the gap current. */
static void test_hostile_console_never_drives_outside_limits(void **st)
{
    (void)st;
    bench *b = bench_new();
    rng r;
    rng_seed(&r, 18);
    hello(b);
    for (int round = 0; round < 3000; round++) {
        int kind = (int)(rng_u64(&r) % 4);
        if (kind == 0) {
            for (int i = 0; i < 40; i++)
                fw_rx_byte(&b->f, (uint8_t)rng_u64(&r));
        } else {
            static const uint8_t ids[] = {PROTO_SET_TEST, PROTO_SET_BIAS,   PROTO_SET_OSC,
                                          PROTO_SET_FREQ, PROTO_SET_SHAKER, PROTO_STREAM,
                                          PROTO_SAFE,     PROTO_ZERO,       PROTO_HELLO};
            uint8_t id = ids[rng_u64(&r) % sizeof ids];
            double v = (rng_uniform(&r) * 6 - 1) * (kind == 3 ? 1e3 : 1);
            if (id == PROTO_SET_TEST)
                v = (double)(rng_u64(&r) % 5);
            if (id == PROTO_HELLO)
                hello(b);
            else
                send_cmd(b, id, (uint16_t)rng_u64(&r), v);
            if (kind == 2)
                b->seq -= (uint16_t)(rng_u64(&r) % 4); /* stale and repeated seqs */
        }
        b->in.ch[1] = (int16_t)(rng_u64(&r) % 65535 - 32767);
        run(b, 1 + (int)(rng_u64(&r) % 8));
        assert_true(b->out.coil_a >= 0.0f && b->out.coil_a <= (float)MOUNT_COIL_RATING_A);
        assert_true(b->f.bias + b->f.osc < (float)SWEEP_IL_GAP_A);
        assert_true(b->f.osc == 0 || b->f.osc < b->f.bias);
        assert_true(fabsf(b->out.shaker_mm) <= (float)SWEEP_IL_SHAKER_MM);
    }
    assert_true(b->f.dec.crc_errors + b->f.dec.bad_frames > 0);
    free(b);
}

/* Scenario (issue 22): the board's measured cycles of fw_sample (DWT) are
 * reported by an accepted STREAM 0's ACK, as the most since STREAM 1; none
 * measured (QEMU, no counter) says 0; notes while not streaming count for
 * nothing, and a new STREAM 1 starts afresh. */
static void test_stream_off_reports_cycles(void **st)
{
    (void)st;
    bench *b = bench_new();
    hello(b);
    run(b, 10);
    fw_note_cycles(&b->f, 9999); /* not streaming: ignored */
    send_cmd(b, PROTO_STREAM, 1, 1);
    run(b, 5);
    fw_note_cycles(&b->f, 700);
    fw_note_cycles(&b->f, 1200);
    fw_note_cycles(&b->f, 900);
    send_cmd(b, PROTO_STREAM, 2, 0);
    run(b, 2);
    assert_non_null(ack_for(b, 2));
    assert_int_equal(ack_for(b, 2)->status, PROTO_ST_OK);
    assert_true(ack_for(b, 2)->detail == 1200);
    send_cmd(b, PROTO_STREAM, 3, 1);
    run(b, 5);
    send_cmd(b, PROTO_STREAM, 4, 0);
    run(b, 2);
    assert_true(ack_for(b, 4)->detail == 0); /* nothing measured: absent */
    free(b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_descriptor_limits_are_the_rigs),
        cmocka_unit_test(test_power_on_is_safe),
        cmocka_unit_test(test_watchdog_armed_from_boot),
        cmocka_unit_test(test_watchdog_zeroes_coil),
        cmocka_unit_test(test_seq_and_tag_checked),
        cmocka_unit_test(test_set_freq_zero_stops_oscillation),
        cmocka_unit_test(test_interlocks_report_what_they_compared),
        cmocka_unit_test(test_bad_arguments_change_nothing),
        cmocka_unit_test(test_controller_is_clamped),
        cmocka_unit_test(test_travel_turns_drive_off),
        cmocka_unit_test(test_stream_tare_and_ack_index),
        cmocka_unit_test(test_stream_off_reports_cycles),
        cmocka_unit_test(test_hostile_console_never_drives_outside_limits),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
