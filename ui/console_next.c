/*
 * console_next.c - the next experiment on the diagnosis page (issue 23):
 * the proposal the diagnosis leads to, started with one key, and the
 * diagnosis before it and after it side by side.
 *
 * The workload: a diagnosis job (console_diag.c) ends with nextexp_design
 * on the data it has prepared (core/nextexp.h: separate two hypotheses,
 * pin down a named effect, lower the detection limits), on the worker, so
 * the loop never fits or designs.  `n` (or `:next`) hands the proposal's
 * script to the shell, which runs it appended to the diagnosed session
 * (shell_run_appended: the shell refuses a live session, another rig, a
 * link down, a program running; the refusal is shown and nothing moves).
 * When that program ends the grown session is diagnosed again in a job of
 * its own, and the page shows the verdict, the gap and the named effects
 * before and after, with what the proposal expected beside what came.
 *
 * The phases (view_next_phase): IDLE (a proposal, or why there is none),
 * RUNNING (the script on the rig), REDIAG (the grown session's diagnosis
 * running), DONE (before and after).  A diagnosis the operator starts
 * afterwards leaves DONE for IDLE; RUNNING and REDIAG are left only by the
 * program's end and that diagnosis.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/diagnose.h"
#include "core/nextexp.h"
#include "core/params.h"
#include "ui/console_state.h"

/* ---- words ------------------------------------------------------------- */

/* Bounded copy between members of the one console struct (snprintf's
 * restrict qualifiers forbid overlapping objects). */
static void copy_str(char *dst, size_t cap, const char *src)
{
    size_t n = strlen(src);
    if (n >= cap)
        n = cap - 1;
    memmove(dst, src, n);
    dst[n] = 0;
}

/* The description of effect id in r (catalogue or written). */
static const effect_desc *rep_desc(const diag_report *r, int id)
{
    const effect_desc *d = effects_desc(&r->eff_after, id);
    return d ? d : effects_desc(&r->eff_before, id);
}

/* "sensor_delay", "eddy_lag+bottom_out + refit": hypothesis k of r. */
static const char *alt_words(const diag_report *r, int k, char *buf, size_t len)
{
    size_t n = 0;
    buf[0] = 0;
    if (k < 0 || k >= r->nalt)
        return "?";
    const diag_alt *a = &r->alt[k];
    for (int id = 0; id < EFF_ALL && n < len; id++)
        if (id < 32 && (a->mask >> id & 1u)) {
            const effect_desc *d = effects_desc(&a->eff, id);
            n += (size_t)snprintf(buf + n, len - n, "%s%s", n ? "+" : "", d ? d->name : "?");
        }
    if (a->refit && n < len)
        snprintf(buf + n, len - n, "%srefit", n ? " + " : "");
    return buf;
}

/* What a verdict names: its effects with their parameters (95% intervals),
 * the refitted parameters, or for `ambiguous` the explanations in play. */
static void named_words(const diag_report *r, char *buf, size_t len)
{
    size_t n = 0;
    buf[0] = 0;
    if (r->verdict == DIAG_AMBIGUOUS) {
        char a[96];
        for (int k = 0; k < r->nalt && n < len; k++)
            n += (size_t)snprintf(buf + n, len - n, "%s%s", k ? " | " : "", alt_words(r, k, a, sizeof a));
        if (n < len)
            snprintf(buf + n, len - n, " (undecided)");
        return;
    }
    for (int i = 0; r->verdict == DIAG_EFFECT && i < r->neffects && n < len; i++) {
        const diag_effect *ef = &r->effects[i];
        const effect_desc *d = rep_desc(r, ef->id);
        if (!d)
            continue;
        n += (size_t)snprintf(buf + n, len - n, "%s%s", i ? "; " : "", d->name);
        for (int k = 0; k < d->nparams && n < len; k++)
            n += (size_t)snprintf(buf + n, len - n, " %s=%.4g (%.4g..%.4g)", d->p[k].name, ef->v[k], ef->ci_lo[k],
                                  ef->ci_hi[k]);
    }
    for (int i = 0; i < r->nrefit && n < len; i++)
        n += (size_t)snprintf(buf + n, len - n, "%s%s=%.4g", n ? (i ? ", " : "; refit ") : (i ? ", " : "refit "),
                              params_table[r->refit_idx[i]].name, r->refit_val[i]);
    if (!n)
        snprintf(buf, len, "%s", r->verdict == DIAG_UNEXPLAINED ? "nothing explains it" : "nothing");
}

