/*
 * cli_rig.c - the rig-side commands of cli.md: `rig` (serve the virtual rig
 * on a new pseudo-terminal), `ports` (list serial ports) and `probe`
 * (handshake, stream for N seconds, report the descriptor and link health).
 */
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/effects.h"
#include "core/json.h"
#include "core/params.h"
#include "drivers/link.h"
#include "drivers/peer.h"
#include "drivers/rig.h"
#include "drivers/serial.h"
#include "ui/cli.h"
#include "ui/efile.h"

static volatile sig_atomic_t rig_stop;
static void on_signal(int sig)
{
    (void)sig;
    rig_stop = 1;
}

/* Read a whole file for --params (small: a parameter list). */
static char *slurp(const char *path, ml_err *e)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        ml_err_set(e, ML_ENOTFOUND, "cannot open %s", path);
        return NULL;
    }
    size_t cap = 4096, n = 0;
    char *b = malloc(cap);
    while (b) {
        size_t k = fread(b + n, 1, cap - 1 - n, f);
        n += k;
        if (n < cap - 1)
            break;
        char *nb = realloc(b, cap *= 2);
        if (!nb) {
            free(b);
            b = NULL;
        } else
            b = nb;
    }
    fclose(f);
    if (!b) {
        ml_err_set(e, ML_ENOMEM, "%s: out of memory", path);
        return NULL;
    }
    b[n] = 0;
    return b;
}

static int rig_serve(rig_opts *o, int argc, char **argv);

int cli_rig(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    rig_opts o = rig_opts_default();
    ml_err e = {0};
    efile_list fl = {0}; /* the written effects the rig hides: alive while it runs */
    /* the files first, so that --effect NAME:P=V can set a written effect's parameters */
    for (int i = 1; i + 1 < argc; i++)
        if (!strcmp(argv[i], "--effect-file")) {
            int id;
            if (efile_add(&fl, argv[++i], &o.effects, &id, &e) != ML_OK) {
                efile_list_free(&fl);
                return e.code == ML_EIO ? cli_fail(&e) : cli_usage("rig", "--effect-file: %s", e.msg);
            }
            effects_enable(&o.effects, (effect_id)id);
        }
    int rc = rig_serve(&o, argc, argv);
    efile_list_free(&fl);
    return rc;
}

static int rig_serve(rig_opts *op, int argc, char **argv)
{
    rig_opts o = *op;
    ml_err e = {0};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        double x;
        if (strcmp(a, "--effect-file") == 0 && v) {
            i++; /* loaded before */
        } else if (strcmp(a, "--effect") == 0 && v) {
            if (effects_parse(&o.effects, v, &e) != ML_OK)
                return cli_fail(&e);
            i++;
        } else if (strcmp(a, "--seed") == 0) {
            if (cli_number("rig", a, v, &x) != 0)
                return 2;
            if (x < 0 || x != floor(x) || x > 1.8e19)
                return cli_usage("rig", "--seed must be a non-negative integer");
            o.seed = (uint64_t)x;
            i++;
        } else if (strcmp(a, "--rate") == 0) {
            if (cli_number("rig", a, v, &x) != 0)
                return 2;
            o.rate_hz = x;
            i++;
        } else if (strcmp(a, "--trace") == 0 && v) {
            o.trace_fd = open(v, O_WRONLY | O_CREAT | O_TRUNC | O_APPEND, 0644);
            if (o.trace_fd < 0)
                return cli_usage("rig", "--trace: cannot open %s for writing", v);
            i++;
        } else if (strcmp(a, "--params") == 0 && v) {
            char *text = slurp(v, &e);
            if (!text || params_parse(&o.params, text, v, &e) != ML_OK) {
                free(text);
                return cli_fail(&e);
            }
            free(text);
            i++;
        } else {
            return cli_usage("rig",
                             "unknown or incomplete option '%s' (--effect NAME:P=V, --effect-file FILE, --seed N, "
                             "--rate HZ, --params FILE, --trace FILE)",
                             a);
        }
    }
    rig *r;
    if (rig_new(&r, &o, &e) != ML_OK) {
        if (o.trace_fd >= 0)
            close(o.trace_fd);
        return cli_fail(&e);
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    printf("port %s\n", rig_port(r));
    fflush(stdout);
    ml_status st = rig_run(r, &rig_stop, &e);
    rig_free(r);
    if (o.trace_fd >= 0)
        close(o.trace_fd);
    return st == ML_OK ? 0 : cli_fail(&e);
}

