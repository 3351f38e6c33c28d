/*
 * fw_figures.c - the firmware's figures, from firmware/bench.sh (see
 * fw_figures.h).
 */
#include "bench/fw_figures.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char fw_json[4096];
static int fw_state; /* 0 not run, 1 ok, -1 failed (fw_why) */
static char fw_why[ML_ERR_MSG];

/* firmware/bench.sh beside the mountlab program's folder or its parent. */
static int find_script(const bench_ctx *c, char *buf, size_t len)
{
    if (!c->mountlab)
        return -1;
    char dir[4096];
    snprintf(dir, sizeof dir, "%s", c->mountlab);
    char *slash = strrchr(dir, '/');
    if (slash)
        *slash = 0;
    else
        snprintf(dir, sizeof dir, ".");
    const char *up[] = {"", "/.."};
    for (int i = 0; i < 2; i++) {
        snprintf(buf, len, "%s%s/firmware/bench.sh", dir, up[i]);
        if (access(buf, R_OK) == 0)
            return 0;
    }
    return -1;
}

static ml_status run_once(bench_ctx *c, ml_err *e)
{
    if (fw_state == 1)
        return ML_OK;
    if (fw_state == -1)
        return ml_err_set(e, ML_EIO, "%s", fw_why);
    char script[4200], cmd[8600];
    fw_state = -1;
    if (find_script(c, script, sizeof script) != 0) {
        snprintf(fw_why, sizeof fw_why, "firmware/bench.sh not found beside %s (a source tree is needed)",
                 c->mountlab ? c->mountlab : "mountlab");
        return ml_err_set(e, ML_EIO, "%s", fw_why);
    }
    /* the images of the mountlab program's own build (build-asan/mountlab
     * has build-asan/firmware), else the script's default (build/) */
    char bdir[4096], elf[4200], benv[4300] = "";
    snprintf(bdir, sizeof bdir, "%s", c->mountlab);
    char *sl = strrchr(bdir, '/');
    if (sl) {
        *sl = 0;
        snprintf(elf, sizeof elf, "%s/firmware/qemu/mountlab-qemu.elf", bdir);
        if (access(elf, R_OK) == 0)
            snprintf(benv, sizeof benv, "BUILD='%s' ", bdir);
    }
    snprintf(cmd, sizeof cmd, "%sMOUNTLAB_BIN='%s' sh '%s' --json 2>/dev/null", benv, c->mountlab, script);
    FILE *p = popen(cmd, "r");
    if (!p) {
        snprintf(fw_why, sizeof fw_why, "cannot run %s: %s", script, strerror(errno));
        return ml_err_set(e, ML_EIO, "%s", fw_why);
    }
    size_t n = fread(fw_json, 1, sizeof fw_json - 1, p);
    fw_json[n] = 0;
    if (pclose(p) != 0 || !strstr(fw_json, "\"fw_flash_kib\"")) {
        snprintf(fw_why, sizeof fw_why, "%s failed (make firmware first)", script);
        return ml_err_set(e, ML_EIO, "%s", fw_why);
    }
    fw_state = 1;
    return ML_OK;
}

/* The number after "key": in the script's one-line JSON; ML_EIO when it is
 * missing or null. */
static ml_status get(const char *key, double *out, ml_err *e)
{
    char pat[64];
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    const char *s = strstr(fw_json, pat);
    char *end = NULL;
    if (s)
        *out = strtod(s + strlen(pat), &end);
    if (!s || end == s + strlen(pat))
        return ml_err_set(e, ML_EIO, "firmware/bench.sh gave no %s", key);
    return ML_OK;
}

ml_status bench_fw_speed(bench_ctx *c, double *out, ml_err *e)
{
    double lost = 1, dropped = 1;
    if (run_once(c, e) != ML_OK || get("fw_cycles_per_sample_est", &out[0], e) != ML_OK)
        return e->code;
    /* the instruction count is QEMU's, whatever the host did; the delivery
     * over the pty is the host's: a probe that gave nothing, or a loss,
     * makes it no figure (said) */
    ml_err pe = {0};
    if (get("fw_samples_per_s", &out[1], &pe) != ML_OK || get("fw_samples_lost", &lost, &pe) != ML_OK ||
        get("fw_dropped", &dropped, &pe) != ML_OK) {
        fprintf(stderr, "bench: fw_samples_per_s: %s (the probe of the emulated firmware gave no figure)\n",
                pe.msg);
        out[1] = NAN;
    } else if (lost != 0 || dropped != 0) {
        fprintf(stderr,
                "bench: fw_samples_per_s: the emulated firmware lost %g samples (%g frames dropped) "
                "over its pty: no figure (is the machine busy?)\n",
                lost, dropped);
        out[1] = NAN;
    }
    return ML_OK;
}

ml_status bench_fw_size(bench_ctx *c, double *out, ml_err *e)
{
    if (run_once(c, e) != ML_OK || get("fw_flash_kib", &out[0], e) != ML_OK ||
        get("fw_ram_kib", &out[1], e) != ML_OK)
        return e->code;
    return ML_OK;
}