/* The gap a report reached: the proposed model's (unexplained: the best any reached). */
static double gap_reached(const diag_report *r)
{
    return r->verdict == DIAG_UNEXPLAINED ? r->gap_best : r->gap_after;
}

static const char *limit_value(int shown, double v, char *buf, size_t len)
{
    if (shown)
        snprintf(buf, len, "%.3g", v);
    else
        snprintf(buf, len, "not shown");
    return buf;
}

void console_next_describe(ml_status st, const ml_err *e, const nx_plan *p, const diag_report *r,
                           view_diag_next *out)
{
    out->have = st == ML_OK;
    out->why[0] = out->goal[0] = out->shape[0] = out->gain[0] = 0;
    out->nsteps = 0;
    out->seconds = out->budget_s = 0;
    if (!out->have) {
        snprintf(out->why, sizeof out->why, "%s", e && e->msg[0] ? e->msg : ml_status_str(st));
        return;
    }
    snprintf(out->goal, sizeof out->goal, "%s", nextexp_goal_name(p->goal));
    out->nsteps = p->nsteps;
    out->seconds = p->seconds;
    out->budget_s = p->budget_s;
    snprintf(out->shape, sizeof out->shape, "%s", p->summary);
    char *g = out->gain;
    size_t len = sizeof out->gain, n = 0;
    char a[96], b[96];
    switch (p->goal) {
    case NX_SEPARATE:
        snprintf(g, len, "%s vs %s: chi-square difference %.3g / %.3g now -> %.3g / %.3g after (named at %g)",
                 alt_words(r, p->a, a, sizeof a), alt_words(r, p->b, b, sizeof b), p->dchi2_now_ab,
                 p->dchi2_now_ba, p->dchi2_after_ab, p->dchi2_after_ba, DIAG_DBIC);
        break;
    case NX_PIN:
        for (int i = 0; i < p->npin && n < len; i++)
            n += (size_t)snprintf(g + n, len - n, "%s%s 95%% [%.4g, %.4g] -> [%.4g, %.4g]", i ? "; " : "",
                                  p->pin[i].name, p->pin[i].lo_now, p->pin[i].hi_now, p->pin[i].lo_after,
                                  p->pin[i].hi_after);
        break;
    default:
        n = (size_t)snprintf(g, len, "limits ");
        for (int i = 0; i < p->nlim && n < len; i++) {
            const effect_desc *d = effects_desc(&r->eff_before, p->lim[i].id);
            n += (size_t)snprintf(g + n, len - n, "%s%s %s -> %s", i ? ", " : "", d ? d->name : "?",
                                  limit_value(p->lim[i].shown_before, p->lim[i].before, a, sizeof a),
                                  limit_value(p->lim[i].shown_after, p->lim[i].after, b, sizeof b));
        }
        break;
    }
}

/* The BIC the report after gives hypothesis k of the report before (its
 * effects alone: a first-round candidate; the refit alone; or an
 * explanation it lists), NAN when it gives none. */
static double bic_of(const diag_report *before, int k, const diag_report *after)
{
    if (k < 0 || k >= before->nalt)
        return NAN;
    const diag_alt *h = &before->alt[k];
    for (int i = 0; i < after->nalt; i++)
        if (after->alt[i].mask == h->mask && after->alt[i].refit == h->refit)
            return after->alt[i].bic;
    if (h->refit && !h->mask)
        return after->bic_refit;
    if (!h->refit && h->mask && !(h->mask & (h->mask - 1)))
        for (int i = 0; i < after->ncand; i++)
            if (after->cand[i].ok && (unsigned)after->cand[i].id < 32 && h->mask == 1u << after->cand[i].id)
                return after->cand[i].bic;
    return NAN;
}

