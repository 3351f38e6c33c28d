/*
 * main.c - mountlab-bench [--json] [--quick] [--no-peer] [--only KEY]: the
 * benchmark program (`mountlab bench` runs it: ui/cli_bench.c).
 *
 * Runs every measurement of bench_table several times (median, min, max of
 * each figure), then the scipy peer (bench/peer.py under Debian's
 * /usr/bin/python3) on the same inputs, and prints one table: figure,
 * mountlab, peer, ratio (how many times better mountlab is, whichever the
 * direction of the unit).  With --json one object whose top-level keys are
 * the figures' medians, plus "peer", "ratio", "detail" and "checks"
 * (docs/performance.md).  --only KEY runs the one measurement that gives the
 * figure KEY (with its sibling figure, if it has one).
 *
 * The console figures run the mountlab program under tmux: $MOUNTLAB_BIN
 * (set by `mountlab bench`), else `mountlab` beside this program, else
 * ../mountlab (build/mountlab-bench beside ./mountlab), else
 * ../../bin/mountlab (an install: PREFIX/libexec/mountlab/mountlab-bench).
 */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <gsl/gsl_errno.h>

#include "bench/bench.h"
#include "core/json.h"
#include "ui/cli.h"

#define MAX_FIGS 64

typedef struct fig {
    const bench_fig *d;
    double med, min, max;
    double peer;
    char why[400];
} fig;

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* This program's folder into dir[len]; 0, or -1 if unknown. */
static int self_dir(char *dir, size_t len)
{
    char exe[PATH_MAX];
    ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (n <= 0)
        return -1;
    exe[n] = 0;
    char *slash = strrchr(exe, '/');
    if (!slash)
        return -1;
    *slash = 0;
    snprintf(dir, len, "%s", exe);
    return 0;
}

/* The first of the candidates (relative to this program's folder) that
 * passes access(mode), into buf; 0, or -1 if none. */
static int find_beside(char *buf, size_t len, const char *const *cand, int mode)
{
    char dir[PATH_MAX];
    if (self_dir(dir, sizeof dir) != 0)
        return -1;
    for (; *cand; cand++) {
        snprintf(buf, len, "%s/%s", dir, *cand);
        if (access(buf, mode) == 0)
            return 0;
    }
    return -1;
}

static const char *mountlab_path(char *buf, size_t len)
{
    const char *env = getenv("MOUNTLAB_BIN");
    if (env && *env)
        return env;
    static const char *const cand[] = {"mountlab", "../mountlab", "../../bin/mountlab", NULL};
    return find_beside(buf, len, cand, X_OK) == 0 ? buf : NULL;
}

/* bench/peer.py: $MOUNTLAB_PEER, else beside this program (an install),
 * else ../bench/peer.py (build/mountlab-bench in the source tree). */
static void peer_path(char *buf, size_t len)
{
    const char *env = getenv("MOUNTLAB_PEER");
    if (env && *env) {
        snprintf(buf, len, "%s", env);
        return;
    }
    static const char *const cand[] = {"peer.py", "../bench/peer.py", "bench/peer.py", NULL};
    if (find_beside(buf, len, cand, R_OK) != 0)
        snprintf(buf, len, "bench/peer.py");
}

