/*
 * test_link.c - the console's link to a rig over real pseudo-terminals.
 *
 * Every scenario runs the real virtual rig (drivers/rig.c) on its own pty
 * and the real link (drivers/link.c) on the other end; the hostile ones put
 * a relay between two pty pairs that corrupts, drops, duplicates and
 * reorders bytes, or goes silent, while the test watches what the link
 * accepts and counts.  No assertion depends on timing: latencies are
 * printed, and "within" bounds are taken from the rig's sample clock.
 */
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <setjmp.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "bench/hooks.h"
#include "core/mount.h"
#include "core/rng.h"
#include "core/sine.h"
#include "drivers/link.h"
#include "drivers/pty.h"
#include "drivers/rig.h"
#include "drivers/serial.h"

/* Poll the link for secs seconds (wall), draining samples into *buf (cap). */
static size_t run_for(ml_link *l, double secs, link_sample *buf, size_t cap, int *events)
{
    size_t n = 0;
    double t0 = link_now();
    while (link_now() - t0 < secs) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, link_fd(l) >= 0, 10);
        int ev = link_poll(l, link_now(), NULL);
        if (events)
            *events |= ev;
        link_sample tmp[1024];
        size_t k;
        while ((k = link_read_samples(l, tmp, 1024)) > 0) {
            for (size_t i = 0; i < k && buf && n < cap; i++)
                buf[n++] = tmp[i];
            if (!buf)
                n += k;
        }
    }
    return n;
}

static rig *start_rig(int noise, const effect_set *eff)
{
    rig_opts o = rig_opts_default();
    o.noise = noise;
    if (eff)
        o.effects = *eff;
    rig *r;
    ml_err e = {0};
    assert_int_equal(rig_new(&r, &o, &e), ML_OK);
    assert_int_equal(rig_start(r, &e), ML_OK);
    return r;
}

static ml_link *open_link(const char *port, int no_heartbeat)
{
    link_opts o = link_opts_default();
    o.no_heartbeat = no_heartbeat;
    ml_link *l = NULL;
    ml_err e = {0};
    ml_status st = link_open(&l, port, &o, &e);
    if (st != ML_OK)
        fprintf(stderr, "link_open: %s\n", e.msg);
    assert_int_equal(st, ML_OK);
    return l;
}

static void cmd_ok(ml_link *l, proto_cmd c)
{
    ml_err e = {0};
    ml_status st = link_command(l, &c, 3.0, NULL, &e);
    if (st != ML_OK)
        fprintf(stderr, "command: %s\n", e.msg);
    assert_int_equal(st, ML_OK);
}

/* Handshake over a real pty: the descriptor arrives intact and says what
 * the rig is (protocol version, 5 channels, 10 kHz, the coil's 2.6 A). */
static void test_handshake_descriptor(void **st)
{
    (void)st;
    rig *r = start_rig(1, NULL);
    ml_link *l = open_link(rig_port(r), 0);
    const proto_desc *d = link_desc(l);
    assert_non_null(d);
    assert_int_equal(link_state_of(l), LINK_UP);
    assert_int_equal(d->version, PROTO_VERSION);
    assert_int_equal(d->nchannels, 5); /* issue 24: the engine force F_e, last */
    assert_int_equal(proto_channel_fe(d), 4);
    assert_int_equal(d->rate_hz, 10000);
    assert_true(d->coil_limit_a == RIG_COIL_A && d->gap_current_a == RIG_GAP_A);
    assert_string_equal(d->fw, "mountlab-vrig 1");
    link_close(l);
    rig_free(r);
}

/* Commands are acknowledged; refusals come back as the right ml_status with
 * the limit, and an interlock refusal also raises a FAULT frame. */
static void test_commands_acked_and_refused(void **st)
{
    (void)st;
    rig *r = start_rig(1, NULL);
    ml_link *l = open_link(rig_port(r), 0);
    cmd_ok(l, link_cmd_test(TEST_ACTUATOR));
    cmd_ok(l, link_cmd_value(PROTO_SET_BIAS, 1.0));
    link_ack a;
    ml_err e = {0};
    proto_cmd c = link_cmd_value(PROTO_SET_OSC, 1.0); /* osc == bias */
    assert_int_equal(link_command(l, &c, 3.0, &a, &e), ML_EINTERLOCK);
    assert_int_equal(a.rig_status, PROTO_ST_INTERLOCK);
    assert_non_null(strstr(e.msg, "SET_OSC 1 A"));
    c = link_cmd_value(PROTO_SET_BIAS, 3.0); /* above the coil rating */
    assert_int_equal(link_command(l, &c, 3.0, &a, &e), ML_ERANGE);
    assert_true(a.detail == RIG_COIL_A);
    cmd_ok(l, link_cmd_value(PROTO_SET_BIAS, 1.7));
    c = link_cmd_value(PROTO_SET_OSC, 0.5); /* 2.2 A: over the gap current, within the rating */
    assert_int_equal(link_command(l, &c, 3.0, &a, &e), ML_EINTERLOCK);
    assert_true(a.detail == RIG_GAP_A);
    c = link_cmd_value(PROTO_SET_OSC, 1.0); /* 2.7 A: over the coil rating */
    assert_int_equal(link_command(l, &c, 3.0, &a, &e), ML_ERANGE);
    c = link_cmd_value(PROTO_SET_FREQ, NAN);
    assert_int_equal(link_command(l, &c, 3.0, &a, &e), ML_EINVAL);
    c = link_cmd_test((mount_test)7);
    assert_int_equal(link_command(l, &c, 3.0, &a, &e), ML_EINVAL);
    cmd_ok(l, link_cmd_value(PROTO_SET_OSC, 0.2));
    int ev = 0;
    run_for(l, 0.3, NULL, 0, &ev);
    /* every refusal by a limit raises its FAULT, with the quantity the rule
       compared: bias + oscillation (2.2 A) against the gap, not the bias */
    proto_fault f;
    int interlocks = 0, gap = 0;
    while (link_next_fault(l, &f)) {
        interlocks += f.code == PROTO_FAULT_INTERLOCK && f.active;
        if (f.code == PROTO_FAULT_INTERLOCK && f.limit == RIG_GAP_A) {
            assert_true(fabs(f.value - 2.2) < 1e-12);
            gap++;
        }
    }
    assert_int_equal(interlocks, 4);
    assert_int_equal(gap, 1);
    link_close(l);
    rig_free(r);
}