/* The 95% interval of pin's parameter in the report after (0: not there). */
static int interval_after(const nx_pin *pin, const diag_report *r, double *lo, double *hi)
{
    if (pin->effect < 0) {
        for (int i = 0; i < r->nrefit; i++)
            if (r->refit_idx[i] == pin->idx)
                return *lo = r->refit_lo[i], *hi = r->refit_hi[i], 1;
        return 0;
    }
    for (int i = 0; r->verdict == DIAG_EFFECT && i < r->neffects; i++)
        if ((int)r->effects[i].id == pin->effect)
            return *lo = r->effects[i].ci_lo[pin->idx], *hi = r->effects[i].ci_hi[pin->idx], 1;
    return 0;
}

static int names_effect(const diag_report *r, int id)
{
    for (int i = 0; r->verdict == DIAG_EFFECT && i < r->neffects; i++)
        if ((int)r->effects[i].id == id)
            return 1;
    return 0;
}

void console_next_compare(const diag_report *before, const nx_plan *p, const diag_report *after,
                          view_diag_next *out)
{
    const diag_report *rr[2] = {before, after};
    for (int k = 0; k < 2; k++) {
        snprintf(out->verdict[k], sizeof out->verdict[k], "%s", diagnose_verdict_name(rr[k]->verdict));
        out->gap_before[k] = rr[k]->gap_before;
        out->gap_after[k] = gap_reached(rr[k]);
        named_words(rr[k], out->named[k], sizeof out->named[k]);
    }
    char *x = out->expected, *y = out->came, a[96], b[96];
    size_t xl = sizeof out->expected, yl = sizeof out->came, n = 0, m = 0;
    x[0] = y[0] = 0;
    switch (p->goal) {
    case NX_SEPARATE: {
        alt_words(before, p->a, a, sizeof a);
        alt_words(before, p->b, b, sizeof b);
        snprintf(x, xl, "%s vs %s: a BIC difference of about %.3g (the smaller way; named at %g)", a, b,
                 fmin(p->dchi2_after_ab, p->dchi2_after_ba), DIAG_DBIC);
        double ba = bic_of(before, p->a, after), bb = bic_of(before, p->b, after);
        if (isfinite(ba) && isfinite(bb))
            n = (size_t)snprintf(y, yl, "BIC %s %.6g, %s %.6g: difference %.3g, %s lower; ", a, ba, b, bb,
                                 fabs(ba - bb), ba < bb ? a : b);
        else
            n = (size_t)snprintf(y, yl, "no BIC of both after; ");
        if (n < yl)
            snprintf(y + n, yl - n, "verdict %s", diagnose_verdict_name(after->verdict));
        break;
    }
    case NX_PIN:
        for (int i = 0; i < p->npin && i < 3; i++) {
            const nx_pin *q = &p->pin[i];
            double lo, hi;
            if (n < xl)
                n += (size_t)snprintf(x + n, xl - n, "%s%s 95%% [%.4g, %.4g]", i ? "; " : "", q->name, q->lo_after,
                                      q->hi_after);
            if (m < yl && interval_after(q, after, &lo, &hi))
                m += (size_t)snprintf(y + m, yl - m, "%s%s 95%% [%.4g, %.4g]", i ? "; " : "", q->name, lo, hi);
            else if (m < yl)
                m += (size_t)snprintf(y + m, yl - m, "%s%s not fitted after (verdict %s)", i ? "; " : "", q->name,
                                      diagnose_verdict_name(after->verdict));
        }
        break;
    default:
        for (int i = 0; i < p->nlim && i < 3; i++) {
            const nx_limit *L = &p->lim[i];
            const effect_desc *d = effects_desc(&before->eff_before, L->id);
            const char *name = d ? d->name : "?";
            if (n < xl)
                n += (size_t)snprintf(x + n, xl - n, "%s%s limit %s", i ? ", " : "", name,
                                      limit_value(L->shown_after, L->after, a, sizeof a));
            if (m >= yl)
                continue;
            if (names_effect(after, L->id)) {
                m += (size_t)snprintf(y + m, yl - m, "%s%s named", i ? ", " : "", name);
                continue;
            }
            int found = 0;
            for (int j = 0; j < after->nlimits && !found; j++)
                if (after->limits[j].id == L->id) {
                    found = 1;
                    m += (size_t)snprintf(y + m, yl - m, "%s%s limit %s", i ? ", " : "", name,
                                          limit_value(after->limits[j].shown, after->limits[j].v, b, sizeof b));
                }
            if (!found)
                m += (size_t)snprintf(y + m, yl - m, "%s%s: no limit (verdict %s)", i ? ", " : "", name,
                                      diagnose_verdict_name(after->verdict));
        }
        if (p->nlim > 3 && n < xl)
            snprintf(x + n, xl - n, " (+%d more)", p->nlim - 3);
        break;
    }
}

