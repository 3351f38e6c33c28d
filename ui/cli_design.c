/*
 * cli_design.c - `design`: the next experiment, from a session's diagnosis.
 *
 *     mountlab design SESSION [--budget SECONDS] [--for EFFECT] [--effect FILE]... [--json] [-o SCRIPT]
 *
 * Diagnoses the session against the adopted model (exactly as `diagnose`
 * does: the same data give the same report, so the models the proposal
 * tells apart are the diagnosis's own; it is stored as the session's
 * "diagnose" report when none is stored yet), then proposes the steps that
 * would tell what the verdict left open (core/nextexp.h): separate two
 * hypotheses (ambiguous, or two close candidates), pin down a named
 * effect's parameters (effect, refit), or lower the detection limits
 * (none; --for EFFECT: that one).  Prints the proposal (--json: one object,
 * docs/cli.md) and writes it as a script (-o SCRIPT; - is stdout; default:
 * none) that `mountlab run --append SESSION SCRIPT` executes.
 *
 * Exit status: 0 done; 2 refused (bad arguments, an unknown session or
 * effect, a budget too small for one step, a verdict with nothing to test;
 * nothing is written); 1 a store or numerical failure.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/records.h"
#include "core/diagnose.h"
#include "core/nextexp.h"
#include "core/params.h"
#include "core/script.h"
#include "db/store.h"
#include "ui/cli.h"
#include "ui/efile.h"
#include "ui/outfile.h"

#define CMD "design"

static void print_text(const nx_plan *p, const diag_report *r, long long sid, const char *script)
{
    printf("session %lld: verdict %s, %zu steps compared\n", sid, diagnose_verdict_name(r->verdict), r->nsteps);
    printf("the next experiment (goal: %s): %d steps, %.1f s of rig time of a budget of %g s\n",
           nextexp_goal_name(p->goal), p->nsteps, p->seconds, p->budget_s);
    printf("\n  %-10s %7s %7s %7s %9s %8s\n", "test", "bias A", "osc A", "amp mm", "freq Hz", "window s");
    for (int i = 0; i < p->nsteps; i++) {
        const nx_step *s = &p->step[i];
        printf("  %-10s %7.3g %7.3g %7.3g %9.4g %8.3g\n", mount_test_name(s->test), s->bias_a, s->osc_a, s->amp_mm,
               s->freq_hz, s->window_s);
    }
    printf("\nexpected: %s\n", p->summary);
    if (script)
        printf("\nthe script (mountlab run --append %lld SCRIPT):\n%s", sid, script);
}

int cli_design(cli_ctx *c, int argc, char **argv)
{
    const char *sess = NULL, *files[EFF_USER_MAX], *out = NULL, *for_name = NULL;
    int json = 0, nfiles = 0;
    double budget = NX_BUDGET_S;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--effect")) {
            if (i + 1 >= argc)
                return cli_usage(CMD, "--effect needs an effect FILE");
            if (nfiles == EFF_USER_MAX)
                return cli_usage(CMD, "--effect: at most %d effect files", EFF_USER_MAX);
            files[nfiles++] = argv[++i];
        } else if (!strcmp(argv[i], "--budget")) {
            if (i + 1 >= argc || params_parse_double(argv[i + 1], &budget) != 0 || !(budget > 0))
                return cli_usage(CMD, "--budget needs a positive number of seconds, not '%s'",
                                 i + 1 < argc ? argv[i + 1] : "");
            i++;
        } else if (!strcmp(argv[i], "--for")) {
            if (i + 1 >= argc)
                return cli_usage(CMD, "--for needs an EFFECT name (see docs/effects.md)");
            for_name = argv[++i];
        } else if (!strcmp(argv[i], "-o")) {
            if (i + 1 >= argc)
                return cli_usage(CMD, "-o needs a SCRIPT file name (- is stdout)");
            out = argv[++i];
        } else if (!strcmp(argv[i], "--json"))
            json = 1;
        else if (argv[i][0] != '-' && !sess)
            sess = argv[i];
        else
            return cli_usage(CMD, "unexpected argument '%s'", argv[i]);
    }
    char *end = NULL;
    long long sid = sess ? strtoll(sess, &end, 10) : 0;
    if (!sess || !*sess || *end || sid < 1)
        return cli_usage(CMD, "SESSION must be a session number (see `mountlab sessions`)");
    {
        sweep_interlock il0 = sweep_interlock_default();
        sweep_settings s00 = sweep_settings_default(&il0);
        double one = s00.settle_s + s00.dwell_s;
        if (budget < one)
            return cli_usage(CMD, "--budget %g s is too small for one step (settle %g s + window %g s)", budget,
                             s00.settle_s, s00.dwell_s);
    }
    if (out && json && !strcmp(out, "-"))
        return cli_usage(CMD, "-o - and --json both write to stdout: choose one");
    ml_err e = {0};
    const char *path = cli_db_path(c, &e);
    if (!path)
        return cli_fail(&e);
    store *st = NULL;
    if (store_open(&st, path, 0, &e) != ML_OK)
        return cli_fail(&e);
    dataset *d = NULL;
    diag_data *dd = NULL;
    diag_report *r = calloc(1, sizeof *r);
    nx_plan *p = calloc(1, sizeof *p);
    char *script = NULL;
    int rc = 0;
    mount_params mp;
    effect_set eff;
    int64_t model_id = 0;
    efile_list fl = {0};
    json_w jw;
    json_init(&jw, JSON_SPACED);
    if (!r || !p) {
        ml_err_set(&e, ML_ENOMEM, "design: out of memory");
        goto fail;
    }
    if (store_load_session(st, sid, &d, &e) != ML_OK ||
        store_get_adopted_model(st, &mp, &eff, &model_id, &fl, &e) != ML_OK)
        goto fail;
    if (efile_add_all(&fl, files, nfiles, &eff, &e) != ML_OK) /* written hypotheses, as `diagnose --effect` */
        goto fail;
    nx_opts o = {budget, -1, NULL};
    if (for_name) {
        o.for_id = effects_find_in(&eff, for_name);
        if (o.for_id < 0) {
            ml_err_set(&e, ML_EINVAL, "design: --for %s: no such effect in the catalogue (docs/effects.md)%s",
                       for_name, nfiles ? " or the files given" : "");
            goto fail;
        }
    }
    if (cli_diagnose_run(d, &mp, &eff, &dd, r, &e) != ML_OK)
        goto fail;
    if (nextexp_design(dd, r, &o, p, &e) != ML_OK)
        goto fail;
    int n = nextexp_script(p, r, NULL, 0);
    script = malloc((size_t)n + 1);
    if (!script) {
        ml_err_set(&e, ML_ENOMEM, "design: out of memory");
        goto fail;
    }
    nextexp_script(p, r, script, (size_t)n + 1);
    /* the proposal must be a script `run` accepts, inside the budget */
    sweep_interlock il = sweep_interlock_default();
    sweep_settings s0 = sweep_settings_default(&il);
    sweep_program prog = {0};
    if (script_parse(script, "design", &s0, &il, &prog, NULL, &e) != ML_OK) {
        ml_err_prefix(&e, "design: the proposal does not check (a bug): ");
        e.code = ML_ENUMERIC;
        goto fail;
    }
    sweep_program_free(&prog);
    /* the diagnosis the proposal stands on, stored when the session has none yet */
    char *stored = NULL;
    ml_err ge = {0};
    if (store_get_report(st, sid, "diagnose", &stored, &ge) == ML_ENOTFOUND) {
        int64_t none = 0;
        char *js = NULL;
        json_w dw;
        json_init(&dw, JSON_SPACED);
        diagnose_json_write(r, &dw);
        if ((js = (char *)json_finish(&dw, &e)) == NULL ||
            records_store_diagnosis(st, sid, r, js, 0, model_id, &none, &e) != ML_OK) {
            json_free(&dw);
            goto fail;
        }
        json_free(&dw);
    }
    free(stored);
    if (out) {
        outfile of;
        if (outfile_open(&of, out, &e) != ML_OK)
            goto fail;
        fputs(script, of.f);
        if (outfile_commit(&of, &e) != ML_OK)
            goto fail;
    }
    if (json) {
        nextexp_json_write(p, r, &jw);
        const char *js = json_finish(&jw, &e);
        if (!js)
            goto fail;
        printf("%s\n", js);
    } else if (!out || strcmp(out, "-")) {
        print_text(p, r, sid, out ? NULL : script);
    }
    goto done;
fail:
    rc = cli_fail(&e);
done:
    json_free(&jw);
    free(script);
    free(p);
    free(r);
    diagnose_free(dd);
    ds_free(d);
    store_close(st);
    efile_list_free(&fl);
    return rc;
}
