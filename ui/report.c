/*
 * report.c - the HTML test report of a stored session (report.h).
 *
 * Workload: one session, up to a few hundred steps; everything is built in
 * memory (ui/svg's buffer) and written once, so a refusal half-way leaves
 * nothing behind.  The per-step numbers come from ui/results (the same rows
 * `export --results` writes), the charts from ui/chart, stored JSON through
 * ui/report_tree.  The diagnosis and identification sections read the
 * store's reports and draw them; they never recompute a diagnosis (that is
 * seconds; the report must take well under one).
 */
#include "ui/report.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/gmreq.h"
#include "core/predict.h"
#include "ui/chart.h"
#include "ui/outfile.h"
#include "ui/report_tree.h"
#include "ui/results.h"

#define NCURVE 80         /* model curve points per chart */
#define NCURVE_BALANCE 24 /* ... when the model needs the harmonic balance (slow) */
#define Z95 1.959963985   /* two-sided 95% normal quantile: error bars are +-Z95 se */

static const char css[] =
    "body{font-family:sans-serif;font-size:10.5pt;color:#111;margin:1.5em auto;max-width:720px;padding:0 1em}"
    "h1{font-size:17pt;margin:0 0 .3em}h2{font-size:13pt;margin:1.4em 0 .4em;border-bottom:1px solid #999;"
    "break-after:avoid}h3{font-size:11pt;margin:1em 0 .3em;break-after:avoid}"
    "table{border-collapse:collapse;margin:.3em 0;font-size:8.5pt}table.steps{font-size:8pt}th,td{border:1px "
    "solid #ccc;padding:1px 3px;"
    "text-align:right;vertical-align:top}th{background:#f0f0f0}table.kv th{text-align:left}"
    "table.kv td,table.tree td,table.text td{text-align:left}"
    ".figs{display:flex;flex-wrap:wrap;gap:6px}figure.panel{margin:0;break-inside:avoid}"
    "svg.chart{display:block}.pass{color:#186a1e;font-weight:bold}.fail{color:#b01010;font-weight:bold}"
    ".muted{color:#666}pre{white-space:pre-wrap;font-size:9pt;margin:.2em 0}"
    "thead{display:table-header-group}tr{break-inside:avoid}"
    "@page{margin:14mm}"
    "@media print{body{margin:0;max-width:none;padding:0;font-size:9.5pt}"
    "section.run{break-before:auto}h2{break-before:auto}a{color:inherit;text-decoration:none}}";

/* ---- small helpers --------------------------------------------------- */

static void text(svg_out *o, const char *tag, const char *s)
{
    svg_printf(o, "<%s>", tag);
    svg_text_escaped(o, s);
    svg_printf(o, "</%s>\n", tag);
}

static void kv_row(svg_out *o, const char *k, const char *v)
{
    svg_printf(o, "<tr><th>");
    svg_text_escaped(o, k);
    svg_printf(o, "</th><td>");
    svg_text_escaped(o, v ? v : "");
    svg_printf(o, "</td></tr>\n");
}

static void iso_time(double unix_s, char *buf, size_t cap)
{
    time_t t = (time_t)unix_s;
    struct tm tm;
    if (unix_s <= 0 || !gmtime_r(&t, &tm)) {
        snprintf(buf, cap, "-");
        return;
    }
    strftime(buf, cap, "%Y-%m-%d %H:%M:%S UTC", &tm);
}

static const char *in_label(mount_test t)
{
    return t == TEST_STIFFNESS || t == TEST_TUNING ? "|K|"
           : t == TEST_PLUNGER                     ? "|a/I|"
           : t == TEST_TRANSMISSIBILITY            ? "|T_r|"
                                                   : "|F/I|";
}

/* ---- header ------------------------------------------------------------ */

