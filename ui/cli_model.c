/*
 * cli_model.c - `mountlab model TEST --freq F1,F2,...`: the model's prediction.
 *
 *     mountlab model stiffness --freq 10,23,47 --json
 *     mountlab model tuning --freq-range 35:60:26 --controller "(s+90)^2/(s*(s+240))"
 *     mountlab model actuator --freq 40 --amp 0.4 --effect core_saturation:i_sat=0.5 --csv
 *
 * TEST is stiffness, actuator, tuning, plunger, passive or transmissibility
 * (mount.h, physics.md).  Options (cli.md; the last three are extensions):
 *   --freq F1,F2,...        frequencies, Hz
 *   --freq-range F1:F2:N[:log|lin]   N frequencies from F1 to F2 (log default)
 *   --bias A                coil bias, A (default 1)
 *   --amp X                 drive amplitude for amplitude-dependent effects:
 *                           mm (stiffness, tuning), A (actuator, plunger), N (transmissibility)
 *   --controller "H(s)"     tuning: I_s/X_e in A/mm; transmissibility: I_s/F_e in A/N
 *   --design ZETA:F1:F2[:ORDER]  design the controller instead (design.h): tuning,
 *                           stiffness ZETA times the passive over F1-F2 Hz (eq. 4.28);
 *                           transmissibility scaled by ZETA (eq. 4.32); ORDER 2-6
 *                           (default: the lowest that achieves ZETA within 2%);
 *                           the designed H(s) and its checks go to stderr
 *   --fs HZ[:WARP]          predict with the discrete controller the rig runs:
 *                           Tustin at HZ (pre-warped at WARP Hz), zero-order hold,
 *                           the force sampled at the controller's ticks
 *   --effect NAME[:P=V,...] switch an effect on (repeatable; effects.md); those
 *                           without a closed form (bottom_out, turbulent_track) are
 *                           predicted by core/predict.h at the drive amplitude --amp
 *   --params FILE           "name = value" lines over the nominal parameters
 *   --json | --csv          machine-readable output (default: a table)
 * Every refusal exits 2 with a message naming the option and the value.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_errno.h>

#include "core/design.h"
#include "core/effects.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/predict.h"
#include "core/tf.h"
#include "ui/cli.h"

#define CMD "model"
#define MAX_FREQS 100000

typedef enum { OUT_TABLE, OUT_JSON, OUT_CSV } out_fmt;

typedef struct model_opts {
    mount_test test;
    double *freq;
    size_t nfreq;
    double bias, amp;
    const char *controller;
    const char *design;
    char design_text[1024];
    int nonlinear; /* an effect without a closed form is on: predict.h */
    double fs, warp;
    effect_set eff;
    mount_params p;
    out_fmt fmt;
} model_opts;

static int add_freq(model_opts *o, double f, const char *opt, const char *item)
{
    if (!(f > 0))
        return cli_usage(CMD, "%s: frequency '%s' is not positive", opt, item), -1;
    if (o->nfreq >= MAX_FREQS)
        return cli_usage(CMD, "%s: more than %d frequencies", opt, MAX_FREQS), -1;
    double *n = realloc(o->freq, sizeof(double) * (o->nfreq + 1));
    if (!n)
        return cli_usage(CMD, "out of memory"), -1;
    o->freq = n;
    o->freq[o->nfreq++] = f;
    return 0;
}

static int parse_freq_list(model_opts *o, const char *arg)
{
    char buf[4096];
    if (strlen(arg) >= sizeof buf)
        return cli_usage(CMD, "--freq: list too long"), -1;
    strcpy(buf, arg);
    int item = 0;
    char *s = buf;
    for (;;) {
        char *comma = strchr(s, ',');
        if (comma)
            *comma = 0;
        item++;
        double f;
        if (params_parse_double(s, &f) != 0)
            return cli_usage(CMD, "--freq: item %d '%s' is not a finite number", item, s), -1;
        if (add_freq(o, f, "--freq", s) != 0)
            return -1;
        if (!comma)
            return 0;
        s = comma + 1;
    }
}

