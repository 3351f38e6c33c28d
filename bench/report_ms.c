/*
 * report_ms.c - the `report_ms` figure (report_ms.h): ui/report's
 * rendering of a stored session, timed on the session the diagnosis figure
 * uses, with that diagnosis stored so the report draws it.
 */
#include "bench/report_ms.h"

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "core/diagnose.h"
#include "core/synth.h"
#include "db/store.h"
#include "ui/report.h"

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

static char fixture_path[4200];
static int64_t fixture_session;

/* The fixture: the store with the session and its stored diagnosis. */
static ml_status fixture(const char *dir, ml_err *e)
{
    snprintf(fixture_path, sizeof fixture_path, "%s/report-bench.db", dir);
    remove(fixture_path);
    mount_params p = params_nominal();
    effect_set hidden = effects_none(), none = effects_none();
    synth_plan plan = synth_plan_default();
    dataset *d = NULL;
    store *st = NULL;
    diag_report *r = calloc(1, sizeof *r);
    char *js = NULL;
    ml_status s = r ? ML_OK : ml_err_set(e, ML_ENOMEM, "report_ms: out of memory");
    if (s == ML_OK)
        s = effects_parse(&hidden, "eddy_lag:tau_e=0.0015", e);
    if (s == ML_OK)
        s = synth_session(&p, &hidden, &plan, NULL, 11, &d, e);
    if (s == ML_OK)
        s = store_open(&st, fixture_path, 0, e);
    if (s == ML_OK)
        s = store_import_dataset(st, d, "bench", "report_ms fixture", &fixture_session, e);
    if (s == ML_OK)
        s = diagnose_session(d, &p, &none, r, e);
    if (s == ML_OK) {
        int n = diagnose_json(r, NULL, 0);
        js = malloc((size_t)n + 1);
        s = js ? ML_OK : ml_err_set(e, ML_ENOMEM, "report_ms: out of memory");
        if (js)
            diagnose_json(r, js, (size_t)n + 1);
    }
    if (s == ML_OK)
        s = store_add_report(st, fixture_session, "diagnose", js, e);
    store_close(st);
    ds_free(d);
    free(r);
    free(js);
    if (s != ML_OK)
        fixture_session = 0;
    return s;
}

ml_status bench_report(bench_ctx *c, double *out, ml_err *e)
{
    if (!fixture_session && fixture(c->dir, e) != ML_OK)
        return e->code;
    store *st = NULL;
    ml_status s = store_open(&st, fixture_path, STORE_READONLY, e);
    svg_out o;
    svg_init(&o);
    double t0 = now_ms();
    if (s == ML_OK)
        s = report_render(st, fixture_session, &o, e);
    out[0] = now_ms() - t0;
    svg_free(&o);
    store_close(st);
    return s;
}