static void model_params(svg_out *o, const mount_params *p, const effect_set *eff)
{
    mount_params nom = params_nominal();
    svg_printf(o, "<table><thead><tr><th>parameter</th><th>value</th><th>unit</th><th>nominal</th>"
                  "<th>what</th></tr></thead><tbody>\n");
    for (int i = 0; i < PARAM_COUNT; i++) {
        double v = params_get(p, i), n0 = params_get(&nom, i);
        svg_printf(o, "<tr%s><td>", v != n0 ? " class=\"fail\"" : "");
        svg_text_escaped(o, params_table[i].name);
        svg_printf(o, "</td><td>%.6g</td><td>", v);
        svg_text_escaped(o, params_table[i].unit);
        svg_printf(o, "</td><td>%.6g</td><td style=\"text-align:left\">", n0);
        svg_text_escaped(o, params_table[i].what);
        svg_printf(o, "</td></tr>\n");
    }
    svg_printf(o, "</tbody></table>\n");
    svg_printf(o, "<p>effects: ");
    int any = 0;
    for (int i = 0; i < EFF_ALL; i++) {
        const effect_desc *d = effects_desc(eff, i);
        if (!d || !effects_is_on(eff, (effect_id)i))
            continue;
        svg_printf(o, "%s<b>", any++ ? "; " : "");
        svg_text_escaped(o, d->name);
        svg_printf(o, "</b>");
        for (int k = 0; k < d->nparams; k++) {
            svg_printf(o, "%s", k ? ", " : " ");
            svg_text_escaped(o, d->p[k].name);
            svg_printf(o, " = %.4g ", eff->v[i][k]);
            svg_text_escaped(o, d->p[k].unit);
        }
        const ueff *u = effects_user(eff, i);
        if (u) { /* which written effect was in force: its name and file */
            svg_printf(o, " <span class=\"written\">(written effect, file <code>");
            svg_text_escaped(o, ueff_file(u));
            svg_printf(o, "</code>)</span>");
        }
    }
    if (!any)
        svg_printf(o, "none");
    svg_printf(o, "</p>\n");
}

static void lineage(store *st, int64_t id, svg_out *o)
{
    svg_printf(o, "<table class=\"text\"><thead><tr><th>version</th><th>origin</th><th>fitted on session</th>"
                  "<th>created</th><th>adopted</th></tr></thead><tbody>\n");
    for (int depth = 0; id > 0 && depth < 32; depth++) {
        store_model m;
        ml_err e = {0};
        if (store_get_model(st, id, &m, NULL, &e) != ML_OK)
            break;
        char when[40];
        iso_time((double)m.created, when, sizeof when);
        svg_printf(o, "<tr><td>%lld</td><td>", (long long)m.id);
        svg_text_escaped(o, m.origin);
        svg_printf(o, "</td><td>%lld</td><td>%s</td><td>%s</td></tr>\n", (long long)m.session, when,
                   m.adopted ? "yes" : "no");
        id = m.parent;
    }
    svg_printf(o, "</tbody></table>\n");
}

static void rig_section(store *st, int64_t rig_id, svg_out *o)
{
    char name[STORE_TEXT];
    char *desc = NULL;
    ml_err e = {0};
    if (rig_id <= 0 || store_get_rig(st, rig_id, name, &desc, &e) != ML_OK) {
        svg_printf(o, "<p>rig: <span class=\"muted\">not recorded (an imported session)</span></p>\n");
        return;
    }
    svg_printf(o, "<h3>Rig: ");
    svg_text_escaped(o, name);
    svg_printf(o, "</h3>\n");
    store_json_node *nodes = NULL;
    size_t n = 0;
    report_tree t;
    if (store_json_tree(st, desc, &nodes, &n, &e) == ML_OK && n && report_tree_init(&t, nodes, n) == 0) {
        report_tree_html(&t, 0, o);
        report_tree_free(&t);
    } else {
        text(o, "pre", desc);
    }
    store_json_free(nodes, n);
    free(desc);
}

static void events_section(store *st, int64_t sid, svg_out *o)
{
    store_event *ev = NULL;
    size_t n = 0;
    ml_err e = {0};
    if (store_list_events(st, sid, &ev, &n, &e) != ML_OK || n == 0) {
        svg_printf(o, "<p>events: <span class=\"muted\">none recorded</span></p>\n");
        free(ev);
        return;
    }
    svg_printf(o, "<h3>Events</h3>\n<table class=\"text\"><thead><tr><th>time</th><th>rig time (s)</th>"
                  "<th>kind</th><th>what</th></tr></thead><tbody>\n");
    for (size_t i = 0; i < n; i++) {
        char when[40];
        iso_time(ev[i].at, when, sizeof when);
        svg_printf(o, "<tr><td>%s</td><td>", when);
        report_tree_num_html(o, ev[i].t_s);
        svg_printf(o, "</td><td>%s</td><td>", store_event_name(ev[i].kind));
        svg_text_escaped(o, ev[i].text);
        svg_printf(o, "</td></tr>\n");
    }
    svg_printf(o, "</tbody></table>\n");
    free(ev);
}