/* A stream at the full 10 kHz for 2 s over a clean pty: every sample
 * arrives, on the rig's exact time grid, with zero drops and zero CRC
 * errors; and the actuator test's force per ampere at 40 Hz matches the
 * closed-form eq. 4.24 (mount_c_ftis) within 1% in magnitude and 1 degree. */
static void test_full_rate_stream_and_actuator_physics(void **st)
{
    (void)st;
    rig *r = start_rig(1, NULL);
    ml_link *l = open_link(rig_port(r), 0);
    cmd_ok(l, link_cmd_test(TEST_ACTUATOR));
    cmd_ok(l, link_cmd_value(PROTO_SET_BIAS, 1.0));
    cmd_ok(l, link_cmd_value(PROTO_SET_OSC, 0.4));
    cmd_ok(l, link_cmd_value(PROTO_SET_FREQ, 40));
    cmd_ok(l, link_cmd_stream(1));
    static link_sample s[40000];
    size_t n = run_for(l, 2.0, s, 40000, NULL);
    link_stats ls;
    link_get_stats(l, &ls);
    fprintf(stderr, "# streamed %zu samples, %llu frames, %llu bytes\n", n, (unsigned long long)ls.frames,
            (unsigned long long)ls.bytes_rx);
    assert_true(n > 5000);
    assert_int_equal(ls.crc_errors, 0);
    assert_int_equal(ls.bad_frames, 0);
    assert_int_equal(ls.dropped, 0);
    assert_int_equal(ls.samples_lost, 0);
    assert_int_equal(ls.ring_overflow, 0);
    for (size_t k = 1; k < n; k++)
        assert_true(fabs(s[k].t - s[k - 1].t - 1e-4) < 1e-9);
    /* fit after the set-points' transient (0.5 s: the fluid's slow modes) */
    static double t[40000], fi[40000], ff[40000];
    size_t m = 0;
    for (size_t k = 0; k < n; k++)
        if (s[k].t >= s[0].t + 0.5) {
            t[m] = s[k].t;
            fi[m] = s[k].current_a;
            ff[m] = s[k].force_n;
            m++;
        }
    n = m;
    sine_fit fc, fF;
    ml_err e = {0};
    assert_int_equal(sine_fit_channel(t, fi, n, 40, 3, &fc, &e), ML_OK);
    assert_int_equal(sine_fit_channel(t, ff, n, 40, 3, &fF, &e), ML_OK);
    double complex h = sine_ratio(&fF, 0, &fc, NULL);
    mount_params p = params_nominal();
    double complex want = mount_c_ftis(&p, I * 2 * M_PI * 40);
    fprintf(stderr, "# F/I at 40 Hz: measured %.4f N/A at %.2f deg, model %.4f at %.2f\n", cabs(h),
            carg(h) * 180 / M_PI, cabs(want), carg(want) * 180 / M_PI);
    assert_true(fabs(cabs(fc.ph[0]) - 0.4) < 0.004);
    assert_true(fabs(cabs(h) / cabs(want) - 1) < 0.01);
    assert_true(fabs(carg(h / want)) * 180 / M_PI < 1);
    link_close(l);
    rig_free(r);
}

/* --- a relay between two pty pairs --------------------------------------------------- */

enum { RELAY_PASS, RELAY_CORRUPT, RELAY_SILENT, RELAY_DROP_C2R };

typedef struct relay {
    int up;          /* the rig's pty, as a client */
    int down, keep;  /* the console's pty pair (master + kept slave) */
    char path[128];  /* what the link opens */
    atomic_int mode; /* RELAY_*, set by the test while the relay runs */
    atomic_int stop;
    rng r;
    pthread_t th;
    unsigned long long flipped, deleted, duplicated, reordered;
} relay;

static void write_all(int fd, const uint8_t *b, size_t n)
{
    while (n) {
        ssize_t w = pty_write(fd, b, n, NULL);
        if (w < 0)
            return;
        if (w == 0) {
            struct pollfd p = {fd, POLLOUT, 0};
            poll(&p, 1, 5);
            continue;
        }
        b += w;
        n -= (size_t)w;
    }
}

/* Damage a chunk: per byte, bit flips, deletions, duplications; per chunk,
 * sometimes held back and sent after the next one (reordering). */
static size_t mangle(relay *x, const uint8_t *in, size_t n, uint8_t *out, double p)
{
    size_t m = 0;
    for (size_t i = 0; i < n; i++) {
        double u = rng_uniform(&x->r);
        if (u < p) {
            out[m++] = in[i] ^ (uint8_t)(1u << (rng_u64(&x->r) % 8));
            x->flipped++;
        } else if (u < 2 * p) {
            x->deleted++;
        } else if (u < 3 * p) {
            out[m++] = in[i];
            out[m++] = in[i];
            x->duplicated++;
        } else
            out[m++] = in[i];
    }
    return m;
}