static int parse_freq_range(model_opts *o, const char *arg)
{
    char buf[256];
    if (strlen(arg) >= sizeof buf)
        return cli_usage(CMD, "--freq-range: '%.40s...' too long", arg), -1;
    strcpy(buf, arg);
    char *part[5] = {0};
    int np = 0;
    for (char *s = buf; np < 5;) {
        part[np++] = s;
        char *c = strchr(s, ':');
        if (!c)
            break;
        *c = 0;
        s = c + 1;
    }
    if (np < 3 || np > 4)
        return cli_usage(CMD, "--freq-range: '%s' is not F1:F2:N[:log|lin]", arg), -1;
    double f1, f2, nd;
    if (params_parse_double(part[0], &f1) != 0 || !(f1 > 0))
        return cli_usage(CMD, "--freq-range: F1 '%s' is not a positive number", part[0]), -1;
    if (params_parse_double(part[1], &f2) != 0 || !(f2 >= f1))
        return cli_usage(CMD, "--freq-range: F2 '%s' is not a number >= F1", part[1]), -1;
    if (params_parse_double(part[2], &nd) != 0 || nd != floor(nd) || nd < 1 || nd > MAX_FREQS)
        return cli_usage(CMD, "--freq-range: N '%s' is not a whole number from 1 to %d", part[2], MAX_FREQS), -1;
    int lg = 1;
    if (np == 4) {
        if (strcmp(part[3], "lin") == 0)
            lg = 0;
        else if (strcmp(part[3], "log") != 0)
            return cli_usage(CMD, "--freq-range: spacing '%s' is not log or lin", part[3]), -1;
    }
    int n = (int)nd;
    for (int k = 0; k < n; k++) {
        double t = n == 1 ? 0.0 : (double)k / (n - 1);
        double f = lg ? f1 * pow(f2 / f1, t) : f1 + (f2 - f1) * t;
        if (add_freq(o, f, "--freq-range", part[0]) != 0)
            return -1;
    }
    return 0;
}

static int read_params(model_opts *o, const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return cli_usage(CMD, "--params: cannot read %s: %s", path, strerror(errno)), -1;
    size_t cap = 4096, len = 0;
    char *text = malloc(cap);
    int c;
    while (text && (c = fgetc(f)) != EOF) {
        if (len + 1 >= cap) {
            char *n = cap < (1u << 20) ? realloc(text, cap *= 2) : NULL;
            if (!n) {
                free(text);
                text = NULL;
                break;
            }
            text = n;
        }
        text[len++] = (char)c;
    }
    int bad = ferror(f);
    fclose(f);
    if (!text || bad) {
        free(text);
        return cli_usage(CMD, "--params: cannot read %s (too large or I/O error)", path), -1;
    }
    text[len] = 0;
    ml_err e = {0};
    ml_status st = params_parse(&o->p, text, path, &e);
    free(text);
    if (st != ML_OK)
        return cli_usage(CMD, "--params: %s", e.msg), -1;
    return 0;
}

static const char *opt_value(int argc, char **argv, int *i, const char *name)
{
    size_t n = strlen(name);
    if (strncmp(argv[*i], name, n) == 0 && argv[*i][n] == '=')
        return argv[*i] + n + 1;
    if (*i + 1 >= argc) {
        cli_usage(CMD, "%s needs a value", name);
        return NULL;
    }
    return argv[++*i];
}

static int is_opt(const char *arg, const char *name)
{
    size_t n = strlen(name);
    return strncmp(arg, name, n) == 0 && (arg[n] == 0 || arg[n] == '=');
}