static void header(store *st, const results_table *t, svg_out *o)
{
    const store_session *s = &t->detail->s;
    char buf[256], started[40], ended[40];
    svg_printf(o, "<header>\n<h1>Session %lld: test report</h1>\n<table class=\"kv\">\n", (long long)s->id);
    iso_time((double)s->started, started, sizeof started);
    kv_row(o, "started", started);
    iso_time((double)s->ended, ended, sizeof ended);
    kv_row(o, "ended", s->ended ? ended : "open or interrupted");
    kv_row(o, "operator", s->operator_[0] ? s->operator_ : "-");
    kv_row(o, "tests", s->tests);
    snprintf(buf, sizeof buf, "%d runs, %zu steps, %zu samples", s->nruns, s->nsteps, s->nsamples);
    kv_row(o, "recorded", buf);
    size_t len = 0; /* issue 23: the runs appended later, with when they began */
    buf[0] = 0;
    for (size_t i = 0; i < t->nruns && len < sizeof buf; i++)
        if (t->runs[i].appended)
            len += (size_t)snprintf(buf + len, sizeof buf - len, "%srun %d, appended %s", len ? "; " : "",
                                    t->runs[i].run_no, t->runs[i].started_iso);
    if (buf[0])
        kv_row(o, "appended", buf);
    if (t->detail->sample_rate_hz > 0) {
        snprintf(buf, sizeof buf, "%g Hz", t->detail->sample_rate_hz);
        kv_row(o, "sample rate", buf);
    }
    if (t->model_id)
        snprintf(buf, sizeof buf, "version %lld (%s)", (long long)t->model_id, t->model_source);
    else
        snprintf(buf, sizeof buf, "%s", t->model_source);
    kv_row(o, "model in force", buf);
    svg_printf(o, "</table>\n");
    rig_section(st, s->rig_id, o);
    svg_printf(o, "<h3>Model in force</h3>\n");
    if (t->model_id)
        lineage(st, t->model_id, o);
    model_params(o, &t->params, &t->eff);
    svg_printf(o, "<h3>Notes</h3>\n");
    if (t->detail->notes && t->detail->notes[0])
        text(o, "pre", t->detail->notes);
    else
        svg_printf(o, "<p class=\"muted\">none</p>\n");
    events_section(st, s->id, o);
    svg_printf(o, "</header>\n");
}

/* ---- runs: charts and tables ------------------------------------------ */

/* Log-spaced frequencies over the run's span. */
static int curve_freqs(const results_table *t, const results_run *run, double *f, int cap)
{
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < run->n; i++) {
        double v = t->rows[run->first + i].freq_hz;
        if (v > 0) {
            lo = fmin(lo, v);
            hi = fmax(hi, v);
        }
    }
    if (!(lo <= hi))
        return 0;
    if (hi / lo < 1.001)
        return f[0] = lo, 1;
    for (int k = 0; k < cap; k++)
        f[k] = lo * pow(hi / lo, (double)k / (cap - 1));
    return cap;
}

/* The model (p, eff) along a run: at the curve frequencies with the run's
 * set-point drive; a tuning run only at its steps (the current law there is
 * the measured one). */
static int model_curve(const results_table *t, const results_run *run, const mount_params *p,
                       const effect_set *eff, double *f, double complex *h, int cap)
{
    const results_row *r0 = &t->rows[run->first];
    /* a current law in the loop (a transmissibility run whose coil current
     * moves by a milliampere or more): the model only at the measured points */
    int law =
        run->test == TEST_TRANSMISSIBILITY && isfinite(creal(r0->law)) && cabs(r0->law) * r0->force_n >= 1e-3;
    if (run->test == TEST_TUNING || law) {
        int n = 0;
        for (size_t i = 0; i < run->n && n < cap; i++, n++) {
            f[n] = t->rows[run->first + i].freq_hz;
            h[n] = p == &t->params ? t->rows[run->first + i].model : CMPLX(NAN, NAN);
        }
        return n;
    }
    int want = predict_needs_balance(eff) ? NCURVE_BALANCE : cap;
    int n = curve_freqs(t, run, f, want < cap ? want : cap);
    mount_drive d = results_drive(r0, 0);
    for (int k = 0; k < n; k++)
        h[k] = results_model_at(p, eff, run->test, f[k], &d);
    return n;
}

typedef struct run_arrays {
    double f[1024], y[1024], lo[1024], hi[1024];
    size_t n;
} run_arrays;

enum panel { P_MAG, P_PHASE, P_KRE, P_KIM };
static const char *panel_name[] = {"mag", "phase", "kre", "kim"};

static double panel_value(const results_row *r, enum panel p, double *se)
{
    switch (p) {
    case P_MAG:
        *se = r->mag_se;
        return r->mag;
    case P_PHASE:
        *se = r->phase_se_deg;
        return r->phase_deg;
    case P_KRE:
        *se = r->se;
        return r->k_re;
    default:
        *se = r->se;
        return r->k_im;
    }
}

