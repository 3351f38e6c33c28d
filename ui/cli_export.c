/*
 * cli_export.c - `export SESSION --results FILE` and `export SESSION --uff
 * FILE`: a stored session's per-step results for other tools (cli_store.c
 * parses the command line and keeps `--csv`, the raw samples).
 *
 *     mountlab export SESSION --results FILE [--json]
 *     mountlab export SESSION --uff FILE
 *
 * --results: one row per step (ui/results.h says where each number comes
 * from): set-points, the measured phasor and its standard error, magnitude
 * and phase, K', K'' and the loss factor for stiffness and tuning, THD, the
 * model's prediction (what `mountlab model` prints at the same set-points)
 * and the normalised residual.  CSV unless FILE ends in ".json" or --json
 * is given.  Numbers are written with the fewest of 15-17 significant digits
 * that read back to the same doubles (core/json's one number form); a quantity that does not apply is empty in CSV and
 * null in JSON.
 *
 * --uff: one Universal File Format dataset 58 per run (ui/uff.h): the
 * measured frequency response over frequency, ID lines naming the session,
 * run, test and bias.
 *
 * Both write through a temporary file renamed into place.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/json.h"
#include "db/store.h"
#include "ui/cli.h"
#include "ui/outfile.h"
#include "ui/results.h"
#include "ui/uff.h"

/* The columns of --results, in order: one table for CSV and JSON alike. */
typedef enum col_kind { C_INT, C_TEXT, C_NUM } col_kind;
typedef struct col {
    const char *name;
    col_kind kind;
} col;

/* clang-format off */
static const col cols[] = {
    {"session", C_INT}, {"run", C_INT}, {"step", C_INT}, {"test", C_TEXT}, {"unit", C_TEXT},
    {"freq_hz", C_NUM}, {"bias_a", C_NUM}, {"osc_a", C_NUM}, {"amp_mm", C_NUM}, {"source", C_TEXT},
    {"re", C_NUM}, {"im", C_NUM}, {"se", C_NUM}, {"mag", C_NUM}, {"mag_se", C_NUM},
    {"phase_deg", C_NUM}, {"phase_se_deg", C_NUM}, {"k_storage", C_NUM}, {"k_loss", C_NUM},
    {"loss_factor", C_NUM}, {"loss_factor_se", C_NUM}, {"thd", C_NUM}, {"model_re", C_NUM},
    {"model_im", C_NUM}, {"model_mag", C_NUM}, {"model_phase_deg", C_NUM}, {"resid", C_NUM},
    /* extension: the transmissibility test */
    {"force_n", C_NUM}, {"law_re", C_NUM}, {"law_im", C_NUM}, {"zeta_mag", C_NUM}, {"zeta_model_mag", C_NUM},
};
/* clang-format on */
#define NCOLS (sizeof cols / sizeof cols[0])

typedef struct cell {
    long long i;
    const char *s;
    double v;
} cell;

static void row_cells(const results_table *t, const results_row *r, cell c[NCOLS])
{
    double nan = NAN, deg = 180 / M_PI;
    int ok = r->source != RESULTS_NONE, mod = isfinite(creal(r->model));
    c[0].i = (long long)t->detail->s.id;
    c[1].i = r->run_no;
    c[2].i = r->step_no;
    c[3].s = mount_test_name(r->test);
    c[4].s = mount_test_unit(r->test);
    c[5].v = r->freq_hz;
    c[6].v = r->bias_a;
    c[7].v = r->osc_a;
    c[8].v = r->amp_mm;
    c[9].s = results_source_name(r->source);
    c[10].v = ok ? creal(r->meas) : nan;
    c[11].v = ok ? cimag(r->meas) : nan;
    c[12].v = r->se;
    c[13].v = r->mag;
    c[14].v = r->mag_se;
    c[15].v = r->phase_deg;
    c[16].v = r->phase_se_deg;
    c[17].v = r->k_re;
    c[18].v = r->k_im;
    c[19].v = r->loss;
    c[20].v = r->loss_se;
    c[21].v = r->thd;
    c[22].v = mod ? creal(r->model) : nan;
    c[23].v = mod ? cimag(r->model) : nan;
    c[24].v = mod ? cabs(r->model) : nan;
    c[25].v = mod ? carg(r->model) * deg : nan;
    c[26].v = r->resid;
    int tr = r->test == TEST_TRANSMISSIBILITY;
    c[27].v = tr ? r->force_n : nan;
    c[28].v = tr ? creal(r->law) : nan;
    c[29].v = tr ? cimag(r->law) : nan;
    c[30].v = tr ? cabs(r->zeta) : nan;
    c[31].v = tr ? cabs(r->zeta_model) : nan;
}