static void *relay_main(void *arg)
{
    relay *x = arg;
    uint8_t buf[4096], out[8192 + 4096], held[8192 + 4096];
    size_t nheld = 0;
    while (!x->stop) {
        struct pollfd p[2] = {{x->up, POLLIN, 0}, {x->down, POLLIN, 0}};
        poll(p, 2, 10);
        for (int dir = 0; dir < 2; dir++) {
            int from = dir == 0 ? x->up : x->down, to = dir == 0 ? x->down : x->up;
            ssize_t n = pty_read(from, buf, sizeof buf, NULL);
            if (n <= 0 || x->mode == RELAY_SILENT || (x->mode == RELAY_DROP_C2R && dir == 1))
                continue;
            if (x->mode == RELAY_PASS) {
                write_all(to, buf, (size_t)n);
                continue;
            }
            /* rig -> console heavily, console -> rig lightly (resends must cope) */
            size_t m = mangle(x, buf, (size_t)n, out, dir == 0 ? 2e-4 : 3e-3);
            if (dir == 0 && nheld == 0 && m < sizeof held && rng_uniform(&x->r) < 0.02) {
                memcpy(held, out, m); /* hold this chunk back: it goes after the next */
                nheld = m;
                x->reordered++;
                continue;
            }
            write_all(to, out, m);
            if (dir == 0 && nheld) {
                write_all(to, held, nheld);
                nheld = 0;
            }
            if (dir == 0 && rng_uniform(&x->r) < 0.01) {
                write_all(to, out, m); /* a whole chunk delivered twice */
                x->duplicated++;
            }
        }
    }
    return NULL;
}

static void relay_start(relay *x, const char *rig_path)
{
    memset(x, 0, sizeof *x);
    ml_err e = {0};
    assert_int_equal(pty_open(rig_path, &x->up, &e), ML_OK);
    assert_int_equal(pty_open_pair(&x->down, &x->keep, x->path, sizeof x->path, &e), ML_OK);
    rng_seed(&x->r, 99);
    assert_int_equal(pthread_create(&x->th, NULL, relay_main, x), 0);
}

static void relay_stop(relay *x)
{
    x->stop = 1;
    pthread_join(x->th, NULL);
    pty_close(x->up);
    pty_close(x->down);
    pty_close(x->keep);
}

/* Corrupted, dropped, duplicated and reordered bytes in both directions for
 * 3 s of streaming.  The rig is idle with its noise off, so every genuine
 * sample is exactly zero: any damaged sample that slipped through would show.
 * No bad sample is accepted, no sample is seen twice or out of order, every
 * loss is counted (CRC, framing, sequence gaps, sample gaps), commands
 * still get through by resending, and the link stays up by itself. */
static void test_hostile_relay_no_bad_sample_every_loss_counted(void **st)
{
    (void)st;
    rig *r = start_rig(0, NULL);
    relay x;
    relay_start(&x, rig_port(r));
    ml_link *l = open_link(x.path, 0);
    cmd_ok(l, link_cmd_stream(1));
    x.mode = RELAY_CORRUPT;
    static link_sample s[60000];
    size_t n = 0;
    int commands_ok = 0;
    for (int round = 0; round < 24; round++) {
        n += run_for(l, 0.125, s + n, 60000 - n, NULL);
        proto_cmd c = link_cmd_value(PROTO_SET_FREQ, 10 + round);
        ml_err e = {0};
        commands_ok += link_command(l, &c, 5.0, NULL, &e) == ML_OK;
    }
    x.mode = RELAY_PASS;
    n += run_for(l, 0.3, s + n, 60000 - n, NULL);
    link_stats ls;
    link_get_stats(l, &ls);
    fprintf(stderr,
            "# relay: %llu flips, %llu deletions, %llu duplications, %llu reorders; link: %zu samples, "
            "%llu crc, %llu bad, %llu dropped, %llu stale, %llu samples lost, %llu retries, state %s\n",
            x.flipped, x.deleted, x.duplicated, x.reordered, n, (unsigned long long)ls.crc_errors,
            (unsigned long long)ls.bad_frames, (unsigned long long)ls.dropped, (unsigned long long)ls.stale,
            (unsigned long long)ls.samples_lost, (unsigned long long)ls.retries, link_state_str(ls.state));
    assert_true(x.flipped + x.deleted > 20); /* the scenario did damage the stream */
    assert_true(n > 1000);
    for (size_t k = 0; k < n; k++) {
        assert_true(s[k].current_a == 0 && s[k].disp_mm == 0 && s[k].force_n == 0 && s[k].accel_ms2 == 0);
        if (k)
            assert_true(s[k].t > s[k - 1].t); /* never twice, never backwards */
    }
    /* accounting: samples received + samples lost spans the whole index range */
    uint64_t span = (uint64_t)llround((s[n - 1].t - s[0].t) * 1e4) + 1;
    assert_true(ls.samples + 0 >= n);
    assert_true(n + ls.samples_lost >= span);
    assert_true(ls.crc_errors + ls.bad_frames > 0);
    assert_true(ls.dropped > 0 && ls.samples_lost > 0);
    assert_true(ls.stale > 0);
    /* transport damage is caught by the CRC and the sequence numbers: it never
       looks like a rig breaking the protocol or restarting */
    assert_int_equal(ls.proto_errors, 0);
    assert_int_equal(ls.resyncs, 0);
    assert_int_equal(ls.rig_restarts, 0);
    /* commands were damaged and resent; the few that lost all five tries
     * were reported failed, none silently */
    assert_true(commands_ok >= 20);
    assert_int_equal(commands_ok + (int)ls.cmd_failed, 24);
    assert_int_equal(link_state_of(l), LINK_UP);
    /* a command whose first sending is lost for sure gets through by resend */
    uint64_t retries0 = ls.retries;
    x.mode = RELAY_DROP_C2R;
    uint16_t tag;
    proto_cmd c = link_cmd_value(PROTO_SET_FREQ, 33);
    ml_err e = {0};
    assert_int_equal(link_send(l, &c, &tag, &e), ML_OK);
    run_for(l, 0.15, NULL, 0, NULL);
    x.mode = RELAY_PASS;
    link_ack a = {0};
    int got = 0;
    for (int i = 0; i < 100 && !got; i++) {
        run_for(l, 0.02, NULL, 0, NULL);
        while (!got && link_next_ack(l, &a))
            got = a.tag == tag;
    }
    assert_true(got);
    assert_int_equal(a.status, ML_OK);
    link_get_stats(l, &ls);
    assert_true(ls.retries > retries0);
    link_close(l);
    relay_stop(&x);
    rig_free(r);
}

