/*
 * script.c - the script language's parser and checker.
 *
 * A line goes: strip the comment, split into words (double quotes group),
 * find the command's descriptor, let its parse function build the op on top
 * of the settings simulated so far, then check the interlocks on what the
 * op would make the rig do.  Errors never stop the scan: every bad line is
 * reported, and a line that failed leaves the simulated settings as they
 * were, so one mistake does not cascade into false reports.
 */
#include "core/script.h"

#include <complex.h>
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/params.h"
#include "core/tf.h"

#define MAX_WORDS 24
#define LINE_MAX_LEN 1024

typedef struct line_ctx {
    const char *name;
    int line;
    const sweep_interlock *il;
    sweep_settings set; /* simulated settings before this line */
    int argc;
    char *argv[MAX_WORDS];
    const char *rest; /* the raw text after the first word (for note) */
    char *err;        /* where to write a message, ML_ERR_MSG */
} line_ctx;

typedef ml_status (*parse_fn)(line_ctx *c, sweep_op *op);

static ml_status fail(line_ctx *c, ml_status code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static ml_status fail(line_ctx *c, ml_status code, const char *fmt, ...)
{
    char what[ML_ERR_MSG];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    snprintf(c->err, ML_ERR_MSG, "%s:%d: %s", c->name, c->line, what);
    return code;
}

static ml_status number(line_ctx *c, const char *s, const char *what, double *out)
{
    if (params_parse_double(s, out) != 0)
        return fail(c, ML_EPARSE, "%s '%s' is not a number", what, s);
    return ML_OK;
}

static ml_status nonneg(line_ctx *c, const char *s, const char *what, double *out)
{
    ml_status st = number(c, s, what, out);
    if (st == ML_OK && *out < 0)
        return fail(c, ML_ERANGE, "%s %g is negative", what, *out);
    return st;
}

static ml_status nargs(line_ctx *c, int lo, int hi, const char *synopsis)
{
    if (c->argc < lo || c->argc > hi)
        return fail(c, ML_EPARSE, "expected '%s' (%d word%s given)", synopsis, c->argc, c->argc == 1 ? "" : "s");
    return ML_OK;
}

static ml_status test_word(line_ctx *c, const char *s, mount_test *t)
{
    int i = mount_test_parse(s, 1);
    if (i < 0)
        return fail(c, ML_EPARSE, "unknown test '%s' (stiffness, actuator, tuning, plunger or transmissibility)",
                    s);
    *t = (mount_test)i;
    return ML_OK;
}

/* ---- the interlock simulation ---------------------------------------- */

/* |H(j 2 pi f)| of the settings' controller, A/mm or A/N (0 without one). */
static double controller_gain(const sweep_settings *s, double freq_hz)
{
    tf h;
    if (!s->sp.controller[0] || freq_hz <= 0 || tf_parse(&h, s->sp.controller, NULL) != ML_OK)
        return 0;
    return cabs(tf_eval(&h, I * 2 * M_PI * freq_hz));
}

/* The oscillating part of the coil current with these set-points, A. */
static double dynamic_current(const sweep_settings *s, const sweep_setpoints *sp)
{
    double dyn = sp->osc_a;
    if ((sp->test == TEST_TUNING || sp->test == TEST_TRANSMISSIBILITY) && sp->freq_hz > 0) {
        double h = controller_gain(s, sp->freq_hz) * (sp->test == TEST_TUNING ? sp->amp_mm : sp->force_n);
        if (h > dyn)
            dyn = h;
    }
    return dyn;
}

static ml_status check_sp(line_ctx *c, const sweep_settings *s, const sweep_setpoints *sp, const char *where)
{
    ml_err e = {0};
    if (sweep_interlock_check_force(c->il, sp->bias_a, dynamic_current(s, sp), sp->amp_mm, sp->force_n,
                                    sp->freq_hz, &e) != ML_OK)
        return fail(c, ML_EINTERLOCK, "%s%s", where, e.msg);
    return ML_OK;
}

/* ---- set ------------------------------------------------------------- */

static ml_status set_value(line_ctx *c, sweep_op *op, double *field, const char *what, const char *synopsis)
{
    ml_status st = nargs(c, 3, 3, synopsis);
    double v;
    if (st == ML_OK)
        st = nonneg(c, c->argv[2], what, &v);
    if (st != ML_OK)
        return st;
    *field = v;
    op->kind = SWEEP_OP_SET;
    return ML_OK;
}

static ml_status p_set_bias(line_ctx *c, sweep_op *op)
{
    return set_value(c, op, &op->set.sp.bias_a, "bias", "set bias A");
}
static ml_status p_set_osc(line_ctx *c, sweep_op *op)
{
    return set_value(c, op, &op->set.sp.osc_a, "oscillation amplitude", "set osc A");
}
static ml_status p_set_amp(line_ctx *c, sweep_op *op)
{
    return set_value(c, op, &op->set.sp.amp_mm, "shaker amplitude", "set amp MM");
}
static ml_status p_set_force(line_ctx *c, sweep_op *op)
{
    return set_value(c, op, &op->set.sp.force_n, "engine-force amplitude", "set force N");
}
static ml_status p_set_freq(line_ctx *c, sweep_op *op)
{
    return set_value(c, op, &op->set.sp.freq_hz, "frequency", "set freq HZ");
}
static ml_status p_set_settle(line_ctx *c, sweep_op *op)
{
    return set_value(c, op, &op->set.settle_s, "settle time", "set settle S");
}

static ml_status p_set_test(line_ctx *c, sweep_op *op)
{
    ml_status st = nargs(c, 3, 3, "set test TEST");
    if (st == ML_OK)
        st = test_word(c, c->argv[2], &op->set.sp.test);
    op->kind = SWEEP_OP_SET;
    return st;
}

/* "6cycles", or "6" followed by "cycles". */
static ml_status p_set_dwell(line_ctx *c, sweep_op *op)
{
    const char *syn = "set dwell S [N cycles]";
    ml_status st = nargs(c, 3, 5, syn);
    if (st != ML_OK)
        return st;
    int have_s = 0, have_n = 0;
    for (int i = 2; i < c->argc; i++) {
        char buf[64];
        snprintf(buf, sizeof buf, "%s", c->argv[i]);
        size_t n = strlen(buf);
        int cycles = 0;
        if (n > 6 && strcmp(buf + n - 6, "cycles") == 0) {
            buf[n - 6] = 0;
            cycles = 1;
        } else if (i + 1 < c->argc && strcmp(c->argv[i + 1], "cycles") == 0) {
            cycles = 1;
            i++;
        }
        double v;
        if ((st = nonneg(c, buf, cycles ? "dwell cycles" : "dwell seconds", &v)) != ML_OK)
            return st;
        if (cycles ? have_n++ : have_s++)
            return fail(c, ML_EPARSE, "expected '%s': dwell %s given twice", syn, cycles ? "cycles" : "seconds");
        if (cycles)
            op->set.dwell_cycles = v;
        else
            op->set.dwell_s = v;
    }
    if (op->set.dwell_s <= 0 && op->set.dwell_cycles <= 0)
        return fail(c, ML_ERANGE, "a dwell of zero records nothing");
    op->kind = SWEEP_OP_SET;
    return ML_OK;
}

static ml_status p_set_controller(line_ctx *c, sweep_op *op)
{
    ml_status st = nargs(c, 3, 3, "set controller \"H(s)\"");
    if (st != ML_OK)
        return st;
    const char *text = c->argv[2];
    if (strlen(text) >= SWEEP_CTRL_LEN)
        return fail(c, ML_ERANGE, "controller text longer than %d characters", SWEEP_CTRL_LEN - 1);
    if (text[0]) {
        tf h;
        ml_err e = {0};
        if (tf_parse(&h, text, &e) != ML_OK)
            return fail(c, e.code == ML_OK ? ML_EPARSE : e.code, "controller: %s", e.msg);
        if (!tf_is_proper(&h))
            return fail(c, ML_EPARSE, "controller '%s' is improper (more zeros than poles): not realisable", text);
    }
    snprintf(op->set.sp.controller, sizeof op->set.sp.controller, "%s", text);
    op->kind = SWEEP_OP_SET;
    return ML_OK;
}

static ml_status p_set_limit(line_ctx *c, sweep_op *op)
{
    const char *syn = "set limit force|disp|current VALUE warn|hold|stop|zero";
    ml_status st = nargs(c, 5, 5, syn);
    if (st != ML_OK)
        return st;
    int ch = sweep_channel_parse(c->argv[2]);
    if (ch < 0)
        return fail(c, ML_EPARSE, "unknown limit channel '%s' (force, disp or current)", c->argv[2]);
    double v;
    if ((st = number(c, c->argv[3], "limit", &v)) != ML_OK)
        return st;
    int act = sweep_limit_action_parse(c->argv[4]);
    if (act < 0)
        return fail(c, ML_EPARSE, "unknown limit action '%s' (warn, hold, stop or zero)", c->argv[4]);
    ml_err e = {0};
    if (sweep_settings_add_limit(&op->set, (sweep_limit){(sweep_channel)ch, v, (sweep_limit_action)act}, &e) !=
        ML_OK)
        return fail(c, e.code, "%s", e.msg);
    op->kind = SWEEP_OP_SET;
    return ML_OK;
}

/* ---- sweep ----------------------------------------------------------- */

static ml_status list(line_ctx *c, const char *s, const char *what, double *v, int max, int *n)
{
    char buf[LINE_MAX_LEN];
    snprintf(buf, sizeof buf, "%s", s);
    *n = 0;
    char *save = NULL;
    for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        if (*n >= max)
            return fail(c, ML_ERANGE, "more than %d %s", max, what);
        ml_status st = nonneg(c, tok, what, &v[*n]);
        if (st != ML_OK)
            return st;
        (*n)++;
    }
    if (*n == 0)
        return fail(c, ML_EPARSE, "empty list of %s", what);
    return ML_OK;
}