static double complex_panel(double complex h, enum panel p)
{
    switch (p) {
    case P_MAG:
        return cabs(h);
    case P_PHASE:
        return carg(h) * 180 / M_PI;
    case P_KRE:
        return creal(h);
    default:
        return cimag(h);
    }
}

static void fill_points(const results_table *t, const results_run *run, enum panel p, run_arrays *a)
{
    a->n = 0;
    for (size_t i = 0; i < run->n && a->n < 1024; i++) {
        const results_row *r = &t->rows[run->first + i];
        double se, v = panel_value(r, p, &se);
        if (r->source == RESULTS_NONE || !isfinite(v))
            continue;
        a->f[a->n] = r->freq_hz;
        a->y[a->n] = v;
        a->lo[a->n] = v - Z95 * se;
        a->hi[a->n] = v + Z95 * se;
        if (p == P_MAG && a->lo[a->n] <= 0) /* a log axis: show the bar down to a decade below */
            a->lo[a->n] = v / 10;
        a->n++;
    }
}

static void panel_labels(mount_test test, enum panel p, char *title, char *ylab, size_t cap, int run_no)
{
    const char *u = mount_test_unit(test);
    switch (p) {
    case P_MAG:
        snprintf(title, cap, "run %d: %s", run_no, in_label(test));
        snprintf(ylab, cap, "%s (%s)", in_label(test), u);
        break;
    case P_PHASE:
        snprintf(title, cap, "run %d: phase", run_no);
        snprintf(ylab, cap, "phase (deg)");
        break;
    case P_KRE:
        snprintf(title, cap, "run %d: K' (storage)", run_no);
        snprintf(ylab, cap, "K' (%s)", u);
        break;
    default:
        snprintf(title, cap, "run %d: K'' (loss)", run_no);
        snprintf(ylab, cap, "K'' (%s)", u);
        break;
    }
}

typedef struct curve {
    int n;
    double f[NCURVE];
    double complex h[NCURVE];
} curve;

/* Phase charts: the model curve unwrapped along frequency, each measured
 * point (with its bar) moved by whole turns onto the curve's branch at the
 * nearest curve frequency, so a phase through +-180 deg draws as one line.
 * The tables keep the principal values. */
static void unwrap_phase(double *cy, const double *cf, int nc, run_arrays *a)
{
    for (int k = 1; k < nc; k++)
        if (isfinite(cy[k]) && isfinite(cy[k - 1]))
            cy[k] -= 360 * round((cy[k] - cy[k - 1]) / 360);
    for (size_t i = 0; i < a->n && nc > 0; i++) {
        int best = 0;
        for (int k = 1; k < nc; k++)
            if (fabs(log(cf[k] / a->f[i])) < fabs(log(cf[best] / a->f[i])))
                best = k;
        if (!isfinite(cy[best]))
            continue;
        double turn = 360 * round((cy[best] - a->y[i]) / 360);
        a->y[i] += turn;
        a->lo[i] += turn;
        a->hi[i] += turn;
    }
}

static void run_panel(const results_table *t, const results_run *run, enum panel p, const curve *cv, svg_out *o)
{
    static run_arrays a; /* large; the report is rendered by one thread at a time */
    double cy[NCURVE];
    fill_points(t, run, p, &a);
    for (int k = 0; k < cv->n; k++)
        cy[k] = complex_panel(cv->h[k], p);
    if (p == P_PHASE)
        unwrap_phase(cy, cv->f, cv->n, &a);
    char title[96], ylab[96];
    panel_labels(run->test, p, title, ylab, sizeof title, run->run_no);
    chart c;
    chart_init(&c, title, "frequency (Hz)", ylab, 1, p == P_MAG);
    chart_add_line(&c, "model", CHART_MODEL, cv->f, cy, (size_t)cv->n);
    chart_add_points(&c, "measured, 95%", CHART_DATA, a.f, a.y, a.lo, a.hi, a.n);
    chart_autoscale(&c);
    svg_printf(o, "<figure class=\"panel\" data-run=\"%d\" data-panel=\"%s\">\n", run->run_no, panel_name[p]);
    chart_svg(&c, o);
    svg_printf(o, "</figure>\n");
}

static void cell(svg_out *o, double v, const char *fmt)
{
    svg_printf(o, "<td>");
    if (isfinite(v))
        svg_printf(o, fmt, v);
    else
        svg_printf(o, "&ndash;");
    svg_printf(o, "</td>");
}

