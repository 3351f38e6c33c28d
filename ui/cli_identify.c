/*
 * cli_identify.c - `identify`: fit the nominal parameters to a stored session.
 *
 *     mountlab identify SESSION [--what passive|solenoid|all] [--params FILE]
 *                      [--no-store] [--json]
 *
 * Loads the session's samples, analyses every step of the tests the problem
 * uses (core/phasor: stiffness for passive, actuator and plunger for
 * solenoid, all of them for all: one joint fit, an extension of cli.md),
 * fits (core/identify) starting from the adopted model version
 * (or nominal, or --params FILE over nominal), stores the result as a new
 * model version with origin "identify" and its parent the adopted one (not
 * adopted itself), and the JSON report on the session (kind "identify").
 *
 * --json prints cli.md's object: {"params": {...}, "ci95": {"K_r": [lo, hi],
 * ...}, "fixed": [...], "gap": g}, plus "held" (the values the fixed
 * parameters were held at), "why" (one sentence per fixed parameter),
 * "gap_before", "steps" and "model" (the stored version, 0 with --no-store).
 *
 * Exit status: 0 done; 2 refused (bad arguments, unknown session, a session
 * without steps of the problem's tests); 1 a store failure or a fit that
 * did not converge.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/identify.h"
#include "core/phasor.h"
#include "app/records.h"
#include "db/store.h"
#include "ui/cli.h"

#define CMD "identify"

typedef struct id_opts {
    long long session;
    identify_what what;
    const char *params_file;
    int json, store;
} id_opts;

static int parse_opts(int argc, char **argv, id_opts *o)
{
    const char *sess = NULL;
    *o = (id_opts){.what = IDENTIFY_PASSIVE, .store = 1};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--json") == 0)
            o->json = 1;
        else if (strcmp(a, "--no-store") == 0)
            o->store = 0;
        else if (strcmp(a, "--what") == 0 && i + 1 < argc) {
            const char *w = argv[++i];
            if (strcmp(w, "passive") == 0)
                o->what = IDENTIFY_PASSIVE;
            else if (strcmp(w, "solenoid") == 0)
                o->what = IDENTIFY_SOLENOID;
            else if (strcmp(w, "all") == 0)
                o->what = IDENTIFY_ALL;
            else
                return cli_usage(CMD, "--what is passive, solenoid or all, not '%s'", w);
        } else if (strcmp(a, "--params") == 0 && i + 1 < argc)
            o->params_file = argv[++i];
        else if (a[0] != '-' && !sess)
            sess = a;
        else
            return cli_usage(CMD, "unexpected argument '%s'", a);
    }
    char *end = NULL;
    o->session = sess ? strtoll(sess, &end, 10) : 0;
    if (!sess || !*sess || *end || o->session < 1)
        return cli_usage(CMD, "SESSION must be a session number (see `mountlab sessions`)");
    return 0;
}

/* "name = value" lines from path over *p. */
static ml_status read_params(const char *path, mount_params *p, ml_err *e)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return ml_err_set(e, errno == ENOENT ? ML_ENOTFOUND : ML_EIO, "--params: open %s: %s", path,
                          strerror(errno));
    char buf[16384];
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    int bad = ferror(f) || !feof(f);
    fclose(f);
    if (bad)
        return ml_err_set(e, ML_EINVAL, "--params: cannot read %s (too large or I/O error)", path);
    buf[n] = 0;
    return params_parse(p, buf, path, e);
}

/* Analyse the steps of the problem's tests; a step the analysis refuses is
 * reported on stderr and left out. */
static phasor_step *analyse(const dataset *d, identify_what what, size_t *n, ml_err *e)
{
    phasor_step *ps = calloc(ds_count_steps(d) + 1, sizeof *ps);
    if (!ps) {
        ml_err_set(e, ML_ENOMEM, "identify: out of memory");
        return NULL;
    }
    size_t m = 0;
    for (size_t i = 0; i < d->nruns; i++) {
        const ds_run *r = &d->runs[i];
        if (!identify_uses(what, r->test))
            continue;
        for (size_t j = 0; j < r->nsteps; j++) {
            ml_err se = {0};
            if (phasor_analyse(d, r, &r->steps[j], SINE_MAX_HARM, &ps[m], &se) == ML_OK)
                m++;
            else
                fprintf(stderr, "mountlab identify: left out: %s\n", se.msg);
        }
    }
    *n = m;
    return ps;
}

/* The report as JSON into a malloc'ed string (stored and printed); NULL and
 * *e on failure.  A non-finite interval or gap is null. */