int cli_ports(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argv;
    if (argc > 1)
        return cli_usage("ports", "takes no arguments");
    serial_info *ports;
    size_t n;
    ml_err e = {0};
    if (serial_list(&ports, &n, &e) != ML_OK)
        return cli_fail(&e);
    if (n == 0)
        printf("no serial ports found (the virtual rig: --port sim, or `mountlab rig`)\n");
    for (size_t i = 0; i < n; i++) {
        serial_info *p = &ports[i];
        if (p->usb)
            printf("%-20s %04x:%04x  %s%s%s  serial %s\n", p->name, p->vid, p->pid, p->manufacturer,
                   p->manufacturer[0] ? " " : "", p->product[0] ? p->product : p->description,
                   p->serial_no[0] ? p->serial_no : "-");
        else
            printf("%-20s %s\n", p->name, p->description);
    }
    free(ports);
    return 0;
}

/* What a probe saw, for the verdict and the report. */
typedef struct probe_obs {
    uint64_t n;                                      /* samples read */
    double t_first, t_last;                          /* their rig times, s */
    double h_first, h_last;                          /* host times of the first and last read, s */
    uint64_t n_first;                                /* samples in the first read (before h_first) */
    unsigned raised[PROTO_FAULT_COUNT + 1], cleared; /* faults by code (last slot: unknown codes) */
    int have_fault;
    proto_fault last;
    int lost; /* the link was lost */
    ml_err loss;
    int stream_failed;
    ml_err cmd;
    double fw_cycles; /* the rig's measured cycles of its sampling work, the most
                                     while streaming (its STREAM 0 ACK); 0 = not reported */
} probe_obs;

#define PROBE_MAX_PROBLEMS 8
#define PROBE_RATE_TOLERANCE 0.2   /* host-clock rate within 20% of the descriptor's */
#define PROBE_RATE_MIN_SPAN_S 0.25 /* ... judged only over at least this much host time */

static void probe_take_faults(ml_link *l, probe_obs *o)
{
    proto_fault f;
    while (link_next_fault(l, &f)) {
        if (f.active)
            o->raised[f.code < PROTO_FAULT_COUNT ? f.code : PROTO_FAULT_COUNT]++;
        else
            o->cleared++;
        o->last = f;
        o->have_fault = 1;
    }
}

static void probe_stream(ml_link *l, double seconds, probe_obs *o)
{
    static link_sample buf[4096];
    double t0 = link_now();
    while (link_now() - t0 < seconds) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, link_fd(l) >= 0, 20);
        ml_err pe = {0};
        int ev = link_poll(l, link_now(), &pe);
        size_t k;
        while ((k = link_read_samples(l, buf, 4096)) > 0) {
            double h = link_now();
            if (o->n == 0) {
                o->t_first = buf[0].t;
                o->h_first = h;
                o->n_first = k;
            }
            o->t_last = buf[k - 1].t;
            o->h_last = h;
            o->n += k;
        }
        probe_take_faults(l, o);
        if ((ev & LINK_EV_STATE) && link_state_of(l) == LINK_LOST) {
            o->lost = 1;
            o->loss = pe;
            return;
        }
    }
}

/* The rig-clock rate (samples over their own time stamps: what the rig
 * claims) and the host-clock rate (samples over the host time they took to
 * arrive: what it delivers). */
static double probe_rate_rig(const probe_obs *o)
{
    return o->n > 1 && o->t_last > o->t_first ? (double)(o->n - 1) / (o->t_last - o->t_first) : 0;
}
static double probe_rate_host(const probe_obs *o)
{
    double span = o->h_last - o->h_first;
    return span >= PROBE_RATE_MIN_SPAN_S ? (double)(o->n - o->n_first) / span : NAN;
}