static ml_status p_sweep(line_ctx *c, sweep_op *op)
{
    const char *syn = "sweep TEST FROM TO POINTS [log|lin] [biases L] [oscs L] [amps L] [forces L]";
    if (c->argc < 3)
        return nargs(c, 5, 12, syn);
    sweep_plan *pl = &op->plan;
    ml_status st = test_word(c, c->argv[1], &pl->test);
    if (st != ML_OK)
        return st;
    int i;
    if (strcmp(c->argv[2], "at") == 0) {
        if (c->argc < 4)
            return fail(c, ML_EPARSE, "expected 'sweep TEST at F1,F2,...'");
        if ((st = list(c, c->argv[3], "frequencies", pl->freq_hz, SWEEP_MAX_FREQ, &pl->nfreq)) != ML_OK)
            return st;
        i = 4;
    } else {
        if (c->argc < 5)
            return nargs(c, 5, 12, syn);
        double from, to, pts;
        if ((st = number(c, c->argv[2], "FROM", &from)) != ML_OK ||
            (st = number(c, c->argv[3], "TO", &to)) != ML_OK ||
            (st = number(c, c->argv[4], "POINTS", &pts)) != ML_OK)
            return st;
        if (pts != floor(pts) || pts < 1 || pts > SWEEP_MAX_FREQ)
            return fail(c, ML_ERANGE, "POINTS %g is not a whole number in 1..%d", pts, SWEEP_MAX_FREQ);
        int logs = 1;
        i = 5;
        if (i < c->argc && (strcmp(c->argv[i], "log") == 0 || strcmp(c->argv[i], "lin") == 0))
            logs = strcmp(c->argv[i++], "log") == 0;
        ml_err e = {0};
        if (sweep_freq_spacing(from, to, (int)pts, logs, pl->freq_hz, &e) != ML_OK)
            return fail(c, e.code, "%s", e.msg);
        pl->nfreq = (int)pts;
    }
    for (; i < c->argc; i += 2) {
        const char *kw = c->argv[i];
        if (strcmp(kw, "biases") != 0 && strcmp(kw, "oscs") != 0 && strcmp(kw, "amps") != 0 &&
            strcmp(kw, "forces") != 0)
            return fail(c, ML_EPARSE, "unexpected '%s' (biases, oscs, amps or forces%s)", kw,
                        i == 5 ? ", or log|lin after POINTS" : "");
        if (i + 1 >= c->argc)
            return fail(c, ML_EPARSE, "'%s' needs a comma-separated list", kw);
        if (strcmp(kw, "biases") == 0)
            st = list(c, c->argv[i + 1], "biases", pl->bias_a, SWEEP_MAX_AXIS, &pl->nbias);
        else if (strcmp(kw, "oscs") == 0)
            st = list(c, c->argv[i + 1], "oscillation amplitudes", pl->osc_a, SWEEP_MAX_AXIS, &pl->nosc);
        else if (strcmp(kw, "amps") == 0)
            st = list(c, c->argv[i + 1], "shaker amplitudes", pl->amp_mm, SWEEP_MAX_AXIS, &pl->namp);
        else
            st = list(c, c->argv[i + 1], "engine-force amplitudes", pl->force_n, SWEEP_MAX_AXIS, &pl->nforce);
        if (st != ML_OK)
            return st;
    }
    int tr = pl->test == TEST_TRANSMISSIBILITY;
    if (tr && (pl->namp || pl->nosc))
        return fail(c, ML_EPARSE, "a transmissibility sweep drives the engine force: 'forces L', not '%s'",
                    pl->namp ? "amps" : "oscs");
    if (!tr && pl->nforce)
        return fail(c, ML_EPARSE, "'forces' belongs to a transmissibility sweep, not %s",
                    mount_test_name(pl->test));
    op->kind = SWEEP_OP_SWEEP;
    return ML_OK;
}