static void run_table(const results_table *t, const results_run *run, svg_out *o)
{
    int stiff = run->test == TEST_STIFFNESS || run->test == TEST_TUNING, tr = run->test == TEST_TRANSMISSIBILITY;
    const char *u = mount_test_unit(run->test);
    svg_printf(o,
               "<table class=\"steps\"><thead><tr><th>step</th><th>f (Hz)</th><th>bias (A)</th><th>%s</th>"
               "<th>%s (%s)</th><th>se</th><th>phase (deg)</th><th>se</th>",
               stiff ? "amp (mm)"
               : tr  ? "force (N)"
                     : "osc (A)",
               in_label(run->test), u);
    if (stiff)
        svg_printf(o, "<th>K' (%s)</th><th>K'' (%s)</th><th>loss</th>", u, u);
    svg_printf(o, "<th>model %s</th><th>model phase</th><th>resid</th><th>THD (%%)</th>%s</tr></thead><tbody>\n",
               in_label(run->test),
               tr ? "<th>|I/F_e| (A/N)</th><th>|&zeta;<sub>Tr</sub>|</th><th>model</th>" : "");
    for (size_t i = 0; i < run->n; i++) {
        const results_row *r = &t->rows[run->first + i];
        svg_printf(o, "<tr><td>%d</td>", r->step_no);
        cell(o, r->freq_hz, "%.4g");
        cell(o, r->bias_a, "%.3g");
        cell(o, stiff ? r->amp_mm : tr ? r->force_n : r->osc_a, "%.3g");
        cell(o, r->mag, "%.5g");
        cell(o, r->mag_se, "%.2g");
        cell(o, r->phase_deg, "%.2f");
        cell(o, r->phase_se_deg, "%.2g");
        if (stiff) {
            cell(o, r->k_re, "%.5g");
            cell(o, r->k_im, "%.5g");
            cell(o, r->loss, "%.3g");
        }
        cell(o, cabs(r->model), "%.5g");
        cell(o, carg(r->model) * 180 / M_PI, "%.2f");
        cell(o, r->resid, "%.2f");
        cell(o, 100 * r->thd, "%.2f");
        if (tr) { /* the current law in the loop and the reduction it achieved (eq. 4.32) */
            cell(o, cabs(r->law), "%.3g");
            cell(o, cabs(r->zeta), "%.3f");
            cell(o, cabs(r->zeta_model), "%.3f");
        }
        svg_printf(o, "</tr>\n");
    }
    svg_printf(o, "</tbody></table>\n");
}

static void run_section(const results_table *t, const results_run *run, svg_out *o)
{
    int stiff = run->test == TEST_STIFFNESS || run->test == TEST_TUNING;
    svg_printf(o, "<section class=\"run%s\" id=\"run%d\">\n<h2>Run %d", run->appended ? " appended" : "",
               run->run_no, run->run_no);
    if (run->appended) /* issue 23: taken later, with `run --append` */
        svg_printf(o, ", appended %s", run->started_iso[0] ? run->started_iso : "(time not known)");
    if (run->rig_id)
        svg_printf(o, " on rig %lld", (long long)run->rig_id);
    svg_printf(o, ": %s, bias %g A, ", mount_test_name(run->test), run->bias_a);
    if (stiff)
        svg_printf(o, "amplitude %g mm", run->amp_mm);
    else if (run->test == TEST_TRANSMISSIBILITY)
        svg_printf(o, "engine force %g N", run->force_n);
    else
        svg_printf(o, "oscillation %g A", run->osc_a);
    svg_printf(o, "</h2>\n");
    if (run->plan[0]) {
        svg_printf(o, "<p class=\"muted\">plan: ");
        svg_text_escaped(o, run->plan);
        svg_printf(o, "</p>\n");
    }
    static curve cv;
    cv.n = model_curve(t, run, &t->params, &t->eff, cv.f, cv.h, NCURVE);
    svg_printf(o, "<div class=\"figs\">\n");
    for (int p = P_MAG; p <= (stiff ? P_KIM : P_PHASE); p++)
        run_panel(t, run, (enum panel)p, &cv, o);
    svg_printf(o, "</div>\n");
    run_table(t, run, o);
    svg_printf(o, "</section>\n");
}

/* ---- GM requirements (thesis Figure 2-15) ------------------------------ */

