/*
 * cli_bench.c - `mountlab bench [--json] [--quick] [--no-peer] [--only KEY]`.
 *
 * Runs every figure of bench_table several times (median, min, max), then the
 * scipy peer (bench/peer.py under Debian's /usr/bin/python3) on the same
 * inputs, and prints one table: figure, mountlab, peer, ratio (how many times
 * better mountlab is, whichever the direction of the unit).  With --json one
 * object whose top-level keys are the figures' medians, plus "peer",
 * "ratio", "detail" and "checks".
 */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "ui/bench.h"
#include "ui/cli.h"

typedef struct fig {
    double med, min, max;
    double peer;
    char why[160];
} fig;

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void peer_path(char *buf, size_t len)
{
    const char *env = getenv("MOUNTLAB_PEER");
    if (env && *env) {
        snprintf(buf, len, "%s", env);
        return;
    }
    char exe[PATH_MAX];
    ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (n > 0) {
        exe[n] = 0;
        char *slash = strrchr(exe, '/');
        if (slash) {
            *slash = 0;
            /* build/mountlab or ./mountlab */
            snprintf(buf, len, "%s/bench/peer.py", exe);
            if (access(buf, R_OK) == 0)
                return;
            snprintf(buf, len, "%s/../bench/peer.py", exe);
            if (access(buf, R_OK) == 0)
                return;
        }
    }
    snprintf(buf, len, "bench/peer.py");
}

/* Run the peer; it prints "key value" lines (figures, and check_* outputs). */
static int run_peer(const bench_ctx *c, fig *figs, double *checks, int nchecks, char *why, size_t whylen)
{
    char script[PATH_MAX], cmd[2 * PATH_MAX + 64];
    peer_path(script, sizeof script);
    if (access("/usr/bin/python3", X_OK) != 0) {
        snprintf(why, whylen, "no /usr/bin/python3 (make bench installs python3-scipy)");
        return -1;
    }
    snprintf(cmd, sizeof cmd, "/usr/bin/python3 '%s' '%s' %s 2>&1", script, c->dir, c->quick ? "--quick" : "");
    FILE *p = popen(cmd, "r");
    if (!p) {
        snprintf(why, whylen, "cannot start the peer: %s", strerror(errno));
        return -1;
    }
    char line[512], last[512] = "";
    while (fgets(line, sizeof line, p)) {
        char key[128];
        double v;
        if (sscanf(line, "%127s %lf", key, &v) == 2) {
            for (int i = 0; i < bench_count; i++)
                if (strcmp(key, bench_table[i].key) == 0)
                    figs[i].peer = v;
            int ci;
            if (sscanf(key, "check_%d", &ci) == 1 && ci >= 0 && ci < nchecks)
                checks[ci] = v;
        } else {
            snprintf(last, sizeof last, "%s", line);
        }
    }
    int st = pclose(p);
    if (st != 0) {
        snprintf(why, whylen, "the peer failed: %s", last);
        return -1;
    }
    return 0;
}

static double ratio(const bench_desc *d, const fig *f)
{
    if (!isfinite(f->med) || !isfinite(f->peer) || f->med <= 0 || f->peer <= 0)
        return NAN;
    return d->higher_better ? f->med / f->peer : f->peer / f->med;
}

static void json_num(double v)
{
    if (isfinite(v))
        printf("%.6g", v);
    else
        printf("null");
}