/* Every combination and frequency of the sweep, as the engine will drive it. */
static ml_status check_sweep(line_ctx *c, const sweep_op *op)
{
    const sweep_plan *pl = &op->plan;
    const sweep_settings *s = &c->set;
    int exc_shaker = pl->test == TEST_STIFFNESS || pl->test == TEST_TUNING;
    int exc_force = pl->test == TEST_TRANSMISSIBILITY;
    if (pl->test == TEST_TUNING && !s->sp.controller[0])
        return fail(c, ML_EPARSE, "a tuning sweep needs a controller: 'set controller \"H(s)\"' first");
    int ninner = exc_force ? pl->nforce : pl->namp;
    for (int b = 0; b < (pl->nbias ? pl->nbias : 1); b++)
        for (int o = 0; o < (pl->nosc ? pl->nosc : 1); o++)
            for (int a = 0; a < (ninner ? ninner : 1); a++) {
                sweep_setpoints sp = s->sp;
                sp.test = pl->test;
                if (pl->nbias)
                    sp.bias_a = pl->bias_a[b];
                sp.osc_a = exc_shaker || exc_force ? 0 : pl->nosc ? pl->osc_a[o] : s->sp.osc_a;
                sp.amp_mm = exc_shaker ? (pl->namp ? pl->amp_mm[a] : s->sp.amp_mm) : 0;
                sp.force_n = exc_force ? (pl->nforce ? pl->force_n[a] : s->sp.force_n) : 0;
                if (exc_shaker && sp.amp_mm <= 0)
                    return fail(c, ML_ERANGE, "a %s sweep needs a shaker amplitude: 'set amp MM' or 'amps L'",
                                mount_test_name(pl->test));
                if (exc_force && sp.force_n <= 0)
                    return fail(
                        c, ML_ERANGE,
                        "a transmissibility sweep needs an engine-force amplitude: 'set force N' or 'forces L'");
                if (!exc_shaker && !exc_force && sp.osc_a <= 0)
                    return fail(c, ML_ERANGE,
                                "an %s sweep needs an oscillation amplitude: 'set osc A' or 'oscs L'",
                                mount_test_name(pl->test));
                for (int k = 0; k < pl->nfreq; k++) {
                    sp.freq_hz = pl->freq_hz[k];
                    /* 0 Hz means "no excitation" to the interlocks, but a
                     * sweep step must excite (found by fuzz_script) */
                    if (!(sp.freq_hz > 0))
                        return fail(c, ML_ERANGE, "a sweep step at %g Hz: every frequency must be above 0",
                                    sp.freq_hz);
                    char where[96];
                    if (exc_force)
                        snprintf(where, sizeof where, "at %g Hz, bias %g A, force %g N: ", sp.freq_hz, sp.bias_a,
                                 sp.force_n);
                    else
                        snprintf(where, sizeof where, "at %g Hz, bias %g A, osc %g A, amp %g mm: ", sp.freq_hz,
                                 sp.bias_a, sp.osc_a, sp.amp_mm);
                    ml_status st = check_sp(c, s, &sp, where);
                    if (st != ML_OK)
                        return st;
                }
            }
    return ML_OK;
}

