/*
 * cli_diagnose.c - `diagnose`: the discrepancy workflow on a stored session.
 *
 *     mountlab diagnose SESSION [--effect FILE]... [--json] [--adopt]
 *
 * Loads the session from the store, diagnoses it against the adopted model
 * version (the nominal model when none is adopted; core/diagnose.h), stores
 * the JSON report on the session (kind "diagnose"), and prints either that
 * object (--json, cli.md's contract) or a readable report with the model
 * before and after side by side.  --adopt stores the verdict's model as a
 * new model version whose parent is the one diagnosed against, and adopts
 * it (nothing is stored as a model when the verdict is `none`).  An
 * `unexplained` or `ambiguous` verdict is never adopted (effects.md): the
 * report is still stored and printed, then --adopt is refused with exit 2,
 * saying why (for ambiguous: run the experiment `mountlab design` proposes).
 *
 * --effect FILE (up to EFF_USER_MAX; docs/effects.md, "Effects a person
 * writes") registers the file's effect on the model in force, switched
 * off, so that the diagnosis tries it as a candidate beside the catalogue;
 * a file that is not an effect, or whose name clashes with the catalogue,
 * another file or a written effect of the model in force, is refused
 * (exit 2) before anything is diagnosed.
 *
 * Exit status: 0 done (whatever the verdict); 2 refused (bad arguments, no
 * such session, a session with nothing to compare, --adopt of an
 * unexplained verdict); 1 a store or numerical failure.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/diagnose.h"
#include "app/records.h"
#include "db/store.h"
#include "ui/cli.h"
#include "ui/efile.h"

#define CMD "diagnose"

/* The name of effect id of the report's model (catalogue or written). */
static const char *eff_name(const diag_report *r, int id)
{
    const effect_desc *d = effects_desc(&r->eff_after, id);
    if (!d)
        d = effects_desc(&r->eff_before, id);
    return d ? d->name : "?";
}

/* An effect set for people, into buf: 4 significant digits
 * (effects_format keeps 17, for machines). */
static const char *effects_text(const effect_set *eff, char *buf, size_t len)
{
    size_t w = 0;
    buf[0] = 0;
    for (int i = 0; i < EFF_ALL && w < len; i++) {
        const effect_desc *d = effects_desc(eff, i);
        if (!d || !effects_is_on(eff, (effect_id)i))
            continue;
        w += (size_t)snprintf(buf + w, len - w, "%s%s:", w ? ";" : "", d->name);
        for (int k = 0; k < d->nparams && w < len; k++)
            w += (size_t)snprintf(buf + w, len - w, "%s%s=%.4g", k ? "," : "", d->p[k].name, eff->v[i][k]);
    }
    return buf[0] ? buf : "none";
}

static void print_text(const diag_report *r, long long sid, int64_t model_id)
{
    printf("session %lld: %zu steps compared, against %s\n", sid, r->nsteps,
           model_id ? "the adopted model version" : "the nominal model (none adopted)");
    if (r->nskipped)
        printf("(%zu steps left out: their input is within the noise)\n", r->nskipped);
    printf("gap %.4g over %zu terms (fundamentals and the harmonics the data resolve; about 1 = explained "
           "to the noise)\n",
           r->gap_before, r->nterms);
    if (r->nwhere) {
        printf("\nwhere the model and the data disagree:\n");
        for (int i = 0; i < r->nwhere; i++) {
            const diag_where *w = &r->where[i];
            printf("  %-9s %5.3g-%-5.3g Hz  bias %.3g-%.3g A: %s\n", mount_test_name(w->test), w->f_lo, w->f_hi,
                   w->b_lo, w->b_hi, w->what);
        }
    }
    if (r->verdict != DIAG_NONE)
        printf("\nrefit of the nominal parameters alone: gap %.4g, BIC %.6g (model in force: BIC %.6g)\n",
               r->gap_refit, r->bic_refit, r->bic_before);
    if (r->ncand) {
        printf("\ncandidates, best first:\n  %-20s %10s %14s  %s\n", "effect", "gap", "BIC", "predictor");
        for (int i = 0; i < r->ncand; i++)
            printf("  %-20s %10.4g %14.6g  %s%s\n", eff_name(r, r->cand[i].id), r->cand[i].gap, r->cand[i].bic,
                   diagnose_predictor_name(r->cand[i].predictor), r->cand[i].id >= EFF_COUNT ? " (written)" : "");
    }
    if (r->nwritten)
        printf("\nwritten effects tried: %d; the best gap of the catalogue alone %.4g\n", r->nwritten,
               r->gap_catalogue);
    if (r->npath) {
        printf("\nsearch path:");
        for (int i = 0; i < r->npath; i++) {
            char nb[160] = "";
            size_t w = 0;
            for (int k = 0; k < EFF_ALL && w < sizeof nb; k++)
                if (r->path[i].mask >> k & 1u)
                    w += (size_t)snprintf(nb + w, sizeof nb - w, "%s%s", w ? "+" : "", eff_name(r, k));
            printf("%s %s%s (gap %.3g, dBIC %.4g)", i ? " ->" : "", nb, r->path[i].refit ? "+refit" : "",
                   r->path[i].gap, r->path[i].dbic);
        }
        printf("\n");
    }
    printf("\nverdict: %s -- %s\n", diagnose_verdict_name(r->verdict), r->summary);
    printf("(a model that is the truth scores 1 +- %.2g on these %zu terms)\n", r->gap_sd, r->nterms);
    for (int i = 0; r->verdict == DIAG_NONE && i < r->nlimits; i++) {
        const diag_limit *L = &r->limits[i];
        const effect_desc *ld = effects_desc(&r->eff_before, L->id);
        if (!ld || !ld->nparams)
            continue;
        const effect_param_desc *pd = &ld->p[0];
        if (L->shown && L->whole_range)
            printf("  would have seen %-20s at any value of its range\n", ld->name);
        else if (L->shown && L->v == L->v)
            printf("  would have seen %-20s %s %s %.3g %s\n", ld->name, pd->name, L->below ? "<=" : ">=", L->v,
                   pd->unit);
        else
            printf("  cannot show     %-20s (no value in its range changes these tests enough)\n", ld->name);
    }
    for (int i = 0; r->verdict == DIAG_EFFECT && i < r->neffects; i++) {
        const effect_desc *d = effects_desc(&r->eff_after, r->effects[i].id);
        for (int k = 0; d && k < d->nparams; k++)
            printf("  %s.%s = %.4g %s   (95%%: %.4g .. %.4g)\n", d->name, d->p[k].name, r->effects[i].v[k],
                   d->p[k].unit, r->effects[i].ci_lo[k], r->effects[i].ci_hi[k]);
    }
    if (r->verdict == DIAG_NONE)
        return;
    printf("\n  %-12s %-24s %-24s\n", "", "before", "after");
    char b1[256], b2[256];
    printf("  %-12s %-24s %-24s\n", "effects", effects_text(&r->eff_before, b1, sizeof b1),
           effects_text(&r->eff_after, b2, sizeof b2));
    for (int i = 0; i < PARAM_COUNT; i++) {
        double a = params_get(&r->p_before, i), b = params_get(&r->p_after, i);
        if (a != b)
            printf("  %-12s %-24.6g %-24.6g %s\n", params_table[i].name, a, b, params_table[i].unit);
    }
    printf("  %-12s %-24.4g %-24.4g\n", "gap", r->gap_before, r->gap_after);
}