/* Run the peer; it prints "key value" lines (figures, and check_* outputs). */
static int run_peer(const bench_ctx *c, fig *figs, int nfigs, double *checks, char *why, size_t whylen)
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
            for (int i = 0; i < nfigs; i++)
                if (strcmp(key, figs[i].d->key) == 0)
                    figs[i].peer = v;
            int ci;
            if (sscanf(key, "check_%d", &ci) == 1 && ci >= 0 && ci < BENCH_NCHECK)
                checks[ci] = v;
        } else {
            line[strcspn(line, "\n")] = 0;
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

static double ratio(const fig *f)
{
    if (!isfinite(f->med) || !isfinite(f->peer) || f->med <= 0 || f->peer <= 0)
        return NAN;
    return f->d->higher_better ? f->med / f->peer : f->peer / f->med;
}

/* Repeat measurement row reps times; its figures go to figs[0..nfig). */
static void measure(bench_ctx *c, const bench_desc *row, int reps, fig *figs, int verbose)
{
    double v[BENCH_MAX_FIGS][16];
    int nv = 0;
    for (int r = 0; r < reps && r < 16; r++) {
        ml_err fe = {0};
        double out[BENCH_MAX_FIGS] = {NAN, NAN};
        if (row->run(c, out, &fe) != ML_OK) {
            for (int k = 0; k < row->nfig; k++)
                snprintf(figs[k].why, sizeof figs[k].why, "%s", fe.msg[0] ? fe.msg : "failed");
            break;
        }
        for (int k = 0; k < row->nfig; k++)
            v[k][nv] = out[k];
        nv++;
    }
    for (int k = 0; k < row->nfig; k++) {
        fig *f = &figs[k];
        int finite = nv == reps;
        for (int r = 0; finite && r < nv; r++)
            finite = isfinite(v[k][r]);
        if (finite) {
            qsort(v[k], (size_t)nv, sizeof v[k][0], cmp_double);
            f->med = v[k][nv / 2];
            f->min = v[k][0];
            f->max = v[k][nv - 1];
        } else if (!f->why[0]) {
            snprintf(f->why, sizeof f->why, "the measurement gave no value");
        }
        if (verbose || f->why[0]) /* a failure is said in JSON mode too, on stderr */
            fprintf(stderr, "bench: %-22s %s\n", f->d->key, f->why[0] ? f->why : "done");
    }
}

static int print_json(const fig *figs, int nfigs, int reps, const bench_ctx *c, const double *peer_checks,
                      const char *peer_why)
{
    json_w w;
    json_init(&w, JSON_SPACED);
    json_open_object(&w);
    for (int i = 0; i < nfigs; i++)
        json_member_numf(&w, figs[i].d->key, "%.6g", figs[i].med);
    json_write_key(&w, "peer");
    json_open_object(&w);
    for (int i = 0; i < nfigs; i++)
        if (isfinite(figs[i].peer))
            json_member_numf(&w, figs[i].d->key, "%.6g", figs[i].peer);
    json_close_object(&w);
    json_write_key(&w, "ratio");
    json_open_object(&w);
    for (int i = 0; i < nfigs; i++)
        if (isfinite(ratio(&figs[i])))
            json_member_numf(&w, figs[i].d->key, "%.6g", ratio(&figs[i]));
    json_close_object(&w);
    json_write_key(&w, "detail");
    json_open_object(&w);
    for (int i = 0; i < nfigs; i++) {
        json_write_key(&w, figs[i].d->key);
        json_open_object(&w);
        json_member_str(&w, "unit", figs[i].d->unit);
        json_member_numf(&w, "median", "%.6g", figs[i].med);
        json_member_numf(&w, "min", "%.6g", figs[i].min);
        json_member_numf(&w, "max", "%.6g", figs[i].max);
        json_member_int(&w, "repetitions", reps);
        json_close_object(&w);
    }
    json_close_object(&w);
    json_write_key(&w, "checks");
    json_open_object(&w);
    for (int k = 0; k < BENCH_NCHECK; k++) {
        if (!isfinite(c->check[k]))
            continue;
        char key[16];
        snprintf(key, sizeof key, "%d", k);
        json_write_key(&w, key);
        json_open_object(&w);
        json_member_numf(&w, "mountlab", "%.6g", c->check[k]);
        json_member_numf(&w, "peer", "%.6g", peer_checks[k]);
        json_close_object(&w);
    }
    json_close_object(&w);
    if (peer_why[0])
        json_member_str(&w, "peer_note", peer_why);
    json_close_object(&w);
    return cli_print_json(&w);
}

static void print_table(const fig *figs, int nfigs, const bench_ctx *c, const double *peer_checks,
                        const char *peer_why)
{
    printf("%-27s %12s %12s %9s  %s\n", "figure", "mountlab", "peer", "ratio", "unit");
    for (int i = 0; i < nfigs; i++) {
        const fig *f = &figs[i];
        printf("%-27s %12.4g %12.4g %8.1fx  %s", f->d->key, f->med, f->peer, ratio(f), f->d->unit);
        if (isfinite(f->med))
            printf(" (min %.4g, max %.4g)", f->min, f->max);
        if (f->why[0])
            printf(" [%s]", f->why);
        printf("\n");
    }
    int bad = 0;
    for (int k = 0; k < BENCH_NCHECK; k++)
        if (isfinite(c->check[k]) && isfinite(peer_checks[k]) &&
            fabs(c->check[k] - peer_checks[k]) > bench_check_tol[k] * fmax(1e-12, fabs(c->check[k]))) {
            printf("CHECK %d differs: mountlab %.12g, peer %.12g\n", k, c->check[k], peer_checks[k]);
            bad = 1;
        }
    if (!bad && !peer_why[0])
        printf("equal-work checks: mountlab and the peer computed the same results\n");
    if (peer_why[0])
        printf("peer: %s\n", peer_why);
}

int main(int argc, char **argv)
{
    gsl_set_error_handler_off(); /* GSL reports through return codes, as in mountlab */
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
    fig figs[MAX_FIGS];
    int nfigs = 0, known = !only;
    for (int i = 0; i < bench_count; i++)
        for (int k = 0; k < bench_table[i].nfig && nfigs < MAX_FIGS; k++) {
            figs[nfigs] = (fig){.d = &bench_table[i].fig[k], .med = NAN, .min = NAN, .max = NAN, .peer = NAN};
            known |= only && strcmp(only, figs[nfigs].d->key) == 0;
            nfigs++;
        }
    if (!known)
        return cli_usage("bench", "--only: no figure is called '%s'", only);
    char dir[] = "/tmp/mountlab-bench-XXXXXX";
    if (!mkdtemp(dir)) {
        fprintf(stderr, "mountlab bench: cannot create a temporary folder: %s\n", strerror(errno));
        return 1;
    }
    char mlbuf[PATH_MAX];
    bench_ctx c = {.quick = quick, .dir = dir, .mountlab = mountlab_path(mlbuf, sizeof mlbuf)};
    for (int k = 0; k < BENCH_NCHECK; k++)
        c.check[k] = NAN;
    ml_err e = {0};
    if (bench_write_inputs(&c, &e) != ML_OK)
        return cli_fail(&e);
    int reps = quick ? 3 : 7;
    for (int i = 0, at = 0; i < bench_count; at += bench_table[i].nfig, i++) {
        int wanted = !only;
        for (int k = 0; k < bench_table[i].nfig; k++)
            wanted |= only && strcmp(only, bench_table[i].fig[k].key) == 0;
        if (wanted)
            measure(&c, &bench_table[i], reps, &figs[at], !json);
    }
    double peer_checks[BENCH_NCHECK];
    for (int k = 0; k < BENCH_NCHECK; k++)
        peer_checks[k] = NAN;
    char peer_why[600] = "";
    if (!nopeer)
        run_peer(&c, figs, nfigs, peer_checks, peer_why, sizeof peer_why);
    else
        snprintf(peer_why, sizeof peer_why, "--no-peer");

    int status = 0;
    if (json)
        status = print_json(figs, nfigs, reps, &c, peer_checks, peer_why);
    else
        print_table(figs, nfigs, &c, peer_checks, peer_why);
    char rm[128];
    snprintf(rm, sizeof rm, "rm -rf '%s'", dir);
    if (system(rm) != 0)
        fprintf(stderr, "mountlab bench: could not remove %s\n", dir);
    return status;
}