static int parse_args(model_opts *o, int argc, char **argv)
{
    const char *test = NULL;
    int json = 0, csv = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        if (is_opt(a, "--freq")) {
            if (!(v = opt_value(argc, argv, &i, "--freq")) || parse_freq_list(o, v) != 0)
                return -1;
        } else if (is_opt(a, "--freq-range")) {
            if (!(v = opt_value(argc, argv, &i, "--freq-range")) || parse_freq_range(o, v) != 0)
                return -1;
        } else if (is_opt(a, "--bias")) {
            if (!(v = opt_value(argc, argv, &i, "--bias")) || cli_number(CMD, "--bias", v, &o->bias) != 0)
                return -1;
            if (o->bias < 0)
                return cli_usage(CMD, "--bias: %g A is negative", o->bias), -1;
        } else if (is_opt(a, "--amp")) {
            if (!(v = opt_value(argc, argv, &i, "--amp")) || cli_number(CMD, "--amp", v, &o->amp) != 0)
                return -1;
            if (o->amp < 0)
                return cli_usage(CMD, "--amp: %g is negative", o->amp), -1;
        } else if (is_opt(a, "--controller")) {
            if (!(o->controller = opt_value(argc, argv, &i, "--controller")))
                return -1;
        } else if (is_opt(a, "--design")) {
            if (!(o->design = opt_value(argc, argv, &i, "--design")))
                return -1;
        } else if (is_opt(a, "--fs")) {
            if (!(v = opt_value(argc, argv, &i, "--fs")))
                return -1;
            char buf[128];
            snprintf(buf, sizeof buf, "%s", v);
            char *colon = strchr(buf, ':');
            if (colon)
                *colon = 0;
            if (params_parse_double(buf, &o->fs) != 0 || !(o->fs > 0))
                return cli_usage(CMD, "--fs: sample rate '%s' is not a positive number", buf), -1;
            if (colon && (params_parse_double(colon + 1, &o->warp) != 0 || o->warp < 0))
                return cli_usage(CMD, "--fs: pre-warp frequency '%s' is not a number >= 0", colon + 1), -1;
        } else if (is_opt(a, "--effect")) {
            if (!(v = opt_value(argc, argv, &i, "--effect")))
                return -1;
            ml_err e = {0};
            if (effects_parse(&o->eff, v, &e) != ML_OK)
                return cli_usage(CMD, "--effect %s: %s", v, e.msg), -1;
        } else if (is_opt(a, "--params")) {
            if (!(v = opt_value(argc, argv, &i, "--params")) || read_params(o, v) != 0)
                return -1;
        } else if (strcmp(a, "--json") == 0) {
            json = 1;
        } else if (strcmp(a, "--csv") == 0) {
            csv = 1;
        } else if (a[0] == '-' && a[1] != 0 && !(a[1] >= '0' && a[1] <= '9')) {
            return cli_usage(CMD, "unknown option '%s'", a), -1;
        } else if (!test) {
            test = a;
        } else {
            return cli_usage(CMD, "unexpected argument '%s' (the test is already '%s')", a, test), -1;
        }
    }
    if (!test)
        return cli_usage(CMD, "no TEST given (stiffness, actuator, tuning, plunger, passive, transmissibility)"),
               -1;
    int t = mount_test_parse(test, 0);
    if (t < 0)
        return cli_usage(CMD,
                         "unknown test '%s' (known: stiffness, actuator, tuning, plunger, passive, "
                         "transmissibility)",
                         test),
               -1;
    o->test = (mount_test)t;
    if (json && csv)
        return cli_usage(CMD, "--json and --csv exclude each other"), -1;
    o->fmt = json ? OUT_JSON : csv ? OUT_CSV : OUT_TABLE;
    if (o->nfreq == 0)
        return cli_usage(CMD, "no frequencies: give --freq F1,F2,... or --freq-range F1:F2:N"), -1;
    return 0;
}

/* --design: run the designer, report on stderr, and use its H(s) as the
 * controller from here on. */