/* The project's round-trip number form (core/json), for CSV too. */
static void put_num(FILE *f, double v)
{
    char buf[JSON_NUM_MAX];
    json_fmt_double(buf, v);
    fputs(buf, f);
}

static void write_csv(FILE *f, const results_table *t)
{
    for (size_t k = 0; k < NCOLS; k++)
        fprintf(f, "%s%s", k ? "," : "", cols[k].name);
    fputc('\n', f);
    for (size_t i = 0; i < t->nrows; i++) {
        cell c[NCOLS];
        row_cells(t, &t->rows[i], c);
        for (size_t k = 0; k < NCOLS; k++) {
            if (k)
                fputc(',', f);
            if (cols[k].kind == C_INT)
                fprintf(f, "%lld", c[k].i);
            else if (cols[k].kind == C_TEXT)
                fputs(c[k].s, f); /* names from the project's tables: no commas or quotes */
            else if (isfinite(c[k].v))
                put_num(f, c[k].v);
        }
        fputc('\n', f);
    }
}

static ml_status write_json(FILE *f, const results_table *t, ml_err *e)
{
    char eff[1024];
    effects_format(&t->eff, eff, sizeof eff);
    json_w w;
    json_init(&w, JSON_SPACED);
    json_open_object(&w);
    json_member_int(&w, "session", (long long)t->detail->s.id);
    json_write_key(&w, "model");
    json_open_object(&w);
    json_member_str(&w, "source", t->model_source);
    json_member_int(&w, "version", (long long)t->model_id);
    json_member_str(&w, "effects", eff);
    json_close_object(&w);
    json_write_key(&w, "steps");
    json_open_array(&w);
    json_set_separator(&w, ",\n ");
    for (size_t i = 0; i < t->nrows; i++) {
        cell c[NCOLS];
        row_cells(t, &t->rows[i], c);
        json_open_object(&w);
        for (size_t k = 0; k < NCOLS; k++) {
            if (cols[k].kind == C_INT)
                json_member_int(&w, cols[k].name, c[k].i);
            else if (cols[k].kind == C_TEXT)
                json_member_str(&w, cols[k].name, c[k].s);
            else
                json_member_num(&w, cols[k].name, c[k].v); /* non-finite: null */
        }
        json_close_object(&w);
    }
    json_close_array(&w);
    json_close_object(&w);
    const char *text = json_finish(&w, e);
    if (text)
        fprintf(f, "%s\n", text);
    json_free(&w);
    return text ? ML_OK : e->code;
}

/* ---- UFF 58 ------------------------------------------------------------ */

/* What the run's function is, in dataset 58's words. */
static void uff_axes(mount_test test, uff_frf *u)
{
    u->x = (uff_axis){UFF_DT_FREQUENCY, 0, 0, 0, "Frequency", "Hz"};
    u->zax = (uff_axis){UFF_DT_UNKNOWN, 0, 0, 0, NULL, NULL};
    if (test == TEST_PLUNGER)
        u->num = (uff_axis){UFF_DT_ACCELERATION, 1, 0, 0, "Plunger acceleration", "m/s^2"};
    else
        u->num = (uff_axis){UFF_DT_REACTION_FORCE, 0, 1, 0, "Transmitted force", "N"};
    if (test == TEST_STIFFNESS || test == TEST_TUNING) {
        u->den = (uff_axis){UFF_DT_DISPLACEMENT, 1, 0, 0, "Engine displacement", "mm"};
        u->ref_entity = "SHAKER";
    } else if (test == TEST_TRANSMISSIBILITY) {
        u->den = (uff_axis){UFF_DT_EXCITATION_FORCE, 0, 1, 0, "Engine force", "N"};
        u->ref_entity = "ENGINE";
    } else {
        u->den = (uff_axis){UFF_DT_GENERAL, 0, 0, 0, "Coil current", "A"};
        u->ref_entity = "COIL";
    }
    u->resp_entity = "MOUNT";
    u->resp_node = 1;
    u->resp_dir = 3; /* +Z: the mount's axis, the force measured at the chassis */
    u->ref_node = 2;
    u->ref_dir = test == TEST_STIFFNESS || test == TEST_TUNING || test == TEST_TRANSMISSIBILITY ? 3 : 0;
}