/* ---- the rest -------------------------------------------------------- */

static ml_status seconds_op(line_ctx *c, sweep_op *op, sweep_op_kind kind, const char *syn)
{
    ml_status st = nargs(c, 2, 2, syn);
    if (st == ML_OK)
        st = nonneg(c, c->argv[1], "seconds", &op->seconds);
    if (st == ML_OK && kind == SWEEP_OP_STREAM && op->seconds <= 0)
        st = fail(c, ML_ERANGE, "stream needs a positive duration");
    op->kind = kind;
    return st;
}

static ml_status p_wait(line_ctx *c, sweep_op *op) { return seconds_op(c, op, SWEEP_OP_WAIT, "wait SECONDS"); }

/* Extension (issue 24): the rig's adaptive cancellation at the excitation
 * frequency, a set-point like the others. */
#define ADAPT_TAU_DEFAULT_S 0.2
static ml_status p_adapt(line_ctx *c, sweep_op *op)
{
    const char *syn = "adapt on [TAU [SKEW_DEG]] | adapt off";
    ml_status st = nargs(c, 2, 4, syn);
    if (st != ML_OK)
        return st;
    op->kind = SWEEP_OP_SET;
    sweep_setpoints *sp = &op->set.sp;
    if (strcmp(c->argv[1], "off") == 0) {
        if (c->argc != 2)
            return fail(c, ML_EPARSE, "expected '%s'", syn);
        sp->adapt_tau_s = sp->adapt_skew_deg = 0;
        return ML_OK;
    }
    if (strcmp(c->argv[1], "on") != 0)
        return fail(c, ML_EPARSE, "expected '%s', not 'adapt %s'", syn, c->argv[1]);
    double tau = ADAPT_TAU_DEFAULT_S, skew = 0;
    if (c->argc > 2 && (st = number(c, c->argv[2], "adaptation time constant", &tau)) != ML_OK)
        return st;
    if (!(tau >= 0.01 && tau <= 60))
        return fail(c, ML_ERANGE, "adaptation time constant %g s is outside 0.01..60 s", tau);
    if (c->argc > 3 && (st = number(c, c->argv[3], "secondary-path skew", &skew)) != ML_OK)
        return st;
    if (!(skew >= -180 && skew <= 180))
        return fail(c, ML_ERANGE, "secondary-path skew %g degrees is outside -180..180", skew);
    if (!(sp->freq_hz > 0))
        return fail(c, ML_EPARSE, "adaptive cancellation needs an excitation to cancel: 'set freq HZ' first");
    sp->adapt_tau_s = tau;
    sp->adapt_skew_deg = skew;
    return ML_OK;
}
static ml_status p_stream(line_ctx *c, sweep_op *op)
{
    return seconds_op(c, op, SWEEP_OP_STREAM, "stream SECONDS");
}