/* The rig goes silent (relay drops everything): the link reports LOST by
 * heartbeat timeout, and when the rig is back it reconnects by itself,
 * redoes the handshake and streams again. */
static void test_silent_rig_lost_then_reconnects(void **st)
{
    (void)st;
    rig *r = start_rig(1, NULL);
    relay x;
    relay_start(&x, rig_port(r));
    ml_link *l = open_link(x.path, 0);
    cmd_ok(l, link_cmd_stream(1));
    run_for(l, 0.3, NULL, 0, NULL);
    x.mode = RELAY_SILENT;
    double t0 = link_now(), t_lost = -1;
    ml_err e = {0};
    while (link_now() - t0 < 5 && t_lost < 0) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, link_fd(l) >= 0, 10);
        int ev = link_poll(l, link_now(), &e);
        if ((ev & LINK_EV_STATE) && link_state_of(l) == LINK_LOST)
            t_lost = link_now();
    }
    assert_true(t_lost > 0);
    fprintf(stderr, "# silence reported after %.3f s: %s\n", t_lost - t0, e.msg);
    assert_int_equal(e.code, ML_ELINK);
    assert_non_null(strstr(e.msg, "no frame from the rig"));
    x.mode = RELAY_PASS;
    t0 = link_now();
    while (link_now() - t0 < 5 && link_state_of(l) != LINK_UP)
        run_for(l, 0.05, NULL, 0, NULL);
    assert_int_equal(link_state_of(l), LINK_UP);
    link_stats ls;
    link_get_stats(l, &ls);
    assert_int_equal(ls.reconnects, 1);
    cmd_ok(l, link_cmd_stream(1)); /* HELLO put the rig in its safe state */
    size_t n = run_for(l, 0.3, NULL, 0, NULL);
    assert_true(n > 0);
    link_close(l);
    relay_stop(&x);
    rig_free(r);
}

/* The rig as a separate process (as `mountlab rig` runs it): stalled by
 * SIGSTOP it reports an overrun and the console counts the gap; killed with
 * SIGKILL mid-stream, the console's side reports the loss (pty hangup). */
static void test_rig_process_killed_reported(void **st)
{
    (void)st;
    int pfd[2];
    assert_int_equal(pipe(pfd), 0);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        close(pfd[0]);
        rig *r;
        rig_opts o = rig_opts_default();
        if (rig_new(&r, &o, NULL) != ML_OK)
            _exit(1);
        dprintf(pfd[1], "%s\n", rig_port(r));
        close(pfd[1]);
        static volatile sig_atomic_t never;
        rig_run(r, &never, NULL);
        _exit(0);
    }
    close(pfd[1]);
    char path[128] = {0};
    FILE *f = fdopen(pfd[0], "r");
    assert_non_null(fgets(path, sizeof path, f));
    fclose(f);
    path[strcspn(path, "\n")] = 0;
    ml_link *l = open_link(path, 0);
    cmd_ok(l, link_cmd_stream(1));
    size_t n = run_for(l, 0.3, NULL, 0, NULL);
    assert_true(n > 0);
    /* first a stall: the rig process stopped for 0.35 s (more than its 0.25 s
     * lag limit, less than the link timeout) skips ahead and says so; the
     * console counts every skipped sample */
    kill(pid, SIGSTOP);
    struct timespec stall = {0, 350 * 1000 * 1000};
    nanosleep(&stall, NULL);
    kill(pid, SIGCONT);
    run_for(l, 0.3, NULL, 0, NULL);
    proto_fault pf;
    double skipped = 0;
    while (link_next_fault(l, &pf))
        if (pf.code == PROTO_FAULT_OVERRUN)
            skipped += pf.value;
    link_stats ls;
    link_get_stats(l, &ls);
    fprintf(stderr, "# stall: rig skipped %.0f samples, link counted %llu lost, state %s\n", skipped,
            (unsigned long long)ls.samples_lost, link_state_str(ls.state));
    assert_true(skipped >= 0.1 * 1e4);
    assert_true((double)ls.samples_lost >= skipped);
    assert_int_equal(link_state_of(l), LINK_UP);
    double t_kill = link_now(), t_lost = -1;
    kill(pid, SIGKILL);
    waitpid(pid, NULL, 0);
    ml_err e = {0};
    while (link_now() - t_kill < 5 && t_lost < 0) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, link_fd(l) >= 0, 10);
        int ev = link_poll(l, link_now(), &e);
        if ((ev & LINK_EV_STATE) && link_state_of(l) == LINK_LOST)
            t_lost = link_now();
    }
    assert_true(t_lost > 0);
    fprintf(stderr, "# rig killed: loss reported after %.3f s: %s\n", t_lost - t_kill, e.msg);
    assert_int_equal(e.code, ML_ELINK);
    /* commands now fail at once rather than hang */
    proto_cmd c = link_cmd_stream(0);
    assert_int_equal(link_send(l, &c, NULL, &e), ML_ELINK);
    /* and the dead pty's name is never reopened: a new pty (often given the
     * same name by the kernel) belongs to someone else */
    int m2, k2;
    char p2[128];
    assert_int_equal(pty_open_pair(&m2, &k2, p2, sizeof p2, &e), ML_OK);
    fprintf(stderr, "# new pty %s after the rig's %s\n", p2, path);
    run_for(l, LINK_REOPEN_S * 3, NULL, 0, NULL);
    assert_int_equal(link_state_of(l), LINK_LOST);
    assert_int_equal(link_fd(l), -1);
    uint8_t junk[64];
    assert_int_equal(pty_read(m2, junk, sizeof junk, NULL), 0); /* no HELLO sent to a stranger */
    pty_close(m2);
    pty_close(k2);
    link_close(l);
}