int cli_bench(cli_ctx *cc, int argc, char **argv)
{
    (void)cc;
    int json = 0, quick = 0, nopeer = 0;
    const char *only = NULL;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (strcmp(argv[i], "--quick") == 0)
            quick = 1;
        else if (strcmp(argv[i], "--no-peer") == 0)
            nopeer = 1;
        else if (strcmp(argv[i], "--only") == 0 && i + 1 < argc)
            only = argv[++i];
        else
            return cli_usage("bench", "unknown option '%s' (--json, --quick, --no-peer, --only KEY)", argv[i]);
    }
    char dir[] = "/tmp/mountlab-bench-XXXXXX";
    if (!mkdtemp(dir)) {
        fprintf(stderr, "mountlab bench: cannot create a temporary folder: %s\n", strerror(errno));
        return 1;
    }
    static char exe[PATH_MAX];
    ssize_t nexe = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (nexe > 0)
        exe[nexe] = 0;
    bench_ctx c = {.quick = quick, .dir = dir, .exe = nexe > 0 ? exe : NULL};
    c.latency_ms[0] = c.latency_ms[1] = NAN;
    for (int k = 0; k < 16; k++)
        c.check[k] = NAN;
    ml_err e = {0};
    if (bench_write_inputs(&c, &e) != ML_OK)
        return cli_fail(&e);
    fig figs[64];
    int reps = quick ? 3 : 7;
    for (int i = 0; i < bench_count; i++) {
        fig *f = &figs[i];
        memset(f, 0, sizeof *f);
        f->med = f->min = f->max = f->peer = NAN;
        if (only && strcmp(only, bench_table[i].key) != 0)
            continue;
        double v[16];
        int nv = 0;
        for (int r = 0; r < reps; r++) {
            ml_err fe = {0};
            double x = bench_table[i].run(&c, &fe);
            if (!isfinite(x)) {
                snprintf(f->why, sizeof f->why, "%s", fe.msg[0] ? fe.msg : "failed");
                break;
            }
            v[nv++] = x;
        }
        if (nv == reps) {
            qsort(v, (size_t)nv, sizeof v[0], cmp_double);
            f->med = v[nv / 2];
            f->min = v[0];
            f->max = v[nv - 1];
        }
        if (!json)
            fprintf(stderr, "bench: %-22s %s\n", bench_table[i].key, f->why[0] ? f->why : "done");
    }
    double peer_checks[16];
    for (int k = 0; k < 16; k++)
        peer_checks[k] = NAN;
    char peer_why[600] = "";
    if (!nopeer)
        run_peer(&c, figs, peer_checks, 16, peer_why, sizeof peer_why);
    else
        snprintf(peer_why, sizeof peer_why, "--no-peer");

    if (json) {
        printf("{");
        for (int i = 0; i < bench_count; i++) {
            printf("\"%s\": ", bench_table[i].key);
            json_num(figs[i].med);
            printf(", ");
        }
        printf("\"peer\": {");
        int first = 1;
        for (int i = 0; i < bench_count; i++) {
            if (!isfinite(figs[i].peer))
                continue;
            printf("%s\"%s\": ", first ? "" : ", ", bench_table[i].key);
            json_num(figs[i].peer);
            first = 0;
        }
        printf("}, \"ratio\": {");
        first = 1;
        for (int i = 0; i < bench_count; i++) {
            double r = ratio(&bench_table[i], &figs[i]);
            if (!isfinite(r))
                continue;
            printf("%s\"%s\": ", first ? "" : ", ", bench_table[i].key);
            json_num(r);
            first = 0;
        }
        printf("}, \"detail\": {");
        for (int i = 0; i < bench_count; i++) {
            printf("%s\"%s\": {\"unit\": \"%s\", \"median\": ", i ? ", " : "", bench_table[i].key,
                   bench_table[i].unit);
            json_num(figs[i].med);
            printf(", \"min\": ");
            json_num(figs[i].min);
            printf(", \"max\": ");
            json_num(figs[i].max);
            printf(", \"repetitions\": %d}", reps);
        }
        printf("}, \"checks\": {");
        first = 1;
        for (int k = 0; k < 16; k++) {
            if (!isfinite(c.check[k]))
                continue;
            printf("%s\"%d\": {\"mountlab\": ", first ? "" : ", ", k);
            json_num(c.check[k]);
            printf(", \"peer\": ");
            json_num(peer_checks[k]);
            printf("}");
            first = 0;
        }
        printf("}");
        if (peer_why[0]) {
            printf(", \"peer_note\": \"");
            for (const char *s = peer_why; *s; s++)
                if (*s != '"' && *s != '\\' && *s != '\n')
                    putchar(*s);
            printf("\"");
        }
        printf("}\n");
    } else {
        printf("%-27s %12s %12s %9s  %s\n", "figure", "mountlab", "peer", "ratio", "unit");
        for (int i = 0; i < bench_count; i++) {
            const fig *f = &figs[i];
            printf("%-27s %12.4g %12.4g %8.1fx  %s", bench_table[i].key, f->med, f->peer,
                   ratio(&bench_table[i], f), bench_table[i].unit);
            if (isfinite(f->med))
                printf(" (min %.4g, max %.4g)", f->min, f->max);
            if (f->why[0])
                printf(" [%s]", f->why);
            printf("\n");
        }
        int bad = 0;
        for (int k = 0; k < 16; k++)
            if (isfinite(c.check[k]) && isfinite(peer_checks[k]) &&
                fabs(c.check[k] - peer_checks[k]) > bench_check_tol[k] * fmax(1e-12, fabs(c.check[k]))) {
                printf("CHECK %d differs: mountlab %.12g, peer %.12g\n", k, c.check[k], peer_checks[k]);
                bad = 1;
            }
        if (!bad && !peer_why[0])
            printf("equal-work checks: mountlab and the peer computed the same results\n");
        if (peer_why[0])
            printf("peer: %s\n", peer_why);
    }
    char rm[128];
    snprintf(rm, sizeof rm, "rm -rf '%s'", dir);
    if (system(rm) != 0)
        fprintf(stderr, "mountlab bench: could not remove %s\n", dir);
    return 0;
}
