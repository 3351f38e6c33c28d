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
#include "core/params.h"
#include "drivers/link.h"
#include "drivers/rig.h"
#include "drivers/serial.h"
#include "ui/cli.h"

static volatile sig_atomic_t rig_stop;
static void on_signal(int sig) { (void)sig; rig_stop = 1; }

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

int cli_rig(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    rig_opts o = rig_opts_default();
    ml_err e = {0};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        double x;
        if (strcmp(a, "--effect") == 0 && v) {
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
            return cli_usage("rig", "unknown or incomplete option '%s' (--effect NAME:P=V, --seed N, --rate HZ, --params FILE, --trace FILE)", a);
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

/* The --json object: the descriptor as the rig declared it, then what was
 * measured.  A non-finite scale or limit (a broken rig) is null, not nan. */
static int probe_json(const proto_desc *d, uint64_t n, double rate, const link_stats *st)
{
    json_w w;
    json_init(&w, JSON_SPACED);
    json_open_object(&w);
    json_write_key(&w, "rig");
    json_open_object(&w);
    json_write_key(&w, "firmware"); /* NUL-padded, not terminated at 16 characters */
    json_write_strn(&w, d->fw, strnlen(d->fw, PROTO_FW_LEN));
    json_write_key(&w, "rate_hz");
    json_write_uint(&w, d->rate_hz);
    json_write_key(&w, "channels");
    json_write_uint(&w, d->nchannels);
    json_member_bool(&w, "accel", (d->caps & PROTO_CAP_ACCEL) != 0);
    json_write_key(&w, "controller_sections");
    json_write_uint(&w, d->sos_max);
    json_write_key(&w, "max_batch");
    json_write_uint(&w, d->max_batch);
    json_write_key(&w, "tests");
    json_open_array(&w);
    for (int t = 0; t < TEST_RIG_COUNT; t++)
        if (d->tests & (1u << t))
            json_write_str(&w, mount_test_name((mount_test)t));
    json_close_array(&w);
    json_write_key(&w, "scales");
    json_open_object(&w);
    static const char *const scale_key[4] = {"current_a", "disp_mm", "force_n", "accel_ms2"};
    for (int k = 0; k < 4; k++)
        json_member_numf(&w, scale_key[k], "%.9g", d->scale[k]);
    json_close_object(&w);
    json_member_numf(&w, "coil_limit_a", "%g", d->coil_limit_a);
    json_member_numf(&w, "gap_current_a", "%g", d->gap_current_a);
    json_member_numf(&w, "travel_mm", "%g", d->travel_mm);
    json_member_numf(&w, "plunger_travel_mm", "%g", d->plunger_travel_mm);
    json_member_numf(&w, "freq_max_hz", "%g", d->freq_max_hz);
    json_close_object(&w);
    /* dropped: frames lost (sequence gaps); samples_lost also counts a rig's overruns */
    json_write_key(&w, "protocol");
    json_write_uint(&w, d->version);
    json_write_key(&w, "samples");
    json_write_uint(&w, n);
    json_member_numf(&w, "rate_hz", "%.1f", rate);
    json_write_key(&w, "crc_errors");
    json_write_uint(&w, st->crc_errors);
    json_write_key(&w, "dropped");
    json_write_uint(&w, st->dropped);
    json_write_key(&w, "samples_lost");
    json_write_uint(&w, st->samples_lost);
    json_write_key(&w, "retries");
    json_write_uint(&w, st->retries);
    json_close_object(&w);
    return cli_print_json(&w);
}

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
    proto_cmd on = link_cmd_stream(1), off = link_cmd_stream(0);
    if (link_command(l, &on, 2.0, NULL, &e) != ML_OK) {
        link_close(l);
        return cli_fail(&e);
    }
    static link_sample buf[4096];
    uint64_t n = 0;
    double t_first = NAN, t_last = NAN;
    double t0 = link_now();
    while (link_now() - t0 < seconds) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, link_fd(l) >= 0, 20);
        ml_err pe = {0};
        int ev = link_poll(l, link_now(), &pe);
        size_t k;
        while ((k = link_read_samples(l, buf, 4096)) > 0) {
            if (n == 0)
                t_first = buf[0].t;
            t_last = buf[k - 1].t;
            n += k;
        }
        if ((ev & LINK_EV_STATE) && link_state_of(l) == LINK_LOST) {
            link_close(l);
            return cli_fail(&pe);
        }
    }
    link_command(l, &off, 2.0, NULL, &e);
    link_stats st;
    link_get_stats(l, &st);
    const proto_desc *d = link_desc(l);
    double rate = n > 1 && t_last > t_first ? (double)(n - 1) / (t_last - t_first) : 0;
    int status = 0;
    if (json) {
        status = probe_json(d, n, rate, &st);
    } else {
        printf("rig %s on %s: protocol %u, %u channels at %u Hz\n", d->fw, port, d->version, d->nchannels,
               d->rate_hz);
        printf("limits: coil %g A, gap current %g A, shaker %g mm, plunger %g mm, up to %g Hz\n", d->coil_limit_a,
               d->gap_current_a, d->travel_mm, d->plunger_travel_mm, d->freq_max_hz);
        printf("streamed %llu samples in %.1f s (%.1f Hz); %llu CRC errors, %llu frames dropped, %llu samples lost, "
               "%llu retries\n",
               (unsigned long long)n, seconds, rate, (unsigned long long)st.crc_errors,
               (unsigned long long)st.dropped, (unsigned long long)st.samples_lost, (unsigned long long)st.retries);
    }
    link_close(l);
    return status;
}