/* The console stops its heartbeats (link opened with no_heartbeat): the
 * rig's watchdog turns the coil current off within 0.5 s of the last frame
 * it heard, on its own sample clock, and says so in a FAULT frame. */
static void test_console_silent_watchdog_zeroes_current(void **st)
{
    (void)st;
    rig *r = start_rig(1, NULL);
    ml_link *l = open_link(rig_port(r), 1);
    cmd_ok(l, link_cmd_test(TEST_ACTUATOR));
    cmd_ok(l, link_cmd_value(PROTO_SET_BIAS, 1.2));
    cmd_ok(l, link_cmd_value(PROTO_SET_OSC, 0.3));
    cmd_ok(l, link_cmd_value(PROTO_SET_FREQ, 30));
    link_ack a;
    ml_err e = {0};
    proto_cmd c = link_cmd_stream(1);
    assert_int_equal(link_command(l, &c, 3.0, &a, &e), ML_OK);
    double t_last_heard = a.t_effect; /* the console's last frame, in rig time */
    static link_sample s[30000];
    size_t n = run_for(l, 1.2, s, 30000, NULL);
    proto_fault f;
    int tripped = 0;
    double t_trip = 0;
    while (link_next_fault(l, &f))
        if (f.code == PROTO_FAULT_WATCHDOG && f.active) {
            tripped = 1;
            t_trip = f.sample_index / 1e4;
        }
    assert_true(tripped);
    fprintf(stderr, "# watchdog tripped %.4f s (rig time) after the last frame\n", t_trip - t_last_heard);
    assert_true(t_trip - t_last_heard <= 0.5);
    assert_true(t_trip - t_last_heard >= PROTO_WATCHDOG_S);
    int before = 0, after = 0;
    for (size_t k = 0; k < n; k++) {
        if (s[k].t < t_trip - 0.01 && s[k].current_a > 0.5)
            before++;
        if (s[k].t >= t_trip + 1e-4) {
            after++;
            assert_true(fabs(s[k].current_a) < 0.006); /* 0 A plus 1 mA noise */
        }
    }
    assert_true(before > 100 && after > 100);
    link_close(l);
    rig_free(r);
}

/* "sim": the built-in rig on a thread behind a pty pair, with an effect
 * hidden through link_opts: streams like any other port. */
static void test_sim_port(void **st)
{
    (void)st;
    ml_link *l = open_link("sim", 0);
    cmd_ok(l, link_cmd_stream(1));
    size_t n = run_for(l, 0.5, NULL, 0, NULL);
    assert_true(n > 1000);
    link_stats ls;
    link_get_stats(l, &ls);
    assert_int_equal(ls.crc_errors + ls.dropped + ls.samples_lost, 0);
    link_close(l);
}

/* Samples in buf[0..n) carry consecutive rig sample indices (none skipped,
 * none repeated); returns the number of breaks. */
static size_t index_breaks(const link_sample *buf, size_t n, double rate)
{
    size_t breaks = 0;
    for (size_t i = 1; i < n; i++)
        if (llround(buf[i].t * rate) != llround(buf[i - 1].t * rate) + 1)
            breaks++;
    return breaks;
}

/* The console's `:set amp 0.1` / `:set freq 20` regression: the shell runs
 * every set-point change as a program through core/sweep, and each program
 * opens with STREAM 1 while the rig is already streaming, then SET_FREQ,
 * SET_OSC, SET_SHAKER, SET_TEST, SET_BIAS, SET_SOS (the order recorded from
 * the real console).  The rig used to restart its batch on every STREAM 1,
 * throwing away the up to 24 samples it held: their indices were spent, so
 * the link counted them lost and the console showed "drop 21", "drop 24".
 * Over real ptys, ten such programs at uneven moments (a partial batch is
 * pending at almost every one) must lose nothing: no sequence gap, no index
 * gap, and the samples received are one unbroken run of indices. */