static ml_status p_note(line_ctx *c, sweep_op *op)
{
    const char *r = c->rest;
    while (*r == ' ' || *r == '\t')
        r++;
    size_t n = strlen(r);
    while (n && isspace((unsigned char)r[n - 1]))
        n--;
    if (n == 0)
        return fail(c, ML_EPARSE, "expected 'note TEXT'");
    if (n >= SWEEP_TEXT_LEN)
        n = SWEEP_TEXT_LEN - 1;
    memcpy(op->text, r, n);
    op->text[n] = 0;
    op->kind = SWEEP_OP_NOTE;
    return ML_OK;
}

static ml_status p_tare(line_ctx *c, sweep_op *op)
{
    op->kind = SWEEP_OP_TARE;
    return nargs(c, 1, 1, "tare");
}
static ml_status p_safe(line_ctx *c, sweep_op *op)
{
    op->kind = SWEEP_OP_SAFE;
    return nargs(c, 1, 1, "safe");
}
static ml_status p_console(line_ctx *c, sweep_op *op)
{
    (void)op;
    return fail(c, ML_EPARSE, "'%s' acts on a running program: a console command, not a script line", c->argv[0]);
}

/* ---- the table ------------------------------------------------------- */

typedef struct cmd_impl {
    parse_fn parse;
} cmd_impl;

