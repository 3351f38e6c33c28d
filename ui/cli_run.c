/*
 * cli_run.c - `mountlab run SCRIPT`: a console script, headless.
 *
 *     mountlab [--db PATH] [--port PORT] run [--append SESSION [--force]] SCRIPT|- [--json] [--quiet] [--check]
 *
 * --check parses and checks the script, prints its plan and exits (0 or 2)
 * without opening the rig or the store.
 * The whole script is parsed and checked first (core/script): a bad line or
 * an interlock refuses it with exit status 2, every bad line named
 * ("sweep.txt:7: ..."), before the rig is opened or the store touched.
 * Otherwise one run is one session: the shell (app/shell) opens the rig and
 * the store, runs the program, records every step, and returns the rig to
 * rest.  Progress goes to stderr, one line per step; the results to stdout,
 * a table per run (frequency, measured transfer function with standard
 * errors, the adopted model's value, the normalised residual), or one JSON
 * object with --json.  Exit 0 done, 1 failed at run time (link lost, a
 * limit tripped: the event is recorded and the coil zeroed), 2 refused.
 *
 * --append SESSION (issue 23) records the runs into that stored session
 * instead, numbered after its last (app/shell's shell_run_appended): an
 * unknown session, one still being recorded, a rig that is not the
 * session's (unless --force) are refused with exit 2 before anything moves
 * or is stored, like a bad script.
 */
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/gmreq.h"
#include "core/phasor.h"
#include "core/script.h"
#include "ui/cli.h"
#include "app/shell.h"

#define SCRIPT_MAX (1u << 20)

static volatile sig_atomic_t interrupted;

static void on_signal(int sig)
{
    (void)sig;
    interrupted = 1;
}

static char *read_script(const char *path, ml_err *e)
{
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    if (!f) {
        ml_err_set(e, ML_EINVAL, "open %s: %s", path, strerror(errno));
        return NULL;
    }
    char *buf = malloc(SCRIPT_MAX + 1);
    size_t n = buf ? fread(buf, 1, SCRIPT_MAX + 1, f) : 0;
    int bad = !buf || ferror(f);
    if (f != stdin)
        fclose(f);
    if (bad) {
        free(buf);
        ml_err_set(e, buf ? ML_EIO : ML_ENOMEM, "read %s failed", path);
        return NULL;
    }
    if (n > SCRIPT_MAX) {
        free(buf);
        ml_err_set(e, ML_EINVAL, "%s: longer than %u bytes", path, SCRIPT_MAX);
        return NULL;
    }
    if (memchr(buf, 0, n)) {
        free(buf);
        ml_err_set(e, ML_EPARSE, "%s: contains a NUL byte (not a text file)", path);
        return NULL;
    }
    buf[n] = 0;
    return buf;
}

/* Every line of a multi-line message, prefixed. */
static int refuse(const ml_err *e)
{
    const char *p = e->msg;
    while (*p) {
        const char *nl = strchr(p, '\n');
        int len = nl ? (int)(nl - p) : (int)strlen(p);
        fprintf(stderr, "mountlab run: %.*s\n", len, p);
        p += len + (nl != NULL);
    }
    return ml_status_exit(e->code);
}

static double deg(double complex z) { return carg(z) * 180.0 / M_PI; }

/* The GM requirement check (core/gmreq, thesis Figure 2-15) of one
 * stiffness run, from its step results: the criteria with a number are
 * pass/fail with the figures; the others print nothing here. */