/* ---- the job's part ------------------------------------------------------ */

void console_next_design(diag_data *dd, const diag_report *r, console_next_plan *out)
{
    nx_opts o = {out->budget_s, -1, &out->start};
    free(out->script);
    out->script = NULL;
    memset(&out->e, 0, sizeof out->e);
    out->st = nextexp_design(dd, r, &o, &out->plan, &out->e);
    if (out->st != ML_OK)
        return;
    int n = nextexp_script(&out->plan, r, NULL, 0);
    if (n < 0 || !(out->script = malloc((size_t)n + 1))) {
        out->st = ml_err_set(&out->e, ML_ENOMEM, "design: out of memory for the script");
        return;
    }
    nextexp_script(&out->plan, r, out->script, (size_t)n + 1);
}

/* ---- the loop's part ------------------------------------------------------ */

/* The view's copy of the state. */
static void to_view(console *c)
{
    console_next *x = &c->diag.next;
    view_diag_next *v = &c->diag.view.next;
    if (x->have)
        console_next_describe(x->prop.st, &x->prop.e, &x->prop.plan, &c->diag.rep, v);
    else
        v->have = 0, v->why[0] = 0;
    v->phase = x->phase;
    v->session = x->session;
    copy_str(v->ended, sizeof v->ended, x->ended);
}

void console_next_take(console *c, int ok)
{
    console_next *x = &c->diag.next;
    struct console_diag_job *j = &c->diag.job;
    free(x->prop.script);
    x->prop = j->next; /* the script moves with it */
    j->next.script = NULL;
    x->have = ok;
    if (x->phase == VIEW_NEXT_REDIAG && !x->pending && j->session == x->session) { /* the grown one's */
        if (ok) {
            x->phase = VIEW_NEXT_DONE;
            console_next_compare(&x->before, &x->before_plan, &c->diag.rep, &c->diag.view.next);
        } else {
            x->phase = VIEW_NEXT_IDLE;
            snprintf(x->ended, sizeof x->ended, "the grown session's diagnosis failed: %s", j->e.msg);
        }
    }
    to_view(c);
}

void console_next_run(console *c)
{
    console_next *x = &c->diag.next;
    c->page = PAGE_DIAG;
    c->dirty = 1;
    if (x->phase == VIEW_NEXT_RUNNING || x->phase == VIEW_NEXT_REDIAG) {
        console_say(c, TUI_WARN, "the next experiment on session %lld is %s", x->session,
                    x->phase == VIEW_NEXT_RUNNING ? "running (x on the live page stops it)"
                                                  : "over: its diagnosis is running");
        return;
    }
    if (c->diag.job.running) {
        console_say(c, TUI_WARN, "a diagnosis is running: its proposal comes with it");
        return;
    }
    if (!c->diag.have_rep || !x->have) {
        console_say(c, TUI_ERR, "next experiment: no diagnosis to propose from (Enter diagnoses the session)");
        return;
    }
    if (x->prop.st != ML_OK) {
        console_say(c, TUI_ERR, "next experiment: none proposed: %s", x->prop.e.msg);
        return;
    }
    long long sid = c->diag.view.session_id;
    char name[48];
    snprintf(name, sizeof name, "next-s%lld", sid);
    ml_err e = {0};
    if (shell_run_appended(c->sh, sid, x->prop.script, name, 0, &e) != ML_OK) {
        console_say(c, TUI_ERR, "next experiment refused: %s", e.msg[0] ? e.msg : ml_status_str(e.code));
        return;
    }
    x->before = c->diag.rep;
    x->before_plan = x->prop.plan;
    x->session = sid;
    x->phase = VIEW_NEXT_RUNNING;
    x->ended[0] = 0;
    x->pending = 0;
    to_view(c);
    console_say(c, TUI_OK, "next experiment (%s): %d steps, %.1f s of rig time, appended to session %lld ...",
                nextexp_goal_name(x->before_plan.goal), x->before_plan.nsteps, x->before_plan.seconds, sid);
}