/* clang-format off */
const script_cmd_desc script_commands[] = {
    {"set", "bias", "set bias A", "coil bias current, A", 0},
    {"set", "osc", "set osc A", "oscillation amplitude of the coil current, A (below the bias)", 0},
    {"set", "amp", "set amp MM", "shaker displacement amplitude, mm", 0},
    {"set", "freq", "set freq HZ", "continuous excitation at HZ (0 = off), no sweep", 0},
    {"set", "force", "set force N", "engine-force amplitude F_e of the transmissibility test, N", 0},
    {"set", "test", "set test TEST", "the test the rig runs: stiffness, actuator, tuning, plunger, transmissibility", 0},
    {"set", "settle", "set settle S", "seconds discarded after every set-point change (default 0.5)", 0},
    {"set", "dwell", "set dwell S [N cycles]", "record max(S, N/f) seconds per step (default 0.4 s, 6 cycles)", 0},
    {"set", "controller", "set controller \"H(s)\"",
     "current law i - i_bias = H(s) x_e, A/mm (tuning), or H(s) F_e, A/N (transmissibility); \"\" = none", 0},
    {"set", "limit", "set limit CH VALUE ACTION",
     "abort limit: CH force (N), disp (mm), current (A); ACTION warn, hold, stop, zero", 0},
    {"sweep", NULL, "sweep TEST FROM TO POINTS [log|lin] [biases L] [oscs L] [amps L] [forces L]",
     "stepped-sine sweep (log by default), one run per bias x osc x amp (or force)", 0},
    {"sweep", "at", "sweep TEST at F1,F2,... [biases L] [oscs L] [amps L] [forces L]", "sweep at listed frequencies, Hz",
     0},
    {"wait", NULL, "wait SECONDS", "hold the present set-points for SECONDS", 0},
    {"adapt", NULL, "adapt on [TAU [SKEW_DEG]] | adapt off",
     "adaptive cancellation of F_T at the excitation frequency (time constant TAU s, default 0.2)", 0},
    {"stream", NULL, "stream SECONDS", "record SECONDS of samples at the present set-points (one step)", 0},
    {"note", NULL, "note TEXT", "record a note in the session", 0},
    {"tare", NULL, "tare", "zero the force and displacement offsets", 0},
    {"safe", NULL, "safe", "drive off: bias, oscillation and shaker to zero", 0},
    {"stop", NULL, "stop", "stop the running program (excitation off)", 1},
    {"hold", NULL, "hold", "hold the running program (excitation off)", 1},
    {"resume", NULL, "resume", "resume a held program (the step restarts)", 1},
};
/* clang-format on */
const size_t script_ncommands = sizeof script_commands / sizeof script_commands[0];

/* Parallel to script_commands (kept beside it so the two cannot drift). */
static const cmd_impl impls[sizeof script_commands / sizeof script_commands[0]] = {
    {p_set_bias},  {p_set_osc},        {p_set_amp},   {p_set_freq}, {p_set_force}, {p_set_test}, {p_set_settle},
    {p_set_dwell}, {p_set_controller}, {p_set_limit}, {p_sweep},    {p_sweep},     {p_wait},     {p_adapt},
    {p_stream},    {p_note},           {p_tare},      {p_safe},     {p_console},   {p_console},  {p_console},
};

static int find_cmd(const line_ctx *c)
{
    int first = -1;
    for (size_t i = 0; i < script_ncommands; i++) {
        const script_cmd_desc *d = &script_commands[i];
        if (strcmp(d->word, c->argv[0]) != 0)
            continue;
        if (first < 0)
            first = (int)i;
        if (strcmp(d->word, "set") != 0)
            return first; /* sweep's two forms share one parser */
        if (c->argc > 1 && strcmp(d->sub, c->argv[1]) == 0)
            return (int)i;
    }
    return strcmp(c->argv[0], "set") == 0 ? -2 : -1;
}