static int run_design(model_opts *o)
{
    if (o->controller)
        return cli_usage(CMD, "--design and --controller exclude each other"), -1;
    if (o->test != TEST_TUNING && o->test != TEST_TRANSMISSIBILITY)
        return cli_usage(CMD, "--design applies to the tuning and transmissibility tests, not %s",
                         mount_test_name(o->test)),
               -1;
    char buf[256];
    snprintf(buf, sizeof buf, "%s", o->design);
    char *part[4] = {0};
    int np = 0;
    for (char *s = buf; s && np < 4;) {
        part[np++] = s;
        char *c = strchr(s, ':');
        if (c)
            *c++ = 0;
        s = c;
    }
    design_spec sp = {0};
    double ord = 0;
    if (np < 3 || params_parse_double(part[0], &sp.zeta) != 0 || params_parse_double(part[1], &sp.f1) != 0 ||
        params_parse_double(part[2], &sp.f2) != 0 || (np == 4 && params_parse_double(part[3], &ord) != 0))
        return cli_usage(CMD, "--design: '%s' is not ZETA:F1:F2[:ORDER] with finite numbers", o->design), -1;
    if (np == 4 && (ord != floor(ord) || ord < 1 || ord > SIM_CTRL_MAX))
        return cli_usage(CMD, "--design: order '%s' is not a whole number from 1 to %d", part[3], SIM_CTRL_MAX),
               -1;
    sp.nn = sp.nd = (int)ord;
    sp.bias_a = o->bias;
    sp.amp = o->amp;
    design_result r;
    ml_err e = {0};
    ml_status st = o->test == TEST_TUNING ? design_stiffness(&o->p, &sp, &r, &e)
                                          : design_transmissibility(&o->p, &sp, &r, &e);
    if (st != ML_OK)
        return cli_usage(CMD, "--design %s: %s", o->design, e.msg), ml_status_exit(st) == 2 ? -1 : -2;
    tf_format(&r.h, o->design_text, sizeof o->design_text);
    o->controller = o->design_text;
    fprintf(stderr, "mountlab model: designed H(s) = %s\n", o->design_text);
    fprintf(stderr,
            "mountlab model: order %d/%d, fit within %.2g%%, achieves %s %g within %.2g%% over %g-%g Hz, "
            "%s; peak oscillation %.3g A at %.4g Hz\n",
            r.h.nn, r.h.nd, 100 * r.fit_err, o->test == TEST_TUNING ? "zeta_k" : "zeta_Tr", sp.zeta,
            100 * r.achieved_err, sp.f1, sp.f2, r.stable ? "stable" : "NOT STABLE", r.peak_osc_a, r.peak_freq_hz);
    if (!r.current_ok)
        fprintf(stderr, "mountlab model: warning: %s (the rig's interlocks would refuse it)\n", r.why);
    return 0;
}