static void test_console_programs_restreaming_lose_no_sample(void **st)
{
    (void)st;
    rig *r = start_rig(1, NULL);
    ml_link *l = open_link(rig_port(r), 0);
    const double rate = link_desc(l)->rate_hz;
    size_t cap = 200000, n = 0;
    link_sample *buf = malloc(cap * sizeof *buf);
    assert_non_null(buf);
    cmd_ok(l, link_cmd_stream(1));
    n += run_for(l, 0.1, buf + n, cap - n, NULL);
    for (int k = 0; k < 10; k++) {
        double amp = 0.05 * (k % 3), f = 10.0 + 3.0 * k;
        cmd_ok(l, link_cmd_stream(1));
        cmd_ok(l, link_cmd_value(PROTO_SET_FREQ, f));
        cmd_ok(l, link_cmd_value(PROTO_SET_OSC, 0));
        cmd_ok(l, link_cmd_value(PROTO_SET_SHAKER, amp));
        cmd_ok(l, link_cmd_test(TEST_STIFFNESS));
        cmd_ok(l, link_cmd_value(PROTO_SET_BIAS, 0));
        sim_ctrl_sos none;
        memset(&none, 0, sizeof none);
        cmd_ok(l, link_cmd_sos(&none));
        /* an uneven pause (7..43 ms), so the programs fall at different
         * points of the rig's 25-sample batch */
        n += run_for(l, 0.007 + 0.004 * k, buf + n, cap - n, NULL);
    }
    n += run_for(l, 0.1, buf + n, cap - n, NULL);
    link_stats ls;
    link_get_stats(l, &ls);
    rig_stats rs;
    rig_get_stats(r, &rs);
    fprintf(stderr, "# restreaming: %zu samples, dropped %llu, samples_lost %llu, rig frames_dropped %llu\n", n,
            (unsigned long long)ls.dropped, (unsigned long long)ls.samples_lost,
            (unsigned long long)rs.frames_dropped);
    assert_true(n > 1000 && n < cap);
    assert_int_equal(ls.dropped, 0);
    assert_int_equal(ls.samples_lost, 0);
    assert_int_equal(ls.ring_overflow, 0);
    assert_int_equal(rs.frames_dropped, 0);
    assert_int_equal(rs.overrun_samples, 0);
    assert_int_equal(index_breaks(buf, n, rate), 0);
    free(buf);
    link_close(l);
    rig_free(r);
}

/* A stream stopped and started again is no loss: the stop delivers every
 * sample before the command took effect (the rig sends its short batch
 * ahead of the ACK: the last sample is the one just before t_effect), and
 * the index jump to the restart is not counted as lost samples. */
static void test_stream_stop_start_delivers_all_counts_no_loss(void **st)
{
    (void)st;
    rig *r = start_rig(0, NULL);
    ml_link *l = open_link(rig_port(r), 0);
    const double rate = link_desc(l)->rate_hz;
    size_t cap = 100000;
    link_sample *buf = malloc(cap * sizeof *buf);
    assert_non_null(buf);
    for (int k = 0; k < 4; k++) {
        cmd_ok(l, link_cmd_stream(1));
        size_t n = run_for(l, 0.031 + 0.006 * k, buf, cap, NULL);
        proto_cmd off = link_cmd_stream(0);
        link_ack a;
        ml_err e = {0};
        assert_int_equal(link_command(l, &off, 3.0, &a, &e), ML_OK);
        n += run_for(l, 0.02, buf + n, cap - n, NULL);
        assert_true(n > 0);
        assert_int_equal(index_breaks(buf, n, rate), 0);
        /* the last sample delivered is the last one made before the stop */
        assert_int_equal(llround(buf[n - 1].t * rate) + 1, llround(a.t_effect * rate));
    }
    link_stats ls;
    link_get_stats(l, &ls);
    assert_int_equal(ls.dropped, 0);
    assert_int_equal(ls.samples_lost, 0);
    free(buf);
    link_close(l);
    rig_free(r);
}

/* The sustained-rate hook (bench/hooks.h) at 50 kHz over the built-in rig's
 * pty: it measures, and what it measures here is lossless. */
static void test_bench_stream_hook(void **st)
{
    (void)st;
    link_opts o = link_opts_default();
    o.rate_hz = 50000;
    bench_stream b;
    ml_err e = {0};
    assert_int_equal(bench_link_stream("sim", &o, 1.0, &b, &e), ML_OK);
    fprintf(stderr, "# 50 kHz for %.2f s: %.0f samples/s, lost %llu, crc %llu\n", b.seconds, b.rate_hz,
            (unsigned long long)b.samples_lost, (unsigned long long)b.crc_errors);
    assert_true(b.samples > 10000);
    assert_int_equal(b.samples_lost + b.dropped + b.crc_errors + b.bad_frames + b.ring_overflow, 0);
}

/* Why the link picks the transport: libserialport refuses a pseudo-terminal
 * (by design), so a pty path must go through termios; the link does that
 * by itself, and the same path through serial_open is refused cleanly. */
static void test_pty_goes_through_termios_not_libserialport(void **st)
{
    (void)st;
    rig *r = start_rig(1, NULL);
    assert_true(pty_is_pty(rig_port(r)));
    serial *s = NULL;
    ml_err e = {0};
    assert_int_not_equal(serial_open(&s, rig_port(r), 115200, &e), ML_OK);
    assert_null(s);
    assert_non_null(strstr(e.msg, rig_port(r)));
    ml_link *l = open_link(rig_port(r), 0);
    assert_int_equal(link_state_of(l), LINK_UP);
    link_close(l);
    serial_info *ports = NULL;
    size_t n = 99;
    assert_int_equal(serial_list(&ports, &n, &e), ML_OK); /* whatever is fitted, listing works */
    assert_true(n < 99);
    assert_true((n == 0) == (ports == NULL));
    for (size_t k = 0; k < n; k++)
        assert_true(ports[k].name[0] != 0);
    free(ports);
    assert_false(pty_is_pty("/dev/null"));
    rig_free(r);
}

/* --- a scripted rig: a test double speaking raw frames ------------------------------ */