static char *report_json(const identify_result *r, size_t nsteps, long long model, ml_err *e)
{
    json_w w;
    json_init(&w, JSON_SPACED);
    json_open_object(&w);
    json_write_key(&w, "params");
    json_open_object(&w);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (r->role[i] == IDENTIFY_FITTED)
            json_member_numf(&w, params_table[i].name, "%.10g", params_get(&r->p, i));
    json_close_object(&w);
    json_write_key(&w, "ci95");
    json_open_object(&w);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (r->role[i] == IDENTIFY_FITTED) {
            json_write_key(&w, params_table[i].name);
            json_open_array(&w);
            json_write_numf(&w, "%.10g", r->ci_lo[i]);
            json_write_numf(&w, "%.10g", r->ci_hi[i]);
            json_close_array(&w);
        }
    json_close_object(&w);
    json_write_key(&w, "fixed");
    json_open_array(&w);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (r->role[i] == IDENTIFY_FIXED)
            json_write_str(&w, params_table[i].name);
    json_close_array(&w);
    json_write_key(&w, "held");
    json_open_object(&w);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (r->role[i] == IDENTIFY_FIXED)
            json_member_numf(&w, params_table[i].name, "%.10g", params_get(&r->p, i));
    json_close_object(&w);
    json_write_key(&w, "why");
    json_open_object(&w);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (r->role[i] == IDENTIFY_FIXED)
            json_member_str(&w, params_table[i].name, r->why[i]);
    json_close_object(&w);
    json_member_numf(&w, "gap", "%.6g", r->gap);
    json_member_numf(&w, "gap_before", "%.6g", r->gap_before);
    json_write_key(&w, "steps");
    json_write_uint(&w, nsteps);
    json_member_int(&w, "model", model);
    json_close_object(&w);
    const char *text = json_finish(&w, e);
    char *out = text ? strdup(text) : NULL;
    if (text && !out)
        ml_err_set(e, ML_ENOMEM, "identify: out of memory");
    json_free(&w);
    return out;
}

static void print_human(const identify_result *r, identify_what what, size_t nsteps, long long sid,
                        long long model)
{
    printf("identify %s on session %lld: %zu steps, %d parameters fitted\n",
           what == IDENTIFY_PASSIVE    ? "passive"
           : what == IDENTIFY_SOLENOID ? "solenoid"
                                       : "all",
           sid, nsteps, r->nfit);
    printf("  %-9s %14s   %-31s %s\n", "parameter", "value", "95% interval", "unit");
    for (int i = 0; i < PARAM_COUNT; i++)
        if (r->role[i] == IDENTIFY_FITTED)
            printf("  %-9s %14.6g   [%12.6g, %12.6g]   %s\n", params_table[i].name, params_get(&r->p, i),
                   r->ci_lo[i], r->ci_hi[i], params_table[i].unit);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (r->role[i] == IDENTIFY_FIXED)
            printf("  %-9s fixed: %s\n", params_table[i].name, r->why[i]);
    printf("  gap %.4g (before %.4g); reduced chi^2 %.4g on %d degrees of freedom\n", r->gap, r->gap_before,
           r->chi2_red, r->dof);
    if (model)
        printf("  stored as model version %lld (not adopted)\n", model);
}

/* report_json for records_store_identification, once the model has its id. */
typedef struct report_arg {
    const identify_result *res;
    size_t nsteps;
} report_arg;

static char *report_for(long long model, void *arg, ml_err *e)
{
    const report_arg *a = arg;
    return report_json(a->res, a->nsteps, model, e);
}

int cli_identify(cli_ctx *c, int argc, char **argv)
{
    id_opts o;
    if (parse_opts(argc, argv, &o) != 0)
        return 2;
    ml_err e = {0};
    const char *path = cli_db_path(c, &e);
    store *st = NULL;
    if (!path || store_open(&st, path, 0, &e) != ML_OK)
        return cli_fail(&e);

    dataset *d = NULL;
    phasor_step *ps = NULL;
    char *json = NULL;
    int rc = 0;
    mount_params start;
    int64_t parent = 0;
    size_t n = 0;
    identify_result res;
    long long model = 0;
    if (store_get_adopted_model(st, &start, NULL, &parent, NULL, &e) != ML_OK ||
        (o.params_file && read_params(o.params_file, &start, &e) != ML_OK) ||
        store_load_session(st, o.session, &d, &e) != ML_OK)
        goto fail;
    if (!(ps = analyse(d, o.what, &n, &e)))
        goto fail;
    if (identify_steps(ps, n, o.what, &start, &res, &e) != ML_OK) {
        ml_err_prefix(&e, "session %lld: ", o.session);
        goto fail;
    }
    /* The model version and the report go in together or not at all. */
    if (o.store) {
        int64_t id = 0;
        report_arg ra = {&res, n};
        if (records_store_identification(st, o.session, parent, &res.p, report_for, &ra, &id, &json, &e) != ML_OK)
            goto fail;
        model = (long long)id;
    } else if (!(json = report_json(&res, n, model, &e))) {
        goto fail;
    }
    if (o.json)
        printf("%s\n", json);
    else
        print_human(&res, o.what, n, o.session, model);
    goto done;
fail:
    rc = cli_fail(&e);
done:
    free(json);
    free(ps);
    ds_free(d);
    store_close(st);
    return rc;
}