/* Split line (modified in place) into words; quotes group, '#' ends. */
static ml_status split(line_ctx *c, char *line)
{
    c->argc = 0;
    char *p = line;
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\r')
            p++;
        if (!*p || *p == '#')
            break;
        if (c->argc == MAX_WORDS)
            return fail(c, ML_EPARSE, "more than %d words", MAX_WORDS);
        if (*p == '"') {
            char *q = strchr(p + 1, '"');
            if (!q)
                return fail(c, ML_EPARSE, "unterminated quote");
            c->argv[c->argc++] = p + 1;
            *q = 0;
            p = q + 1;
            if (*p && *p != ' ' && *p != '\t' && *p != '#' && *p != '\r')
                return fail(c, ML_EPARSE, "text right after a closing quote");
            if (*p == '#')
                break;
            if (*p)
                p++;
            continue;
        }
        c->argv[c->argc++] = p;
        while (*p && *p != ' ' && *p != '\t' && *p != '\r' && *p != '#')
            p++;
        if (*p == '#') {
            *p = 0;
            break;
        }
        if (*p)
            *p++ = 0;
    }
    return ML_OK;
}

/* Parse and check one line.  Returns ML_OK with *op filled (op->kind ==
 * SWEEP_OP_KIND_COUNT for a blank line), or the refusal in c->err. */
static ml_status parse_one(line_ctx *c, const char *raw, size_t len, sweep_op *op)
{
    char line[LINE_MAX_LEN], comment_free[LINE_MAX_LEN];
    memset(op, 0, sizeof *op);
    op->kind = SWEEP_OP_KIND_COUNT;
    op->line = c->line;
    if (len >= sizeof line)
        return fail(c, ML_EPARSE, "line longer than %d characters", LINE_MAX_LEN - 1);
    memcpy(line, raw, len);
    line[len] = 0;
    memcpy(comment_free, line, len + 1);
    ml_status st = split(c, line);
    if (st != ML_OK || c->argc == 0)
        return st;
    /* note keeps its text verbatim up to the comment */
    char *hash = strchr(comment_free, '#');
    if (hash)
        *hash = 0;
    char *first = strstr(comment_free, c->argv[0]);
    c->rest = first ? first + strlen(c->argv[0]) : "";
    int k = find_cmd(c);
    if (k == -2)
        return fail(
            c, ML_EPARSE,
            "unknown setting 'set %s' (bias, osc, amp, freq, force, test, settle, dwell, controller, limit)",
            c->argc > 1 ? c->argv[1] : "");
    if (k < 0)
        return fail(c, ML_EPARSE, "unknown command '%s'", c->argv[0]);
    op->set = c->set;
    st = impls[k].parse(c, op);
    if (st != ML_OK)
        return st;
    if (op->kind == SWEEP_OP_SET) {
        st = check_sp(c, &op->set, &op->set.sp, "");
        if (st == ML_OK && op->set.sp.test == TEST_TUNING && op->set.sp.freq_hz > 0 && !op->set.sp.controller[0])
            st = fail(c, ML_EPARSE, "tuning excitation needs a controller: 'set controller \"H(s)\"' first");
    } else if (op->kind == SWEEP_OP_SWEEP) {
        st = check_sweep(c, op);
    } else if (op->kind == SWEEP_OP_STREAM && c->set.sp.test == TEST_TUNING && !c->set.sp.controller[0] &&
               c->set.sp.freq_hz > 0) {
        st = fail(c, ML_EPARSE, "tuning excitation needs a controller");
    }
    return st;
}

static void apply(line_ctx *c, const sweep_op *op)
{
    if (op->kind == SWEEP_OP_SET)
        c->set = op->set;
    else if (op->kind == SWEEP_OP_SAFE)
        c->set.sp.bias_a = c->set.sp.osc_a = c->set.sp.amp_mm = c->set.sp.force_n = c->set.sp.freq_hz = 0,
        c->set.sp.adapt_tau_s = 0;
}

void script_diags_free(script_diags *d)
{
    if (!d)
        return;
    free(d->d);
    d->d = NULL;
    d->n = d->cap = 0;
}

static void add_diag(script_diags *d, int line, ml_status code, const char *msg)
{
    if (!d)
        return;
    if (d->n == d->cap) {
        size_t cap = d->cap ? 2 * d->cap : 8;
        script_diag *nd = realloc(d->d, cap * sizeof *nd);
        if (!nd)
            return; /* the ml_err still carries the first messages */
        d->d = nd;
        d->cap = cap;
    }
    script_diag *x = &d->d[d->n++];
    x->line = line;
    x->code = code;
    snprintf(x->msg, sizeof x->msg, "%s", msg);
}