static void print_requirements(const shell *sh, int run)
{
    phasor_step ps[256];
    size_t n = 0;
    for (size_t i = 0; i < shell_result_count(sh) && n < 256; i++) {
        const shell_result *r = shell_result_at(sh, i);
        if (r->run_no != run || !r->ok || (r->test != TEST_STIFFNESS && r->test != TEST_TUNING))
            continue;
        phasor_step *p = &ps[n++];
        memset(p, 0, sizeof *p);
        p->test = r->test;
        p->freq_hz = r->sp.freq_hz;
        p->omega = 2 * M_PI * r->sp.freq_hz;
        p->bias_a = r->sp.bias_a;
        p->in_amp = r->sp.amp_mm;
        p->mag.v = cabs(r->meas);
        p->mag.se = r->se;
        p->k_re.v = creal(r->meas);
        p->k_im.v = cimag(r->meas);
        p->loss.v = creal(r->meas) != 0 ? cimag(r->meas) / creal(r->meas) : NAN;
    }
    gmreq_check c[GMREQ_COUNT];
    ml_err e = {0};
    if (n < 2 || gmreq_evaluate(ps, n, 0, c, &e) != ML_OK)
        return;
    for (int k = 0; k < GMREQ_COUNT; k++)
        if (gmreq_table[k].ratio_check && c[k].verdict != GMREQ_NOT_MEASURABLE)
            printf("# GM requirement %d (%s): %s: %s\n", c[k].number, gmreq_table[k].condition,
                   gmreq_verdict_name(c[k].verdict), c[k].note);
}

/* Extension (issue 24): after a transmissibility run with a current law, the
 * reduction zeta_Tr (eq. 4.32) per frequency, measured beside the model's,
 * the difference in standard errors, and the current the law drew. */
static void print_reduction(const shell *sh, int run)
{
    int head = 0;
    for (size_t i = 0; i < shell_result_count(sh); i++) {
        const shell_result *r = shell_result_at(sh, i);
        if (r->run_no != run || !r->ok || r->test != TEST_TRANSMISSIBILITY || !r->sp.controller[0])
            continue;
        if (!head++)
            printf(
                "# reduction zeta_Tr = T_r / T_r,passive (model's passive), measured and predicted for the law:\n"
                "#  %8s %10s %9s %10s %7s %10s\n",
                "freq_hz", "zeta", "zeta_se", "model", "resid", "current_a");
        double d = cabs(r->zeta - r->zeta_model) / (sqrt(2.0) * r->zeta_se);
        printf("#  %8.4g %10.4f %9.2g %10.4f %7.2f %10.4g\n", r->sp.freq_hz, cabs(r->zeta), r->zeta_se,
               cabs(r->zeta_model), d, cabs(r->law) * r->sp.force_n);
    }
}

static void print_tables(const shell *sh)
{
    int run = -1;
    for (size_t i = 0; i < shell_result_count(sh); i++) {
        const shell_result *r = shell_result_at(sh, i);
        if (r->run_no != run) {
            if (run >= 0) {
                print_requirements(sh, run);
                print_reduction(sh, run);
            }
            run = r->run_no;
            if (r->test == TEST_TRANSMISSIBILITY)
                printf("%s# run %d: %s, bias %g A, force %g N%s%s%s; |T_r| in %s\n", i ? "\n" : "", run,
                       mount_test_name(r->test), r->sp.bias_a, r->sp.force_n,
                       r->sp.controller[0] ? ", law \"" : "", r->sp.controller,
                       r->sp.controller[0] ? "\" A/N" : "", mount_test_unit(r->test));
            else
                printf("%s# run %d: %s, bias %g A, osc %g A, amp %g mm; %s in %s\n", i ? "\n" : "", run,
                       mount_test_name(r->test), r->sp.bias_a, r->sp.osc_a, r->sp.amp_mm,
                       r->test == TEST_ACTUATOR || r->test == TEST_PLUNGER ? "|F/I|" : "|K|",
                       mount_test_unit(r->test));
            printf("%10s %12s %10s %10s %9s %12s %10s %8s\n", "freq_hz", "mag", "mag_se", "phase_deg", "phase_se",
                   "model_mag", "model_deg", "resid");
        }
        if (!r->ok) {
            printf("%10.4g %12s\n", r->sp.freq_hz, "(no fit)");
            continue;
        }
        double mag = cabs(r->meas);
        printf("%10.4g %12.6g %10.3g %10.4f %9.4f %12.6g %10.4f %8.3f\n", r->sp.freq_hz, mag, r->se, deg(r->meas),
               mag > 0 ? r->se / mag * 180 / M_PI : NAN, cabs(r->model), deg(r->model), r->resid);
    }
    if (run >= 0) {
        print_requirements(sh, run);
        print_reduction(sh, run);
    }
}