/* Refuse what the closed forms cannot answer, before computing anything. */
static int check_model(model_opts *o, tf *h, sim_ctrl_sos *sos)
{
    int wants_h = o->test == TEST_TUNING || o->test == TEST_TRANSMISSIBILITY;
    if (o->design) {
        int rc = run_design(o);
        if (rc != 0)
            return rc;
    }
    if (o->controller && !wants_h)
        return cli_usage(CMD, "--controller applies to the tuning and transmissibility tests, not %s",
                         mount_test_name(o->test)),
               -1;
    if (o->test == TEST_TUNING && !o->controller)
        return cli_usage(CMD, "the tuning test needs --controller \"H(s)\" (I_s/X_e in A/mm) or --design"), -1;
    if (o->fs > 0 && !o->controller)
        return cli_usage(CMD, "--fs discretises the controller: give --controller too"), -1;
    if (o->controller) {
        ml_err e = {0};
        if (tf_parse(h, o->controller, &e) != ML_OK)
            return cli_usage(CMD, "--controller \"%s\": %s", o->controller, e.msg), -1;
        if (!tf_is_proper(h))
            return cli_usage(CMD,
                             "--controller \"%s\": H(s) is improper (numerator degree %d above denominator "
                             "degree %d); no controller can run it",
                             o->controller, h->nn, h->nd),
                   -1;
        if (o->fs > 0 && tf_tustin(h, o->fs, o->warp, sos, &e) != ML_OK)
            return cli_usage(CMD, "--fs %g: %s", o->fs, e.msg), -1;
    }
    for (int i = 0; i < EFF_COUNT; i++) {
        if (!effects_is_on(&o->eff, (effect_id)i) || effects_table[i].closed_form)
            continue;
        /* no closed form: predict.h's harmonic balance or time integration */
        if (o->test != TEST_STIFFNESS && o->test != TEST_ACTUATOR && o->test != TEST_TUNING)
            return cli_usage(CMD,
                             "--effect %s has no closed form, and its prediction covers the stiffness, "
                             "actuator and tuning tests only, not %s",
                             effects_table[i].name, mount_test_name(o->test)),
                   -1;
        if (!(o->amp > 0))
            return cli_usage(CMD, "--effect %s depends on the drive amplitude: give --amp > 0 (%s)",
                             effects_table[i].name, o->test == TEST_ACTUATOR ? "A" : "mm"),
                   -1;
        o->nonlinear = 1;
    }
    if (effects_is_on(&o->eff, EFF_MAGNETIC_STIFFNESS)) {
        double kmag = o->eff.v[EFF_MAGNETIC_STIFFNESS][0];
        /* effects.md's range; the bare plunger lacks the fluid's A_s^2/(C1+C2) */
        double fluid = o->test == TEST_PLUNGER ? 0.0 : o->p.A_s * o->p.A_s / (o->p.C1 + o->p.C2);
        double net = o->p.k_s - kmag * o->bias * o->bias + fluid;
        if (!(net > 0) && o->test != TEST_PASSIVE)
            return cli_usage(CMD,
                             "--effect magnetic_stiffness: k_mag=%g at %g A bias leaves the plunger unstable "
                             "(net stiffness %.3g N/mm); no linear prediction exists",
                             kmag, o->bias, net),
                   -1;
    }
    ml_err e = {0};
    if (params_check(&o->p, &e) != ML_OK)
        return cli_usage(CMD, "parameters: %s", e.msg), -1;
    return 0;
}

/* Returns the exit status (1 only if the JSON cannot be made). */
static int print_results(const model_opts *o, const double complex *r)
{
    if (o->fmt == OUT_JSON) {
        json_w w;
        json_init(&w, JSON_SPACED);
        json_open_array(&w);
        json_set_separator(&w, ",\n "); /* one point a line */
        for (size_t k = 0; k < o->nfreq; k++) {
            json_open_object(&w);
            json_member_numf(&w, "freq_hz", "%.15g", o->freq[k]);
            json_member_numf(&w, "re", "%.15g", creal(r[k]));
            json_member_numf(&w, "im", "%.15g", cimag(r[k]));
            json_member_numf(&w, "mag", "%.15g", cabs(r[k]));
            json_member_numf(&w, "phase_deg", "%.15g", carg(r[k]) * 180 / M_PI);
            json_close_object(&w);
        }
        json_close_array(&w);
        return cli_print_json(&w);
    } else if (o->fmt == OUT_CSV) {
        printf("freq_hz,re,im,mag,phase_deg\n");
        for (size_t k = 0; k < o->nfreq; k++)
            printf("%.15g,%.15g,%.15g,%.15g,%.15g\n", o->freq[k], creal(r[k]), cimag(r[k]), cabs(r[k]),
                   carg(r[k]) * 180 / M_PI);
    } else {
        printf("# %s, %s, bias %g A%s%s\n", mount_test_name(o->test), mount_test_unit(o->test), o->bias,
               o->controller ? ", H(s) = " : "", o->controller ? o->controller : "");
        printf("%12s %14s %14s %14s %10s\n", "freq_hz", "re", "im", "mag", "phase_deg");
        for (size_t k = 0; k < o->nfreq; k++)
            printf("%12.6g %14.6g %14.6g %14.6g %10.3f\n", o->freq[k], creal(r[k]), cimag(r[k]), cabs(r[k]),
                   carg(r[k]) * 180 / M_PI);
    }
    return 0;
}