static void gm_run(const results_table *t, const results_run *run, svg_out *o)
{
    phasor_step *ps = calloc(run->n ? run->n : 1, sizeof *ps);
    size_t n = 0;
    for (size_t i = 0; ps && i < run->n; i++) {
        const results_row *r = &t->rows[run->first + i];
        if (r->source == RESULTS_NONE)
            continue;
        phasor_step *p = &ps[n++];
        p->test = r->test;
        p->step_no = r->step_no;
        p->freq_hz = r->freq_hz;
        p->omega = 2 * M_PI * r->freq_hz;
        p->bias_a = r->bias_a;
        p->in_amp = r->amp_mm;
        p->mag = (phasor_q){r->mag, r->mag_se};
        p->k_re = (phasor_q){r->k_re, r->se};
        p->k_im = (phasor_q){r->k_im, r->se};
        p->loss = (phasor_q){r->loss, r->loss_se};
    }
    gmreq_check c[GMREQ_COUNT];
    ml_err e = {0};
    svg_printf(o, "<h3>Run %d (%s, %g mm, bias %g A)</h3>\n", run->run_no, mount_test_name(run->test), run->amp_mm,
               run->bias_a);
    if (!ps || n < 2 || gmreq_evaluate(ps, n, 0, c, &e) != ML_OK) {
        svg_printf(o, "<p class=\"muted\">not checked: ");
        svg_text_escaped(o, ps ? (n < 2 ? "fewer than two analysed steps" : e.msg) : "out of memory");
        svg_printf(o, "</p>\n");
        free(ps);
        return;
    }
    free(ps);
    svg_printf(o, "<table class=\"text\"><thead><tr><th>#</th><th>condition</th><th>band (Hz)</th>"
                  "<th>wanted</th><th>verdict</th><th>ratio</th><th>|K| in band (N/mm)</th><th>note</th>"
                  "</tr></thead><tbody>\n");
    for (int k = 0; k < GMREQ_COUNT; k++) {
        const gmreq_desc *d = &gmreq_table[k];
        const char *cls = c[k].verdict == GMREQ_PASS ? "pass" : c[k].verdict == GMREQ_FAIL ? "fail" : "muted";
        svg_printf(o, "<tr><td>%d</td><td>", d->number);
        svg_text_escaped(o, d->condition);
        svg_printf(o, "</td><td>%g&ndash;%g</td><td>", d->f_lo, d->f_hi);
        svg_text_escaped(o, d->stiffness);
        svg_printf(o, "; ");
        svg_text_escaped(o, d->damping);
        svg_printf(o, "</td><td class=\"%s\">%s</td><td>", cls, gmreq_verdict_name(c[k].verdict));
        if (d->ratio_check && isfinite(c[k].ratio) && c[k].ratio > 0)
            svg_printf(o, "%.3g &plusmn; %.2g (limit %g)", c[k].ratio, c[k].ratio_se, GMREQ_RATIO_LIMIT);
        svg_printf(o, "</td><td>");
        if (c[k].nband > 0)
            svg_printf(o, "%.4g&ndash;%.4g", c[k].mag_min, c[k].mag_max);
        svg_printf(o, "</td><td>");
        svg_text_escaped(o, c[k].note);
        svg_printf(o, "</td></tr>\n");
    }
    svg_printf(o, "</tbody></table>\n");
}

static void gm_section(const results_table *t, svg_out *o)
{
    svg_printf(o, "<section id=\"gm\">\n<h2>GM requirement check (thesis Figure 2-15)</h2>\n");
    int any = 0;
    for (size_t i = 0; i < t->nruns; i++)
        if (t->runs[i].test == TEST_STIFFNESS || t->runs[i].test == TEST_TUNING) {
            gm_run(t, &t->runs[i], o);
            any = 1;
        }
    if (!any)
        svg_printf(o, "<p class=\"muted\">no stiffness or tuning run: the requirements concern dynamic "
                      "stiffness</p>\n");
    svg_printf(o, "</section>\n");
}

/* ---- stored diagnosis and identification ------------------------------- */

/* The model the stored diagnosis proposes: the version `diagnose --adopt`
 * stored from this session if there is one (then its parent is the model
 * before), else the model in force with the report's refit and effects. */