/* The --json object (cli.md); measured numbers at 10 significant digits,
 * undefined ones (no fit, a dead step) as null. */
static int print_json(const shell *sh, int code, const ml_err *e)
{
    shell_status ss;
    shell_get_status(sh, &ss);
    json_w w;
    json_init(&w, JSON_SPACED);
    json_open_object(&w);
    json_member_int(&w, "session", ss.session_id);
    if (ss.appended) /* extension (issue 23): the runs were appended to it */
        json_member_bool(&w, "appended", 1);
    json_member_int(&w, "exit", code);
    json_member_str(&w, "error", code ? e->msg : NULL);
    json_write_key(&w, "runs");
    json_open_array(&w);
    int run = -1;
    for (size_t i = 0; i < shell_result_count(sh); i++) {
        const shell_result *r = shell_result_at(sh, i);
        if (r->run_no != run) {
            if (run >= 0) {
                json_close_array(&w);
                json_close_object(&w);
            }
            json_open_object(&w);
            json_member_int(&w, "run", r->run_no);
            json_member_str(&w, "test", mount_test_name(r->test));
            json_member_str(&w, "unit", mount_test_unit(r->test));
            json_member_numf(&w, "bias_a", "%.10g", r->sp.bias_a);
            json_member_numf(&w, "osc_a", "%.10g", r->sp.osc_a);
            json_member_numf(&w, "amp_mm", "%.10g", r->sp.amp_mm);
            if (r->test == TEST_TRANSMISSIBILITY) /* extension */
                json_member_numf(&w, "force_n", "%.10g", r->sp.force_n);
            json_write_key(&w, "steps");
            json_open_array(&w);
            run = r->run_no;
        }
        double mag = cabs(r->meas);
        json_open_object(&w);
        json_member_int(&w, "step", r->step_no);
        json_write_key(&w, "n");
        json_write_uint(&w, r->nsamples);
        json_member_bool(&w, "ok", r->ok);
        const struct {
            const char *key;
            double v;
        } num[] = {
            {"freq_hz", r->sp.freq_hz},
            {"re", creal(r->meas)},
            {"im", cimag(r->meas)},
            {"se", r->se},
            {"mag", mag},
            {"phase_deg", deg(r->meas)},
            {"phase_se_deg", mag > 0 ? r->se / mag * 180 / M_PI : NAN},
            {"model_re", creal(r->model)},
            {"model_im", cimag(r->model)},
            {"model_mag", cabs(r->model)},
            {"model_phase_deg", deg(r->model)},
            {"resid", r->ok ? r->resid : NAN},
            {"thd", r->thd},
        };
        for (size_t k = 0; k < sizeof num / sizeof *num; k++)
            json_member_numf(&w, num[k].key, "%.10g", num[k].v);
        if (r->test == TEST_TRANSMISSIBILITY && r->ok) { /* extension: the law and the reduction */
            json_member_numf(&w, "law_re", "%.10g", creal(r->law));
            json_member_numf(&w, "law_im", "%.10g", cimag(r->law));
            json_member_numf(&w, "zeta_mag", "%.10g", cabs(r->zeta));
            json_member_numf(&w, "zeta_se", "%.10g", r->zeta_se);
            json_member_numf(&w, "zeta_model_mag", "%.10g", cabs(r->zeta_model));
        }
        json_close_object(&w);
    }
    if (run >= 0) {
        json_close_array(&w);
        json_close_object(&w);
    }
    json_close_array(&w);
    json_write_key(&w, "events");
    json_open_array(&w);
    for (size_t i = 0; i < shell_event_count(sh); i++) {
        const shell_event *ev = shell_event_at(sh, i);
        if (!ev)
            continue;
        json_open_object(&w);
        json_member_str(&w, "level", sweep_level_name(ev->level));
        json_member_int(&w, "line", ev->line);
        json_member_str(&w, "text", ev->text);
        json_close_object(&w);
    }
    json_close_array(&w);
    json_close_object(&w);
    return cli_print_json(&w);
}

