/*
 * cli_simulate.c - `simulate`: a synthetic session as raw CSV (docs/diagnose.md).
 *
 *     mountlab simulate --csv FILE [--effect NAME:P=V[,P=V]]... [--seed N]
 *                       [--params FILE] [--plan stiffness|actuator|full|transmissibility] [--noise FACTOR]
 *                       [--force N] [--controller "H(s)"] [--band F1:F2]
 *
 * The sweeps of the shared example data (core/synth.h: 9 runs, 16 log-spaced
 * frequencies 5-80 Hz, 1 kHz, its noise), simulated from the nominal model
 * (or --params) with the effects given hidden in it, written in the raw CSV
 * of raw-csv.md, so that tests and people can take data in which they know
 * the answer through `import` and `diagnose`.  FILE "-" is stdout.  --noise
 * scales every channel's noise (10: a session too noisy to show small effects).
 * Extension: --plan transmissibility sweeps the engine mass on the mount
 * (3-60 Hz, 1 A bias), --force its engine-force amplitude (N, default 10),
 * --controller a current law I_s/F_e in A/N run in the loop on F_e (Tustin
 * at 10 kHz, as the virtual rig runs it) in a second run after the passive
 * one, --band its frequencies (Hz, 16
 * log-spaced; default 3:60).
 *
 * Exit status: 0 done; 2 refused (bad arguments, an unknown effect or
 * parameter, a value out of range); 1 the file could not be written.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/sweep.h"
#include "core/synth.h"
#include "core/tf.h"
#include "db/rawcsv.h"
#include "ui/cli.h"
#include "ui/efile.h"

#define CMD "simulate"

static int read_params(mount_params *p, const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return cli_usage(CMD, "--params: cannot read %s: %s", path, strerror(errno));
    char *text = malloc(1 << 16);
    size_t len = text ? fread(text, 1, (1 << 16) - 1, f) : 0;
    int bad = !text || ferror(f) || !feof(f);
    fclose(f);
    if (bad) {
        free(text);
        return cli_usage(CMD, "--params: cannot read %s (larger than 64 KiB or an I/O error)", path);
    }
    text[len] = 0;
    ml_err e = {0};
    ml_status st = params_parse(p, text, path, &e);
    free(text);
    return st == ML_OK ? 0 : cli_usage(CMD, "--params: %s", e.msg);
}

static int simulate_run(int argc, char **argv, mount_params *pp, effect_set *effp, unsigned long long seed,
                        double noise, const char *plan_name, const char *file);

int cli_simulate(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    const char *file = NULL, *plan_name = "full";
    mount_params p = params_nominal();
    effect_set eff = effects_none();
    unsigned long long seed = 1;
    double noise = 1;
    ml_err e = {0};
    efile_list fl = {0};
    /* the files first, so that --effect NAME:P=V can set a written effect's parameters */
    for (int i = 1; i + 1 < argc; i++)
        if (!strcmp(argv[i], "--effect-file")) {
            int id;
            if (efile_add(&fl, argv[++i], &eff, &id, &e) != ML_OK) {
                efile_list_free(&fl);
                return e.code == ML_EIO ? cli_fail(&e) : cli_usage(CMD, "--effect-file: %s", e.msg);
            }
            effects_enable(&eff, (effect_id)id);
        }
    int rc = simulate_run(argc, argv, &p, &eff, seed, noise, plan_name, file);
    efile_list_free(&fl);
    return rc;
}