int cli_diagnose(cli_ctx *c, int argc, char **argv)
{
    const char *sess = NULL, *files[EFF_USER_MAX];
    int json = 0, adopt = 0, nfiles = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--effect")) {
            if (i + 1 >= argc)
                return cli_usage(CMD, "--effect needs an effect FILE");
            if (nfiles == EFF_USER_MAX)
                return cli_usage(CMD, "--effect: at most %d effect files", EFF_USER_MAX);
            files[nfiles++] = argv[++i];
        } else if (!strcmp(argv[i], "--json"))
            json = 1;
        else if (!strcmp(argv[i], "--adopt"))
            adopt = 1;
        else if (argv[i][0] != '-' && !sess)
            sess = argv[i];
        else
            return cli_usage(CMD, "unexpected argument '%s'", argv[i]);
    }
    char *end = NULL;
    long long sid = sess ? strtoll(sess, &end, 10) : 0;
    if (!sess || !*sess || *end || sid < 1)
        return cli_usage(CMD, "SESSION must be a session number (see `mountlab sessions`)");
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
    json_w jw;
    json_init(&jw, JSON_SPACED);
    const char *js = NULL;
    int rc = 0;
    mount_params p;
    effect_set eff;
    int64_t model_id = 0;
    efile_list fl = {0};
    if (!r) {
        ml_err_set(&e, ML_ENOMEM, "diagnose: out of memory");
        goto fail;
    }
    if (store_load_session(st, sid, &d, &e) != ML_OK ||
        store_get_adopted_model(st, &p, &eff, &model_id, &fl, &e) != ML_OK)
        goto fail;
    /* the files' effects: candidates, registered switched off */
    if (efile_add_all(&fl, files, nfiles, &eff, &e) != ML_OK || cli_diagnose_run(d, &p, &eff, &dd, r, &e) != ML_OK)
        goto fail;
    diagnose_json_write(r, &jw);
    if (!(js = json_finish(&jw, &e)))
        goto fail;
    int64_t new_id = 0;
    ml_err ae = {0};
    int refused = adopt && (r->verdict == DIAG_UNEXPLAINED || r->verdict == DIAG_AMBIGUOUS) &&
                  diagnose_adoptable(r, &ae) != ML_OK;
    if (records_store_diagnosis(st, sid, r, js, adopt && !refused, model_id, &new_id, &e) != ML_OK)
        goto fail;
    if (json) {
        printf("%s\n", js);
    } else {
        print_text(r, sid, model_id);
        if (adopt && !refused)
            new_id
                ? printf("\nadopted as model version %lld (parent %lld)\n", (long long)new_id, (long long)model_id)
                : printf("\nnothing to adopt: the model in force stays\n");
    }
    if (refused) { /* the report is stored and shown; the model is not */
        fflush(stdout);
        rc = cli_usage(CMD, "--adopt refused: %s", ae.msg);
        goto done;
    }
    if (json && adopt && new_id)
        fprintf(stderr, "mountlab diagnose: adopted as model version %lld (parent %lld)\n", (long long)new_id,
                (long long)model_id);
    goto done;
fail:
    rc = cli_fail(&e);
done:
    json_free(&jw);
    free(r);
    diagnose_free(dd);
    ds_free(d);
    store_close(st);
    efile_list_free(&fl);
    return rc;
}