static ml_status write_uff(FILE *f, const results_table *t, ml_err *e)
{
    const store_session *s = &t->detail->s;
    char date[32] = "NONE";
    time_t when = (time_t)s->started;
    struct tm tm;
    static const char *mon[] = {"JAN", "FEB", "MAR", "APR", "MAY", "JUN",
                                "JUL", "AUG", "SEP", "OCT", "NOV", "DEC"};
    if (s->started > 0 && gmtime_r(&when, &tm))
        snprintf(date, sizeof date, "%02d-%s-%02d %02d:%02d:%02d", tm.tm_mday, mon[tm.tm_mon], tm.tm_year % 100,
                 tm.tm_hour, tm.tm_min, tm.tm_sec);
    int written = 0;
    for (size_t k = 0; k < t->nruns; k++) {
        const results_run *run = &t->runs[k];
        double *fr = malloc(run->n * sizeof *fr);
        double complex *h = malloc(run->n * sizeof *h);
        if (!fr || !h) {
            free(fr);
            free(h);
            return ml_err_set(e, ML_ENOMEM, "export: out of memory");
        }
        size_t n = 0;
        for (size_t i = 0; i < run->n; i++) {
            const results_row *r = &t->rows[run->first + i];
            if (r->source == RESULTS_NONE)
                continue;
            fr[n] = r->freq_hz;
            h[n++] = r->meas;
        }
        int shaker = run->test == TEST_STIFFNESS || run->test == TEST_TUNING;
        int tr = run->test == TEST_TRANSMISSIBILITY;
        char id1[96], id2[96], id4[96], id5[96];
        snprintf(id1, sizeof id1, "mountlab session %lld run %d %s %s %s", (long long)s->id, run->run_no,
                 mount_test_name(run->test),
                 shaker ? "dynamic stiffness"
                 : tr   ? "transmissibility"
                        : "actuator gain",
                 mount_test_unit(run->test));
        snprintf(id2, sizeof id2, "session %lld run %d test %s bias %g A", (long long)s->id, run->run_no,
                 mount_test_name(run->test), run->bias_a);
        if (shaker)
            snprintf(id4, sizeof id4, "bias %g A amplitude %g mm", run->bias_a, run->amp_mm);
        else if (tr)
            snprintf(id4, sizeof id4, "bias %g A engine force %g N", run->bias_a, run->force_n);
        else
            snprintf(id4, sizeof id4, "bias %g A oscillation %g A", run->bias_a, run->osc_a);
        snprintf(id5, sizeof id5, "operator %s", s->operator_[0] ? s->operator_ : "unknown");
        uff_frf u;
        memset(&u, 0, sizeof u);
        u.id[0] = id1;
        u.id[1] = id2;
        u.id[2] = date;
        u.id[3] = id4;
        u.id[4] = id5;
        u.func_id = run->run_no;
        u.version = 1;
        u.z = run->bias_a;
        uff_axes(run->test, &u);
        u.n = n;
        u.freq_hz = fr;
        u.h = h;
        ml_status st = n ? uff_write_frf(f, &u, e) : ML_OK;
        written += n > 0;
        free(fr);
        free(h);
        if (st != ML_OK)
            return st;
    }
    if (!written)
        return ml_err_set(e, ML_EINVAL, "session %lld: no step could be analysed: nothing to export",
                          (long long)s->id);
    return ML_OK;
}

static int ends_with(const char *s, const char *tail)
{
    size_t a = strlen(s), b = strlen(tail);
    return a >= b && strcmp(s + a - b, tail) == 0;
}

int cli_export_results(cli_ctx *c, long long sid, const char *file, cli_export_kind kind)
{
    ml_err e = {0};
    store *st = NULL;
    if (cli_open_session_store(c, sid, &st, &e) != ML_OK)
        return cli_fail(&e);
    results_table *t = NULL;
    ml_status s = results_load(st, sid, &t, &e);
    store_close(st);
    if (s != ML_OK)
        return cli_fail(&e);
    if (kind == CLI_EXPORT_RESULTS && ends_with(file, ".json"))
        kind = CLI_EXPORT_JSON;
    outfile of;
    s = outfile_open(&of, file, &e);
    if (s == ML_OK) {
        if (kind == CLI_EXPORT_UFF)
            s = write_uff(of.f, t, &e);
        else if (kind == CLI_EXPORT_JSON)
            s = write_json(of.f, t, &e);
        else
            write_csv(of.f, t);
        if (s == ML_OK)
            s = outfile_commit(&of, &e);
        else
            outfile_abort(&of);
    }
    results_free(t);
    return s == ML_OK ? 0 : cli_fail(&e);
}