/* --check: what the script will do, without opening anything. */
static void print_plan(const sweep_program *p, const sweep_settings *rest, const char *path)
{
    sweep_settings s = *rest;
    for (size_t i = 0; i < p->nops; i++) {
        const sweep_op *op = &p->ops[i];
        switch (op->kind) {
        case SWEEP_OP_SET:
            s = op->set;
            printf("%s:%d: set: test %s, bias %g A, osc %g A, amp %g mm, freq %g Hz, settle %g s, dwell %g s/%g "
                   "cycles",
                   path, op->line, mount_test_name(s.sp.test), s.sp.bias_a, s.sp.osc_a, s.sp.amp_mm, s.sp.freq_hz,
                   s.settle_s, s.dwell_s, s.dwell_cycles);
            if (s.sp.force_n > 0 || s.sp.test == TEST_TRANSMISSIBILITY) /* extension */
                printf(", force %g N", s.sp.force_n);
            printf("\n");
            break;
        case SWEEP_OP_SWEEP: {
            const sweep_plan *pl = &op->plan;
            double d = 0;
            for (int k = 0; k < pl->nfreq; k++)
                d += s.settle_s + sweep_window_s(&s, pl->freq_hz[k]);
            printf("%s:%d: sweep %s: %d runs x %d steps, %g..%g Hz, about %.1f s\n", path, op->line,
                   mount_test_name(pl->test), sweep_plan_runs(pl), pl->nfreq, pl->freq_hz[0],
                   pl->freq_hz[pl->nfreq - 1], d * sweep_plan_runs(pl));
            break;
        }
        case SWEEP_OP_WAIT:
            printf("%s:%d: wait %g s\n", path, op->line, op->seconds);
            break;
        case SWEEP_OP_STREAM:
            printf("%s:%d: stream %g s\n", path, op->line, op->seconds);
            break;
        case SWEEP_OP_NOTE:
            printf("%s:%d: note\n", path, op->line);
            break;
        case SWEEP_OP_TARE:
            printf("%s:%d: tare\n", path, op->line);
            break;
        case SWEEP_OP_SAFE:
            printf("%s:%d: safe\n", path, op->line);
            break;
        default:
            break;
        }
    }
    printf("%s: ok: %d steps, about %.0f s\n", path, sweep_program_steps(p), sweep_program_duration(p, rest));
}

static void progress(const shell *sh, size_t *shown_res, size_t *shown_ev, int quiet)
{
    for (; *shown_ev < shell_event_count(sh); (*shown_ev)++) {
        const shell_event *ev = shell_event_at(sh, *shown_ev);
        if (ev)
            fprintf(stderr, "mountlab run: [%s]%s%.0d %s\n", sweep_level_name(ev->level), ev->line ? " line " : "",
                    ev->line, ev->text);
    }
    for (; *shown_res < shell_result_count(sh); (*shown_res)++) {
        const shell_result *r = shell_result_at(sh, *shown_res);
        if (quiet)
            continue;
        sweep_progress pr;
        shell_get_progress(sh, &pr);
        fprintf(stderr,
                "mountlab run: run %d step %d (%d/%d) %s %.4g Hz: %.5g %s at %.2f deg, resid %.2f; %.0f s left\n",
                r->run_no, r->step_no, pr.steps_done, pr.steps_total, mount_test_name(r->test), r->sp.freq_hz,
                cabs(r->meas), mount_test_unit(r->test), deg(r->meas), r->resid, pr.remaining_s);
    }
}