static void diag_models(store *st, const results_table *t, const report_tree *tr, mount_params *pb, effect_set *eb,
                        mount_params *pa, effect_set *ea, ueffs *w)
{
    *pb = *pa = t->params;
    *eb = *ea = t->eff;
    store_model *ms = NULL;
    size_t nm = 0;
    ml_err e = {0};
    store_model m;
    if (store_list_models(st, &ms, &nm, NULL, &e) == ML_OK)
        for (size_t i = nm; i-- > 0;)
            if (ms[i].session == t->detail->s.id && strcmp(ms[i].origin, "diagnose") == 0 &&
                store_get_model(st, ms[i].id, &m, w, &e) == ML_OK) {
                *pa = m.params;
                *ea = m.effects;
                store_model parent;
                if (ms[i].parent && store_get_model(st, ms[i].parent, &parent, w, &e) == ML_OK) {
                    *pb = parent.params;
                    *eb = parent.effects;
                } else if (!ms[i].parent) {
                    *pb = params_nominal();
                    *eb = effects_none();
                }
                free(ms);
                return;
            }
    free(ms);
    int refit = report_tree_child(tr, 0, "refit");
    for (int c = refit >= 0 ? tr->first[refit] : -1; c >= 0; c = tr->next[c]) {
        int k = params_find(tr->node[c].key);
        if (k >= 0 && tr->node[c].type == STORE_JSON_NUMBER)
            params_set(pa, k, tr->node[c].num);
    }
    int effs = report_tree_child(tr, 0, "effects");
    for (int c = effs >= 0 ? tr->first[effs] : -1; c >= 0; c = tr->next[c]) {
        const char *name = report_tree_text(tr, c, "name");
        int id = name ? effects_find(name) : -1;
        if (id < 0)
            continue;
        effects_enable(ea, (effect_id)id);
        int pp = report_tree_child(tr, c, "params");
        for (int q = pp >= 0 ? tr->first[pp] : -1; q >= 0; q = tr->next[q]) {
            int k = effects_find_param((effect_id)id, tr->node[q].key);
            if (k >= 0 && tr->node[q].type == STORE_JSON_NUMBER)
                ea->v[id][k] = tr->node[q].num;
        }
    }
}

static void diag_chart(const results_table *t, const results_run *run, const mount_params *pb,
                       const effect_set *eb, const mount_params *pa, const effect_set *ea, svg_out *o)
{
    static run_arrays a;
    static curve before, after;
    double yb[NCURVE], ya[NCURVE];
    fill_points(t, run, P_MAG, &a);
    before.n = model_curve(t, run, pb, eb, before.f, before.h, NCURVE);
    after.n = model_curve(t, run, pa, ea, after.f, after.h, NCURVE);
    for (int k = 0; k < before.n; k++)
        yb[k] = cabs(before.h[k]);
    for (int k = 0; k < after.n; k++)
        ya[k] = cabs(after.h[k]);
    char title[96], ylab[96];
    snprintf(title, sizeof title, "run %d: %s, model before and after", run->run_no, in_label(run->test));
    snprintf(ylab, sizeof ylab, "%s (%s)", in_label(run->test), mount_test_unit(run->test));
    chart c;
    chart_init(&c, title, "frequency (Hz)", ylab, 1, 1);
    chart_add_line(&c, "before", CHART_BEFORE, before.f, yb, (size_t)before.n);
    chart_add_line(&c, "after", CHART_AFTER, after.f, ya, (size_t)after.n);
    chart_add_points(&c, "measured, 95%", CHART_DATA, a.f, a.y, a.lo, a.hi, a.n);
    chart_autoscale(&c);
    svg_printf(o, "<figure class=\"panel\" data-run=\"%d\" data-panel=\"diag\">\n", run->run_no);
    chart_svg(&c, o);
    svg_printf(o, "</figure>\n");
}

/* Parse a stored report of kind into *tr (nodes owned by *nodes). */
static int load_tree(store *st, int64_t sid, const char *kind, store_json_node **nodes, size_t *n, report_tree *tr)
{
    char *js = NULL;
    ml_err e = {0};
    *nodes = NULL;
    *n = 0;
    if (store_get_report(st, sid, kind, &js, &e) != ML_OK)
        return -1;
    int ok = store_json_tree(st, js, nodes, n, &e) == ML_OK && *n > 0 && report_tree_init(tr, *nodes, *n) == 0;
    free(js);
    if (!ok) {
        store_json_free(*nodes, *n);
        *nodes = NULL;
        return -1;
    }
    return 0;
}

static void diag_section(store *st, const results_table *t, svg_out *o)
{
    svg_printf(o, "<section id=\"diagnosis\">\n<h2>Diagnosis</h2>\n");
    store_json_node *nodes;
    size_t n;
    report_tree tr;
    if (load_tree(st, t->detail->s.id, "diagnose", &nodes, &n, &tr) != 0) {
        svg_printf(o,
                   "<p class=\"muted\">no diagnosis stored (run <code>mountlab diagnose %lld</code>)</p>\n"
                   "</section>\n",
                   (long long)t->detail->s.id);
        return;
    }
    const char *verdict = report_tree_text(&tr, 0, "verdict");
    svg_printf(o, "<p>verdict: <b>");
    svg_text_escaped(o, verdict ? verdict : "(not stated)");
    svg_printf(o, "</b>; gap before ");
    report_tree_num_html(o, report_tree_num(&tr, 0, "gap_before"));
    svg_printf(o, ", after ");
    report_tree_num_html(o, report_tree_num(&tr, 0, "gap_after"));
    svg_printf(o, " (about 1: the model explains the data to the noise)</p>\n");
    const char *summary = report_tree_text(&tr, 0, "summary");
    if (summary)
        text(o, "p", summary);
    mount_params pb, pa;
    effect_set eb, ea;
    ueffs w = {0}; /* the written effects of the versions before and after */
    diag_models(st, t, &tr, &pb, &eb, &pa, &ea, &w);
    svg_printf(o, "<div class=\"figs\">\n");
    for (size_t i = 0; i < t->nruns; i++)
        if (t->runs[i].test == TEST_STIFFNESS || t->runs[i].test == TEST_ACTUATOR)
            diag_chart(t, &t->runs[i], &pb, &eb, &pa, &ea, o);
    svg_printf(o, "</div>\n<h3>The stored report</h3>\n");
    report_tree_html(&tr, 0, o);
    svg_printf(o, "</section>\n");
    report_tree_free(&tr);
    store_json_free(nodes, n);
    ueffs_free(&w);
}