typedef struct script {
    int master, keep;
    char path[128];
    uint16_t version; /* what its DESCRIPTOR claims */
    uint8_t nch;
    uint32_t rate_hz;       /* what its DESCRIPTOR claims (0: 1000) */
    int bad_rate;           /* 1: claim rate_hz even when 0 */
    proto_frame frames[16]; /* sent after the DESCRIPTOR, in order (seq as given) */
    int nframes;
    atomic_int stop;
    pthread_t th;
} script;

static void script_send(script *sc, const proto_frame *f)
{
    uint8_t w[PROTO_MAX_WIRE];
    size_t n;
    assert_int_equal(proto_encode(f, w, sizeof w, &n), PROTO_OK);
    write_all(sc->master, w, n);
}

static void *script_main(void *arg)
{
    script *sc = arg;
    proto_decoder d;
    proto_decoder_init(&d);
    int hello = 0;
    while (!hello && !atomic_load(&sc->stop)) {
        uint8_t b[512];
        ssize_t n = pty_read(sc->master, b, sizeof b, NULL);
        for (ssize_t i = 0; i < n; i++) {
            proto_frame f;
            if (proto_decoder_push(&d, b[i], &f) == PROTO_OK && f.id == PROTO_HELLO)
                hello = 1;
        }
        if (n <= 0) {
            struct pollfd p = {sc->master, POLLIN, 0};
            poll(&p, 1, 5);
        }
    }
    proto_frame f = {.id = PROTO_DESCRIPTOR, .seq = 100}; /* frames[] continue from 101 */
    uint32_t rate = sc->rate_hz || sc->bad_rate ? sc->rate_hz : 1000;
    uint8_t caps = sc->nch == 4 ? PROTO_CAP_ACCEL : 0;
    f.u.desc = (proto_desc){sc->version, sc->nch, 4,   0x0F, caps, 0, rate, "scripted", {1e-3, 1e-3, 1e-2, 1e-2},
                            2.6,         2.2,     2.0, 3.0,  250}; /* ..., plunger mm, freq_max Hz */
    script_send(sc, &f);
    for (int i = 0; i < sc->nframes; i++)
        script_send(sc, &sc->frames[i]);
    uint16_t seq = (uint16_t)(sc->nframes ? sc->frames[sc->nframes - 1].seq + 1 : 101); /* continuing */
    while (!atomic_load(&sc->stop)) { /* stay alive: heartbeats, fault count 2 */
        proto_frame hb = {.id = PROTO_HEARTBEAT, .seq = seq++};
        hb.u.hb = (proto_heartbeat){0, 0, PROTO_FAULT_CLAMP, 2, 0};
        script_send(sc, &hb);
        uint8_t b[512];
        pty_read(sc->master, b, sizeof b, NULL); /* swallow the console's heartbeats */
        struct timespec ts = {0, 50 * 1000 * 1000};
        nanosleep(&ts, NULL);
    }
    return NULL;
}

static void script_start(script *sc)
{
    ml_err e = {0};
    assert_int_equal(pty_open_pair(&sc->master, &sc->keep, sc->path, sizeof sc->path, &e), ML_OK);
    atomic_store(&sc->stop, 0);
    assert_int_equal(pthread_create(&sc->th, NULL, script_main, sc), 0);
}

static void script_stop(script *sc)
{
    atomic_store(&sc->stop, 1);
    pthread_join(sc->th, NULL);
    pty_close(sc->master);
    pty_close(sc->keep);
}

static proto_frame samples_frame(uint16_t seq, uint32_t first, int count, int nch)
{
    proto_frame f = {.id = PROTO_SAMPLES, .seq = seq};
    f.u.samples.first_index = first;
    f.u.samples.count = (uint8_t)count;
    f.u.samples.nchannels = (uint8_t)nch;
    for (int k = 0; k < count; k++)
        for (int c = 0; c < nch; c++)
            f.u.samples.v[k][c] = (int16_t)(first + (uint32_t)k);
    return f;
}

/* Sample indices across the 32-bit wrap (after 4.97 days at 10 kHz) stay
 * continuous in 64 bits; a repeated batch under a new sequence number is not
 * accepted twice; a skipped batch is counted; a 3-channel rig gives NAN
 * acceleration; a FAULT frame lost on the way is noticed from the
 * heartbeat's fault count. */
static void test_scripted_rig_index_wrap_duplicates_lost_fault(void **st)
{
    (void)st;
    script sc = {.version = PROTO_VERSION, .nch = 3};
    uint32_t w = 0xFFFFFFFEu;
    sc.frames[0] = samples_frame(101, w, 4, 3);      /* indices 2^32-2 .. 2^32+1 */
    sc.frames[1] = samples_frame(102, w + 4, 4, 3);  /* 2 .. 5 (wrapped) */
    sc.frames[2] = samples_frame(103, w + 4, 4, 3);  /* the same batch again, new seq */
    sc.frames[3] = samples_frame(105, w + 12, 4, 3); /* frame 104 (indices 6..9) lost */
    sc.frames[4] = (proto_frame){.id = PROTO_FAULT, .seq = 106};
    sc.frames[4].u.fault = (proto_fault){PROTO_FAULT_INTERLOCK, 1, 1, 3, 3.0, 2.6};
    sc.nframes = 5; /* its heartbeats then say fault_count 2: one FAULT we never saw */
    script_start(&sc);
    ml_link *l = open_link(sc.path, 0);
    static link_sample s[64];
    size_t n = run_for(l, 0.4, s, 64, NULL);
    link_stats ls;
    link_get_stats(l, &ls);
    assert_int_equal(n, 12);
    for (size_t k = 1; k < n; k++)
        assert_true(s[k].t > s[k - 1].t);
    assert_true(fabs(s[4].t - 4294967298.0 / 1000) < 1e-6); /* index 2^32+2, not 2 */
    assert_true(isnan(s[0].accel_ms2));
    assert_int_equal(ls.stale, 1);        /* the repeated batch */
    assert_int_equal(ls.samples_lost, 4); /* frame 104's samples */
    assert_int_equal(ls.dropped, 1);      /* frame 104 itself */
    proto_fault f;
    assert_true(link_next_fault(l, &f));
    assert_int_equal(f.code, PROTO_FAULT_INTERLOCK);
    assert_true(link_next_fault(l, &f)); /* reconstructed from the heartbeat */
    assert_int_equal(f.code, PROTO_FAULT_CLAMP);
    assert_int_equal(f.count, 2);
    assert_true(isnan(f.value));
    link_close(l);
    script_stop(&sc);
}