static int simulate_run(int argc, char **argv, mount_params *pp, effect_set *effp, unsigned long long seed,
                        double noise, const char *plan_name, const char *file)
{
    mount_params p = *pp;
    effect_set eff = *effp;
    ml_err e = {0};
    double force = 10, band[2] = {0, 0};
    const char *law = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (i + 1 >= argc &&
            (!strcmp(a, "--csv") || !strcmp(a, "--effect") || !strcmp(a, "--effect-file") ||
             !strcmp(a, "--seed") || !strcmp(a, "--params") || !strcmp(a, "--plan") || !strcmp(a, "--noise") ||
             !strcmp(a, "--force") || !strcmp(a, "--controller") || !strcmp(a, "--band")))
            return cli_usage(CMD, "%s needs a value", a);
        if (!strcmp(a, "--csv")) {
            file = argv[++i];
        } else if (!strcmp(a, "--effect")) {
            if (effects_parse(&eff, argv[++i], &e) != ML_OK)
                return cli_usage(CMD, "--effect: %s", e.msg);
        } else if (!strcmp(a, "--effect-file")) {
            i++; /* loaded before */
        } else if (!strcmp(a, "--seed")) {
            char *end = NULL;
            errno = 0;
            seed = strtoull(argv[++i], &end, 10);
            if (errno || !*argv[i] || *end || argv[i][0] == '-')
                return cli_usage(CMD, "--seed: '%s' is not a non-negative integer", argv[i]);
        } else if (!strcmp(a, "--params")) {
            if (read_params(&p, argv[++i]) != 0)
                return 2;
        } else if (!strcmp(a, "--plan")) {
            plan_name = argv[++i];
        } else if (!strcmp(a, "--noise")) {
            if (params_parse_double(argv[++i], &noise) != 0 || !(noise >= 0) || noise > 1000)
                return cli_usage(CMD, "--noise: '%s' is not a factor in 0..1000", argv[i]);
        } else if (!strcmp(a, "--force")) {
            if (params_parse_double(argv[++i], &force) != 0 || !(force > 0) || force > SWEEP_IL_EXCITER_N)
                return cli_usage(CMD, "--force: '%s' is not an engine-force amplitude in (0, %g] N", argv[i],
                                 SWEEP_IL_EXCITER_N);
        } else if (!strcmp(a, "--controller")) {
            law = argv[++i];
        } else if (!strcmp(a, "--band")) {
            char lo[64], hi[64];
            const char *colon = strchr(argv[++i], ':');
            size_t n = colon ? (size_t)(colon - argv[i]) : 0;
            if (!colon || n >= sizeof lo || strlen(colon + 1) >= sizeof hi)
                return cli_usage(CMD, "--band: '%s' is not F1:F2", argv[i]);
            memcpy(lo, argv[i], n);
            lo[n] = 0;
            snprintf(hi, sizeof hi, "%s", colon + 1);
            if (params_parse_double(lo, &band[0]) != 0 || params_parse_double(hi, &band[1]) != 0 ||
                !(band[0] > 0) || !(band[1] > band[0]) || band[1] > SWEEP_IL_FREQ_MAX_HZ)
                return cli_usage(CMD, "--band: '%s' is not F1:F2 with 0 < F1 < F2 <= %g Hz", argv[i],
                                 SWEEP_IL_FREQ_MAX_HZ);
        } else {
            return cli_usage(CMD, "unexpected argument '%s'", a);
        }
    }
    if (!file)
        return cli_usage(CMD, "where to? (--csv FILE)");
    synth_plan plan;
    if (synth_plan_named(plan_name, &plan, &e) != ML_OK)
        return cli_usage(CMD, "--plan: %s", e.msg);
    if (band[1] > 0) {
        plan.tr_f_lo = band[0];
        plan.tr_f_hi = band[1];
    }
    for (int i = 0; i < plan.nruns; i++)
        if (plan.runs[i].test == TEST_TRANSMISSIBILITY)
            plan.runs[i].force_n = force;
    if (law) { /* the passive run, then the same with the current law in the loop */
        if (plan.nruns != 1 || plan.runs[0].test != TEST_TRANSMISSIBILITY)
            return cli_usage(CMD, "--controller needs --plan transmissibility");
        synth_run *r = &plan.runs[plan.nruns++];
        *r = plan.runs[0];
        tf h;
        if (tf_parse(&h, law, &e) != ML_OK || tf_tustin(&h, 10000, 0, &r->law, &e) != ML_OK)
            return cli_usage(CMD, "--controller '%s': %s", law, e.msg);
    }
    synth_noise nz = synth_noise_default();
    nz.force_n *= noise, nz.disp_mm *= noise, nz.current_a *= noise;
    dataset *d = NULL;
    if (synth_session(&p, &eff, &plan, &nz, seed, &d, &e) != ML_OK)
        return cli_fail(&e);
    FILE *f = strcmp(file, "-") == 0 ? stdout : fopen(file, "w");
    if (!f) {
        ml_err_set(&e, ML_EIO, "simulate: cannot write %s: %s", file, strerror(errno));
        ds_free(d);
        return cli_fail(&e);
    }
    ml_status st = rawcsv_write(f, d, &e);
    int to_stdout = f == stdout;
    int closed = to_stdout ? fflush(f) : fclose(f);
    if (closed != 0 && st == ML_OK)
        st = ml_err_set(&e, ML_EIO, "simulate: writing %s: %s", to_stdout ? "stdout" : file, strerror(errno));
    ds_free(d);
    return st == ML_OK ? 0 : cli_fail(&e);
}