int cli_run(cli_ctx *c, int argc, char **argv)
{
    const char *path = NULL, *append = NULL;
    int json = 0, quiet = 0, check_only = 0, force = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (strcmp(argv[i], "--append") == 0) {
            if (++i >= argc)
                return cli_usage("run", "--append needs a SESSION number (see `mountlab sessions`)");
            append = argv[i];
        } else if (strcmp(argv[i], "--force") == 0)
            force = 1;
        else if (strcmp(argv[i], "--check") == 0)
            check_only = 1;
        else if (strcmp(argv[i], "--quiet") == 0)
            quiet = 1;
        else if (strcmp(argv[i], "-") == 0 || argv[i][0] != '-') {
            if (path)
                return cli_usage("run", "one SCRIPT only ('%s' and '%s')", path, argv[i]);
            path = argv[i];
        } else
            return cli_usage("run",
                             "unknown option '%s' (run [--append SESSION [--force]] SCRIPT|- [--json] [--quiet] "
                             "[--check])",
                             argv[i]);
    }
    if (!path)
        return cli_usage("run", "needs a SCRIPT (a file, or - for stdin)");
    long long session = 0;
    if (append) {
        char *end = NULL;
        session = strtoll(append, &end, 10);
        if (!*append || *end || session < 1)
            return cli_usage(
                "run", "--append: SESSION must be a session number (see `mountlab sessions`), not '%s'", append);
    } else if (force)
        return cli_usage("run", "--force only goes with --append SESSION");
    ml_err e = {0};
    char *text = read_script(path, &e);
    if (!text)
        return cli_fail(&e);

    /* refuse a bad script before anything is opened, with the table's limits */
    sweep_interlock il = sweep_interlock_default();
    sweep_settings rest = sweep_settings_default(&il);
    sweep_program check;
    if (script_parse(text, path, &rest, &il, &check, NULL, &e) != ML_OK) {
        free(text);
        return refuse(&e);
    }
    int steps = sweep_program_steps(&check);
    double dur = sweep_program_duration(&check, &rest);
    if (check_only)
        print_plan(&check, &rest, path);
    sweep_program_free(&check);
    if (check_only) {
        free(text);
        return 0;
    }

    const char *db = cli_db_path(c, &e);
    if (!db) {
        free(text);
        return cli_fail(&e);
    }
    if (session && access(db, F_OK) != 0) { /* no store, no session: and none is created */
        free(text);
        ml_err_set(&e, ML_ENOTFOUND, "--append: no session %lld (there is no store %s)", session, db);
        return refuse(&e);
    }
    /* from here on an interrupt stops the program cleanly (the rig put at rest) */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    shell_opts o = shell_opts_default();
    o.port = c->port;
    o.db_path = db;
    o.defer_session = 1;
    char note[160];
    snprintf(note, sizeof note, "mountlab run %s", path);
    o.session_note = note;
    shell *sh = shell_new(&o, &e);
    if (!sh) {
        free(text);
        return cli_fail(&e);
    }
    /* again, now with the rig's own limits (it may be stricter); appended:
       the session and the rig checked too, still before anything moves */
    if ((session ? shell_run_appended(sh, session, text, path, force, &e)
                 : shell_load_script(sh, text, path, &e)) != ML_OK) {
        free(text);
        shell_free(sh);
        return refuse(&e);
    }
    free(text);
    if (!quiet)
        fprintf(stderr, "mountlab run: %s: %d steps, about %.0f s, on %s%s\n", path, steps, dur, c->port,
                session ? ", appended to the session" : "");

    size_t shown_res = 0, shown_ev = 0;
    int stopping = 0;
    for (;;) {
        unsigned f = shell_poll(sh, 50, NULL, 0, NULL);
        progress(sh, &shown_res, &shown_ev, quiet);
        if (f & SHELL_FINISHED)
            break;
        if (interrupted && !stopping) {
            stopping = 1;
            fprintf(stderr, "mountlab run: interrupted: stopping\n");
            shell_stop(sh);
        }
    }
    progress(sh, &shown_res, &shown_ev, quiet);
    ml_status st = shell_program_status(sh, &e);
    int code = ml_status_exit(st);
    if (st != ML_OK && code == 2)
        code = 1; /* a refusal by the rig at run time is a run-time failure */
    if (!json)
        print_tables(sh);
    else if (print_json(sh, code, &e) != 0 && code == 0)
        code = 1;
    fflush(stdout);
    shell_status ss;
    shell_get_status(sh, &ss);
    if (st != ML_OK)
        fprintf(stderr, "mountlab run: failed: %s\n", e.msg);
    else if (!quiet)
        fprintf(stderr, "mountlab run: done: session %lld in %s%s\n", (long long)ss.session_id, ss.db_path,
                ss.appended ? " (runs appended)" : "");
    shell_free(sh);
    return code;
}