/* With --fs the force is sampled at the controller's ticks: the coil's direct
 * force (the high-frequency limit of the actuator path, G_s nominally, 0
 * with eddy_lag) is read as samples of the held staircase, H_d e^{-jwT},
 * rather than as its fundamental H_d ZOH (tf.h, tf_sos_sampled).  The
 * difference passes through the fixture and the force channel's delay like
 * any force on the chassis. */
static double complex sampled_feedthrough(const model_opts *o, const sim_ctrl_sos *sos, double complex s,
                                          double freq_hz, const mount_drive *d)
{
    effect_set bare = o->eff;
    bare.on &= ~((1u << EFF_SENSOR_DELAY) | (1u << EFF_FIXTURE_COMPLIANCE));
    mount_drive da = *d;
    da.amp = cabs(d->h) * o->amp; /* the coil's current amplitude, for core_saturation */
    double complex gff = mount_response(&o->p, &bare, TEST_ACTUATOR, I * 1e9, &da);
    double complex path =
        mount_response(&o->p, &o->eff, TEST_STIFFNESS, s, d) / mount_response(&o->p, &bare, TEST_STIFFNESS, s, d);
    return gff * (tf_sos_sampled(sos, o->fs, freq_hz) - tf_sos_response(sos, o->fs, freq_hz)) * path;
}

int cli_model(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    gsl_set_error_handler_off(); /* GSL reports through return codes here, never aborts */
    model_opts o;
    memset(&o, 0, sizeof o);
    o.bias = 1.0;
    o.eff = effects_none();
    o.p = params_nominal();
    int rc = parse_args(&o, argc, argv);
    tf h;
    sim_ctrl_sos sos;
    memset(&sos, 0, sizeof sos);
    if (rc == 0)
        rc = check_model(&o, &h, &sos);
    if (rc != 0) {
        free(o.freq);
        return rc > 0 ? 0 : rc == -2 ? 1 : 2;
    }
    double complex *r = malloc(sizeof(double complex) * o.nfreq);
    if (!r) {
        free(o.freq);
        fprintf(stderr, "mountlab: out of memory\n");
        return 1;
    }
    for (size_t k = 0; k < o.nfreq; k++) {
        double complex s = I * 2 * M_PI * o.freq[k];
        mount_drive d = {o.bias, o.amp, 0};
        if (o.controller)
            d.h = o.fs > 0 ? tf_sos_response(&sos, o.fs, o.freq[k]) : tf_eval(&h, s);
        if (o.nonlinear) {
            ml_err e = {0};
            ml_status st = predict_response(&o.p, &o.eff, o.test, o.freq[k], &d, &r[k], &e);
            if (st != ML_OK) {
                fprintf(stderr, "mountlab model: at %g Hz: %s\n", o.freq[k], e.msg);
                free(r);
                free(o.freq);
                return ml_status_exit(st);
            }
        } else {
            r[k] = mount_response(&o.p, &o.eff, o.test, s, &d);
        }
        if (o.fs > 0 && o.test == TEST_TUNING)
            r[k] += sampled_feedthrough(&o, &sos, s, o.freq[k], &d);
        if (!isfinite(creal(r[k])) || !isfinite(cimag(r[k]))) {
            fprintf(stderr,
                    "mountlab model: the prediction is not finite at %g Hz (a pole of H(s) or of the "
                    "model there)\n",
                    o.freq[k]);
            free(r);
            free(o.freq);
            return 2;
        }
    }
    int status = print_results(&o, r);
    free(r);
    free(o.freq);
    return status;
}