/* Append msg as a line of e->msg while it fits. */
static void add_msg(ml_err *e, size_t *used, const char *msg, int *dropped)
{
    if (!e)
        return;
    size_t n = strlen(msg);
    if (*used + n + 2 + 24 > sizeof e->msg) {
        (*dropped)++;
        return;
    }
    if (*used)
        e->msg[(*used)++] = '\n';
    memcpy(e->msg + *used, msg, n + 1);
    *used += n;
}

static ml_status parse_text(const char *text, const char *name, const sweep_settings *start,
                            const sweep_interlock *il, sweep_program *out, script_diags *diags, ml_err *e,
                            int one_line)
{
    line_ctx c;
    memset(&c, 0, sizeof c);
    char err[ML_ERR_MSG];
    c.name = name;
    c.il = il;
    c.set = *start;
    c.err = err;
    memset(out, 0, sizeof *out);
    snprintf(out->name, sizeof out->name, "%s", name);
    ml_status first = ML_OK;
    size_t used = 0;
    int dropped = 0, nbad = 0, nops = 0;
    if (e)
        e->msg[0] = 0;
    const char *p = text;
    for (c.line = 1; *p || c.line == 1; c.line++) {
        const char *nl = strchr(p, '\n');
        size_t len = nl ? (size_t)(nl - p) : strlen(p);
        sweep_op op;
        ml_status st = parse_one(&c, p, len, &op);
        if (st == ML_OK && op.kind != SWEEP_OP_KIND_COUNT) {
            apply(&c, &op);
            nops++;
            if (first == ML_OK && sweep_program_add(out, &op, e) != ML_OK) {
                sweep_program_free(out);
                return ML_ENOMEM;
            }
        } else if (st != ML_OK) {
            if (first == ML_OK)
                first = st;
            nbad++;
            add_diag(diags, c.line, st, err);
            add_msg(e, &used, err, &dropped);
        }
        if (!nl || one_line)
            break;
        p = nl + 1;
    }
    if (first == ML_OK && nops == 0) {
        first = ML_EPARSE;
        snprintf(err, sizeof err, "%s:%d: nothing to do (no commands)", name, c.line);
        add_diag(diags, c.line, first, err);
        add_msg(e, &used, err, &dropped);
    }
    if (first != ML_OK) {
        sweep_program_free(out);
        if (e) {
            e->code = first;
            if (dropped)
                snprintf(e->msg + used, sizeof e->msg - used, "\n(and %d more)", dropped);
        }
        return first;
    }
    out->rest_at_end = !one_line;
    (void)nbad;
    return ML_OK;
}

ml_status script_parse(const char *text, const char *name, const sweep_settings *start, const sweep_interlock *il,
                       sweep_program *out, script_diags *diags, ml_err *e)
{
    return parse_text(text, name, start, il, out, diags, e, 0);
}

ml_status script_parse_line(const char *line, const sweep_settings *start, const sweep_interlock *il,
                            sweep_program *out, ml_err *e)
{
    return parse_text(line, "console", start, il, out, NULL, e, 1);
}

sweep_settings script_final_settings(const sweep_program *p, const sweep_settings *start)
{
    sweep_settings s = *start;
    for (size_t i = 0; i < p->nops; i++) {
        if (p->ops[i].kind == SWEEP_OP_SET)
            s = p->ops[i].set;
        else if (p->ops[i].kind == SWEEP_OP_SAFE)
            s.sp.bias_a = s.sp.osc_a = s.sp.amp_mm = s.sp.force_n = s.sp.freq_hz = 0;
    }
    return s;
}

int script_help(char *buf, size_t len)
{
    size_t used = 0;
    char one[512];
    for (size_t i = 0; i < script_ncommands; i++) {
        const script_cmd_desc *d = &script_commands[i];
        int n =
            snprintf(one, sizeof one, "%-58s %s%s\n", d->synopsis, d->help, d->console_only ? " [console]" : "");
        if (n < 0)
            return n;
        if (buf && used + (size_t)n < len)
            memcpy(buf + used, one, (size_t)n + 1);
        else if (buf && len > 0 && used < len)
            buf[used] = 0;
        used += (size_t)n;
    }
    if (buf && len > 0 && used < len)
        buf[used] = 0;
    return (int)used;
}