/* Every reason the link is not healthy, one sentence each; returns how many. */
static int probe_problems(const ml_link *l, const probe_obs *o, char out[][ML_ERR_MSG])
{
    link_stats st;
    link_get_stats(l, &st);
    const proto_desc *d = link_desc(l);
    int n = 0;
    /* OVERRUN is reported but not judged on its own: what it costs is
       samples, and a lost sample is a problem by itself (a virtual rig on a
       loaded machine falls behind while idle, losing nothing) */
    unsigned raised = 0;
    for (int c = 0; c <= PROTO_FAULT_COUNT; c++)
        raised += c == PROTO_FAULT_OVERRUN ? 0 : o->raised[c];
    if (o->lost && n < PROBE_MAX_PROBLEMS)
        snprintf(out[n++], ML_ERR_MSG, "%s", o->loss.msg[0] ? o->loss.msg : "link lost");
    if (o->stream_failed && n < PROBE_MAX_PROBLEMS)
        snprintf(out[n++], ML_ERR_MSG, "%s", o->cmd.msg);
    if (o->n == 0 && n < PROBE_MAX_PROBLEMS)
        snprintf(out[n++], ML_ERR_MSG, "no samples arrived");
    if (st.samples_lost + st.ring_overflow > 0 && n < PROBE_MAX_PROBLEMS)
        snprintf(out[n++], ML_ERR_MSG,
                 "%llu samples lost (%llu frames dropped, %llu CRC errors, %llu overwritten)",
                 (unsigned long long)(st.samples_lost + st.ring_overflow), (unsigned long long)st.dropped,
                 (unsigned long long)st.crc_errors, (unsigned long long)st.ring_overflow);
    if (st.index_breaks > 0 && n < PROBE_MAX_PROBLEMS) /* lost or repeated, however far (issue 22) */
        snprintf(out[n++], ML_ERR_MSG, "%llu breaks in the sample index (%llu samples repeated); the latest: %s",
                 (unsigned long long)st.index_breaks, (unsigned long long)st.samples_repeated,
                 link_index_break(l));
    if (st.proto_errors > 0 && n < PROBE_MAX_PROBLEMS)
        snprintf(out[n++], ML_ERR_MSG, "%llu protocol errors (%llu resynchronisations); the latest: %s",
                 (unsigned long long)st.proto_errors, (unsigned long long)st.resyncs, link_protocol_error(l));
    if (raised > 0 && n < PROBE_MAX_PROBLEMS)
        snprintf(out[n++], ML_ERR_MSG, "%u faults raised; the latest: %s (value %g, limit %g)", raised,
                 proto_fault_str((proto_fault_code)o->last.code), o->last.value, o->last.limit);
    if (st.cmd_failed > 0 && n < PROBE_MAX_PROBLEMS)
        snprintf(out[n++], ML_ERR_MSG, "%llu commands never acknowledged", (unsigned long long)st.cmd_failed);
    double host = probe_rate_host(o);
    if (d && isfinite(host) && fabs(host / d->rate_hz - 1) > PROBE_RATE_TOLERANCE && n < PROBE_MAX_PROBLEMS)
        snprintf(
            out[n++], ML_ERR_MSG,
            "samples arrive at %.0f Hz on the host's clock, the descriptor says %u Hz (more than %.0f%% apart)",
            host, d->rate_hz, 100 * PROBE_RATE_TOLERANCE);
    return n;
}

static void probe_json(const char *port, ml_link *l, const probe_obs *o, double seconds,
                       char problems[][ML_ERR_MSG], int np)
{
    link_stats st;
    link_get_stats(l, &st);
    const proto_desc *d = link_desc(l);
    json_w w;
    json_init(&w, JSON_SPACED);
    json_open_object(&w);
    json_member_str(&w, "port", port);
    json_write_key(&w, "rig");
    peer_desc_json(&w, d, link_fw_text(l));
    json_member_int(&w, "protocol", d->version);
    json_member_numf(&w, "seconds", "%.3f", seconds);
    json_member_int(&w, "samples", (long long)o->n);
    json_member_numf(&w, "rate_hz", "%.1f", probe_rate_rig(o));
    json_member_numf(&w, "rate_hz_host", "%.1f", probe_rate_host(o));
    json_member_int(&w, "crc_errors", (long long)st.crc_errors);
    json_member_int(&w, "bad_frames", (long long)st.bad_frames);
    json_member_int(&w, "dropped", (long long)st.dropped);
    json_member_int(&w, "stale", (long long)st.stale);
    json_member_int(&w, "samples_lost", (long long)st.samples_lost);
    json_member_int(&w, "ring_overflow", (long long)st.ring_overflow);
    json_member_int(&w, "proto_errors", (long long)st.proto_errors);
    json_member_int(&w, "resyncs", (long long)st.resyncs);
    json_member_int(&w, "index_breaks", (long long)st.index_breaks);
    json_write_key(&w, "fw_cycles_per_sample");
    if (o->fw_cycles > 0)
        json_write_uint(&w, (unsigned long long)o->fw_cycles);
    else
        json_write_null(&w);
    json_member_int(&w, "samples_repeated", (long long)st.samples_repeated);
    json_member_int(&w, "retries", (long long)st.retries);
    json_member_int(&w, "cmd_failed", (long long)st.cmd_failed);
    json_write_key(&w, "faults");
    json_open_object(&w);
    static const char *const fnames[PROTO_FAULT_COUNT + 1] = {"none",   "watchdog", "clamp", "interlock",
                                                              "travel", "overrun",  "model", "unknown"};
    for (int c = 1; c <= PROTO_FAULT_COUNT; c++)
        json_member_int(&w, fnames[c], o->raised[c]);
    json_member_int(&w, "cleared", o->cleared);
    json_close_object(&w);
    json_write_key(&w, "ack_rtt_ms");
    json_open_object(&w);
    json_member_int(&w, "n", (long long)st.acks);
    json_member_numf(&w, "min", "%.3f", st.acks ? 1e3 * st.ack_rtt_min_s : NAN);
    json_member_numf(&w, "mean", "%.3f", st.acks ? 1e3 * st.ack_rtt_sum_s / (double)st.acks : NAN);
    json_member_numf(&w, "max", "%.3f", st.acks ? 1e3 * st.ack_rtt_max_s : NAN);
    json_close_object(&w);
    json_member_str(&w, "link", link_state_str(st.state));
    json_write_key(&w, "problems");
    json_open_array(&w);
    for (int i = 0; i < np; i++)
        json_write_str(&w, problems[i]);
    json_close_array(&w);
    json_member_int(&w, "exit", np ? 1 : 0);
    json_close_object(&w);
    ml_err e = {0};
    const char *text = json_finish(&w, &e);
    if (text)
        printf("%s\n", text);
    json_free(&w);
}