/* Diagnose the grown session (the diagnosis's own job), saying why. */
static void diagnose_grown(console *c)
{
    console_next *x = &c->diag.next;
    c->diag.rerun = 0; /* the files loaded meanwhile are tried by this one too */
    console_diag_start(c, x->session);
    if (!c->diag.job.running) { /* refused: said on the bottom line */
        x->phase = VIEW_NEXT_IDLE;
        to_view(c);
        return;
    }
    snprintf(c->diag.status, sizeof c->diag.status,
             "the next experiment %s: diagnosing session %lld again with its new steps (the console stays "
             "live) ...",
             x->ended[0] ? "stopped" : "ended", x->session);
    c->diag.view.status = c->diag.status;
}

void console_next_ended(console *c)
{
    console_next *x = &c->diag.next;
    if (x->phase != VIEW_NEXT_RUNNING)
        return;
    ml_err pe = {0};
    if (shell_program_status(c->sh, &pe) != ML_OK)
        snprintf(x->ended, sizeof x->ended, "it stopped early: %s", pe.msg[0] ? pe.msg : ml_status_str(pe.code));
    x->phase = VIEW_NEXT_REDIAG;
    c->review.stale = 1; /* the session grew */
    to_view(c);
    console_say(c, x->ended[0] ? TUI_WARN : TUI_OK, "next experiment on session %lld %s: diagnosing it again ...",
                x->session, x->ended[0] ? x->ended : "done");
    if (c->diag.job.running) {
        x->pending = 1;
        return;
    }
    diagnose_grown(c);
}

int console_next_after(console *c)
{
    console_next *x = &c->diag.next;
    if (!x->pending || c->diag.job.running)
        return 0;
    x->pending = 0;
    diagnose_grown(c);
    return 1;
}

void console_next_word(console *c, const char *arg)
{
    console_next *x = &c->diag.next;
    c->page = PAGE_DIAG;
    c->dirty = 1;
    double b = x->budget_s > 0 ? x->budget_s : NX_BUDGET_S;
    if (arg[0] && (params_parse_double(arg, &b) != 0 || !(b > 0) || !isfinite(b))) {
        console_say(c, TUI_ERR, "usage: design [BUDGET] (seconds of rig time, more than 0; default %g)",
                    NX_BUDGET_S);
        return;
    }
    int same = b == x->budget_s;
    x->budget_s = b;
    if (same && x->have && c->diag.have_rep && !c->diag.job.running) {
        if (x->prop.st == ML_OK)
            console_say(c, TUI_OK, "the next experiment within %g s is beside the diagnosis (n: run it)", b);
        else
            console_say(c, TUI_WARN, "design: none proposed: %s", x->prop.e.msg);
        return;
    }
    if (c->diag.job.running) {
        c->diag.rerun = 1;
        console_say(c, TUI_OK, "design: proposing within %g s once the diagnosis running is done", b);
        return;
    }
    console_diag_start(c, c->diag.view.session_id);
    if (c->diag.job.running)
        console_say(c, TUI_OK, "design: diagnosing session %lld and proposing within %g s of rig time ...",
                    c->diag.job.session, b);
}

void console_next_free(console *c)
{
    free(c->diag.next.prop.script);
    free(c->diag.job.next.script);
    c->diag.next.prop.script = c->diag.job.next.script = NULL;
}