static void identify_params(const report_tree *tr, int params, int ci, svg_out *o)
{
    svg_printf(o, "<table><thead><tr><th>parameter</th><th>value</th><th>unit</th><th>95%% interval</th>"
                  "<th>nominal</th></tr></thead><tbody>\n");
    mount_params nom = params_nominal();
    for (int c = tr->first[params]; c >= 0; c = tr->next[c]) {
        int k = params_find(tr->node[c].key);
        svg_printf(o, "<tr><td>");
        svg_text_escaped(o, tr->node[c].key);
        svg_printf(o, "</td><td>");
        report_tree_num_html(o, tr->node[c].num);
        svg_printf(o, "</td><td>%s</td><td>", k >= 0 ? params_table[k].unit : "");
        int iv = ci >= 0 ? report_tree_child(tr, ci, tr->node[c].key) : -1;
        if (iv >= 0)
            report_tree_html(tr, iv, o);
        svg_printf(o, "</td><td>");
        report_tree_num_html(o, k >= 0 ? params_get(&nom, k) : NAN);
        svg_printf(o, "</td></tr>\n");
    }
    svg_printf(o, "</tbody></table>\n");
}

static void identify_section(store *st, const results_table *t, svg_out *o)
{
    svg_printf(o, "<section id=\"identification\">\n<h2>Identification</h2>\n");
    store_json_node *nodes;
    size_t n;
    report_tree tr;
    if (load_tree(st, t->detail->s.id, "identify", &nodes, &n, &tr) != 0) {
        svg_printf(o, "<p class=\"muted\">no identification stored</p>\n</section>\n");
        return;
    }
    int params = report_tree_child(&tr, 0, "params"), ci = report_tree_child(&tr, 0, "ci95");
    if (params >= 0 && tr.node[params].type == STORE_JSON_OBJECT)
        identify_params(&tr, params, ci, o);
    svg_printf(o, "<h3>The stored report</h3>\n");
    report_tree_html(&tr, 0, o);
    svg_printf(o, "</section>\n");
    report_tree_free(&tr);
    store_json_free(nodes, n);
}

/* ---- the document ------------------------------------------------------ */

ml_status report_render(store *st, int64_t session, svg_out *o, ml_err *e)
{
    results_table *t = NULL;
    ml_status s = results_load(st, session, &t, e);
    if (s != ML_OK)
        return s;
    svg_printf(o,
               "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
               "<meta name=\"viewport\" content=\"width=device-width\">\n<title>mountlab session %lld</title>\n"
               "<style>%s</style>\n</head>\n<body>\n",
               (long long)session, css);
    header(st, t, o);
    for (size_t i = 0; i < t->nruns; i++)
        run_section(t, &t->runs[i], o);
    gm_section(t, o);
    diag_section(st, t, o);
    identify_section(st, t, o);
    svg_printf(o,
               "<footer><p class=\"muted\">written by mountlab from store session %lld; error bars are "
               "95%% (1.96 standard errors); resid = |measured &minus; model| / (&radic;2 se).</p></footer>\n"
               "</body>\n</html>\n",
               (long long)session);
    results_free(t);
    if (svg_failed(o))
        return ml_err_set(e, ML_ENOMEM, "report: out of memory");
    return ML_OK;
}

ml_status report_write(store *st, int64_t session, const char *path, ml_err *e)
{
    svg_out o;
    svg_init(&o);
    ml_status s = report_render(st, session, &o, e);
    outfile of;
    if (s == ML_OK)
        s = outfile_open(&of, path, e);
    if (s == ML_OK) {
        fwrite(o.buf, 1, o.len, of.f);
        s = outfile_commit(&of, e);
    }
    svg_free(&o);
    return s;
}