static void probe_text(const char *port, ml_link *l, const probe_obs *o, double seconds)
{
    link_stats st;
    link_get_stats(l, &st);
    const proto_desc *d = link_desc(l);
    printf("rig %s on %s: protocol %u, %u channels at %u Hz\n", link_fw_text(l), port, d->version, d->nchannels,
           d->rate_hz);
    printf("limits: coil %g A, gap current %g A, shaker %g mm, plunger %g mm, up to %g Hz\n", d->coil_limit_a,
           d->gap_current_a, d->travel_mm, d->plunger_travel_mm, d->freq_max_hz);
    printf("streamed %llu samples in %.1f s (%.1f Hz on the rig's clock, %.1f Hz on the host's); %llu CRC errors, "
           "%llu frames dropped, %llu samples lost, %llu protocol errors, %llu retries\n",
           (unsigned long long)o->n, seconds, probe_rate_rig(o), probe_rate_host(o),
           (unsigned long long)st.crc_errors, (unsigned long long)st.dropped, (unsigned long long)st.samples_lost,
           (unsigned long long)st.proto_errors, (unsigned long long)st.retries);
    if (st.acks)
        printf("ACK round trip: %.2f / %.2f / %.2f ms (min / mean / max of %llu)\n", 1e3 * st.ack_rtt_min_s,
               1e3 * st.ack_rtt_sum_s / (double)st.acks, 1e3 * st.ack_rtt_max_s, (unsigned long long)st.acks);
    if (o->fw_cycles > 0)
        printf("the rig's sampling work: at most %.0f core cycles a sample (its cycle counter)\n", o->fw_cycles);
}

/* Exit status (docs/cli.md): 0 the link is healthy; 1 the rig is unusable
 * (no answer, another protocol version, a descriptor outside its ranges) or
 * the probe saw trouble: the link lost, no samples, samples lost, protocol
 * errors, faults raised (OVERRUN only through the samples it loses), a
 * command unanswered, or samples arriving on the
 * host's clock more than 20% off the descriptor's rate; 2 a usage error. */
int cli_probe(cli_ctx *c, int argc, char **argv)
{
    double seconds = 3;
    int json = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (strcmp(argv[i], "--seconds") == 0) {
            if (cli_number("probe", "--seconds", i + 1 < argc ? argv[i + 1] : NULL, &seconds) != 0)
                return 2;
            if (!(seconds > 0 && seconds <= 3600))
                return cli_usage("probe", "--seconds must be in (0, 3600]");
            i++;
        } else
            return cli_usage("probe", "unknown option '%s' (--seconds N, --json)", argv[i]);
    }
    const char *port = c->port ? c->port : "sim";
    ml_link *l;
    ml_err e = {0};
    link_opts o = link_opts_default();
    if (link_open(&l, port, &o, &e) != ML_OK)
        return cli_fail(&e);
    static probe_obs ob;
    memset(&ob, 0, sizeof ob);
    proto_cmd on = link_cmd_stream(1), off = link_cmd_stream(0);
    if (link_command(l, &on, 2.0, NULL, &ob.cmd) != ML_OK)
        ob.stream_failed = 1;
    else
        probe_stream(l, seconds, &ob);
    if (!ob.lost && link_state_of(l) == LINK_UP) {
        ml_err oe = {0};
        link_ack ack;
        if (link_command(l, &off, 2.0, &ack, &oe) == ML_OK && isfinite(ack.detail) && ack.detail > 0)
            ob.fw_cycles = ack.detail; /* a board with a cycle counter says it here (docs/protocol.md) */
        probe_take_faults(l, &ob);
    }
    static char problems[PROBE_MAX_PROBLEMS][ML_ERR_MSG];
    int np = probe_problems(l, &ob, problems);
    if (json)
        probe_json(port, l, &ob, seconds, problems, np);
    else
        probe_text(port, l, &ob, seconds);
    for (int i = 0; i < np; i++)
        fprintf(stderr, "mountlab probe: %s\n", problems[i]);
    link_close(l);
    return np ? 1 : 0;
}