/* A rig on another protocol version is refused at the handshake (ML_EPROTO). */
static void test_scripted_rig_other_version_refused(void **st)
{
    (void)st;
    script sc = {.version = PROTO_VERSION + 1, .nch = 4};
    script_start(&sc);
    ml_link *l = NULL;
    ml_err e = {0};
    assert_int_equal(link_open(&l, sc.path, NULL, &e), ML_EPROTO);
    assert_non_null(strstr(e.msg, "version"));
    script_stop(&sc);
}

/* Issue 14: an absurd descriptor is refused at the handshake naming the
 * field, its value and the accepted range (it was "no answer to HELLO");
 * a SAMPLES frame that contradicts the descriptor loses the link for good
 * (ML_EPROTO), and nothing of it reaches the ring. */
static void test_scripted_rig_contradictions_refused(void **st)
{
    (void)st;
    script sc = {.version = PROTO_VERSION, .nch = 4, .rate_hz = 0, .bad_rate = 1};
    script_start(&sc);
    ml_link *l = NULL;
    ml_err e = {0};
    assert_int_equal(link_open(&l, sc.path, NULL, &e), ML_EPROTO);
    assert_non_null(strstr(e.msg, "rate_hz = 0 Hz; accepted 1000..100000 Hz"));
    script_stop(&sc);

    script sc2 = {.version = PROTO_VERSION, .nch = 4};
    sc2.frames[0] = samples_frame(101, 1000, 4, 4);
    sc2.frames[1] = samples_frame(102, 1004, 4, 3); /* 3 channels from a 4-channel rig */
    sc2.frames[2] = samples_frame(103, 1008, 4, 4);
    sc2.nframes = 3;
    script_start(&sc2);
    /* the frames follow the DESCRIPTOR at once: the handshake itself ends
       in the loss, for good (a reopen would meet the same rig); on a busy
       machine the handshake can finish before the bad frame is read, and
       then the first polls lose the link with the same message */
    ml_status os = link_open(&l, sc2.path, NULL, &e);
    if (os == ML_OK) {
        link_state ls = link_state_of(l);
        for (double t0 = link_now(); ls != LINK_LOST && link_now() - t0 < 5;) {
            struct pollfd p = {link_fd(l), POLLIN, 0};
            poll(&p, link_fd(l) >= 0, 10);
            link_poll(l, link_now(), &e);
            ls = link_state_of(l);
        }
        assert_int_equal(ls, LINK_LOST);
        link_close(l);
    } else {
        assert_int_equal(os, ML_EPROTO);
    }
    assert_non_null(strstr(e.msg, "a SAMPLES frame has 3 channels, the descriptor advertised 4"));
    script_stop(&sc2);
}

/* Nothing listening: the open fails with a message naming the port. */
static void test_open_failures(void **st)
{
    (void)st;
    ml_link *l;
    ml_err e = {0};
    assert_int_equal(link_open(&l, "/dev/pts/nonexistent-9999", NULL, &e), ML_ENOTFOUND);
    assert_non_null(strstr(e.msg, "nonexistent"));
    /* a pty pair with no rig behind it: the handshake times out */
    int m, k;
    char path[128];
    assert_int_equal(pty_open_pair(&m, &k, path, sizeof path, &e), ML_OK);
    link_opts o = link_opts_default();
    o.open_timeout_s = 0.4;
    assert_int_equal(link_open(&l, path, &o, &e), ML_ETIMEOUT);
    pty_close(m);
    pty_close(k);
}

int main(void)
{
    signal(SIGPIPE, SIG_IGN);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_handshake_descriptor),
        cmocka_unit_test(test_commands_acked_and_refused),
        cmocka_unit_test(test_full_rate_stream_and_actuator_physics),
        cmocka_unit_test(test_hostile_relay_no_bad_sample_every_loss_counted),
        cmocka_unit_test(test_silent_rig_lost_then_reconnects),
        cmocka_unit_test(test_rig_process_killed_reported),
        cmocka_unit_test(test_console_silent_watchdog_zeroes_current),
        cmocka_unit_test(test_sim_port),
        cmocka_unit_test(test_console_programs_restreaming_lose_no_sample),
        cmocka_unit_test(test_stream_stop_start_delivers_all_counts_no_loss),
        cmocka_unit_test(test_bench_stream_hook),
        cmocka_unit_test(test_pty_goes_through_termios_not_libserialport),
        cmocka_unit_test(test_scripted_rig_index_wrap_duplicates_lost_fault),
        cmocka_unit_test(test_scripted_rig_other_version_refused),
        cmocka_unit_test(test_scripted_rig_contradictions_refused),
        cmocka_unit_test(test_open_failures),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
