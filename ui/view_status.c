/*
 * view_status.c - the controls panel and the status line.
 *
 * The controls show two columns: planned (what the operator set; while a
 * value is typed, the text that Enter will send) and in force (what the rig
 * acknowledged, from the shell's snapshot; "--" while unknown), so during
 * a sweep the running step's set-points are on screen beside the plan.  A
 * refusal stays on screen, in the error role, until the next accepted
 * change.
 */
#include <stdio.h>
#include <string.h>

#include "ui/tui.h"
#include "ui/views.h"

static const struct {
    const char *name, *unit;
} fields[VIEW_F_COUNT] = {
    [VIEW_F_TEST] = {"Test", ""},    [VIEW_F_BIAS] = {"Bias", "A"},    [VIEW_F_OSC] = {"Osc amp", "A"},
    [VIEW_F_AMP] = {"Shaker", "mm"}, [VIEW_F_FREQ] = {"Freq", "Hz"},   [VIEW_F_FROM] = {"from", "Hz"},
    [VIEW_F_TO] = {"to", "Hz"},      [VIEW_F_POINTS] = {"Points", ""}, [VIEW_F_SPACING] = {"Spacing", ""},
};

const char *view_field_name(view_field f) { return f < VIEW_F_COUNT ? fields[f].name : "?"; }
const char *view_field_unit(view_field f) { return f < VIEW_F_COUNT ? fields[f].unit : ""; }

/* A set-point field's value in sp (f in TEST..FREQ). */
static void setpoint_value(const view_setpoints *sp, int f, char *buf, size_t len)
{
    switch (f) {
    case VIEW_F_TEST:
        snprintf(buf, len, "%s", mount_test_name(sp->test));
        break;
    case VIEW_F_BIAS:
        snprintf(buf, len, "%.3f", sp->bias_a);
        break;
    case VIEW_F_OSC:
        snprintf(buf, len, "%.3f", sp->osc_a);
        break;
    case VIEW_F_AMP:
        snprintf(buf, len, "%.3f", sp->amp_mm);
        break;
    case VIEW_F_FREQ:
        snprintf(buf, len, "%.2f", sp->freq_hz);
        break;
    default:
        buf[0] = 0;
    }
}

static void plan_value(const view_controls *c, int f, char *buf, size_t len)
{
    switch (f) {
    case VIEW_F_FROM:
        snprintf(buf, len, "%.2f", c->from_hz);
        break;
    case VIEW_F_TO:
        snprintf(buf, len, "%.2f", c->to_hz);
        break;
    case VIEW_F_POINTS:
        snprintf(buf, len, "%d", c->points);
        break;
    case VIEW_F_SPACING:
        snprintf(buf, len, "%s", c->log_spacing ? "log" : "lin");
        break;
    default:
        setpoint_value(&c->plan, f, buf, len);
    }
}

int view_wrap(int row, int col, int w, int maxrows, int role, const char *s)
{
    int used = 0;
    while (s && *s && used < maxrows && w > 0) {
        int len = (int)strlen(s), n = len < w ? len : w;
        if (n < len) {
            int b = n;
            while (b > 0 && s[b] != ' ')
                b--;
            if (b > 0)
                n = b;
        }
        char line[512];
        snprintf(line, sizeof line, "%.*s", n, s);
        tui_put(row + used++, col, role, w, line);
        s += n;
        while (*s == ' ')
            s++;
    }
    return used;
}

/* Columns: name, planned, in force, unit.  The planned column is what the
 * operator edits (the typed text while typing); in force is the rig's. */
void view_controls_draw(view_rect r, const view_controls *c)
{
    if (r.w < 16 || r.h < 3)
        return;
    int row = r.row, end = r.row + r.h;
    int pw = (r.w - 9 - 3) / 2, pcol = r.col + 9, fcol = pcol + pw + 1, ucol = fcol + pw;
    tui_put(row, r.col, TUI_TITLE, r.w, "Controls");
    tui_put(row, pcol, TUI_DIM, pw, "planned");
    tui_put(row++, fcol, TUI_DIM, pw, "in force");
    for (int f = 0; f < VIEW_F_COUNT && row < end; f++) {
        if (f == VIEW_F_FROM && row + 1 < end)
            tui_put(row++, r.col, TUI_TITLE, r.w, "Sweep plan");
        int sel = f == c->sel;
        if (sel)
            tui_fill(row, r.col, r.w, TUI_SEL, ' ');
        tui_put(row, r.col, sel ? TUI_SEL : TUI_NORMAL, 9, fields[f].name);
        char val[72];
        if (sel && c->editing)
            snprintf(val, sizeof val, "%s_", c->edit);
        else
            plan_value(c, f, val, sizeof val);
        tui_put(row, pcol, sel ? TUI_SEL : TUI_NORMAL, pw, val);
        if (f <= VIEW_F_FREQ) {
            if (c->force_known)
                setpoint_value(&c->force, f, val, sizeof val);
            else
                snprintf(val, sizeof val, "--");
            char pv[72];
            plan_value(c, f, pv, sizeof pv);
            int differs = c->force_known && strcmp(pv, val) != 0;
            tui_put(row, fcol, sel ? TUI_SEL : differs ? TUI_DATA : TUI_NORMAL, pw, val);
        }
        if (fields[f].unit[0])
            tui_put(row, ucol, sel ? TUI_SEL : TUI_DIM, r.col + r.w - ucol, fields[f].unit);
        row++;
    }
    if (row < end)
        row++;
    if (row < end) {
        if (c->busy)
            tui_printf(row++, r.col, TUI_OK, r.w, "%s%s %d/%d steps", c->state ? c->state : "running",
                       c->held ? " (held)" : "", c->steps_done, c->steps_total);
        else
            tui_put(row++, r.col, TUI_DIM, r.w, c->state ? c->state : "idle");
    }
    if (row < end && c->busy && c->run_no > 0)
        tui_printf(row++, r.col, TUI_NORMAL, r.w, "run %d/%d  step %d/%d", c->run_no, c->runs_total, c->step_no,
                   c->steps_in_run);
    if (row < end && c->busy && c->step_freq_hz > 0)
        tui_printf(row++, r.col, TUI_NORMAL, r.w, "at %.2f Hz, %.0f s left", c->step_freq_hz, c->remaining_s);
    if (row < end)
        tui_put(row++, r.col, TUI_KEY, r.w,
                !c->busy  ? "s start sweep"
                : c->held ? "x stop  h resume"
                          : "x stop  h hold");
    if (c->refusal && row < end) /* the refusal must be read whole */
        row += view_wrap(row, r.col, r.w, end - row, TUI_ERR, c->refusal);
}

void view_status_draw(view_rect r, const view_status *s)
{
    if (r.w < 10 || r.h < 1)
        return;
    tui_fill(r.row, r.col, r.w, TUI_SEL, ' ');
    char buf[512];
    int col = r.col;
    snprintf(buf, sizeof buf, " %s %s ", s->link_up ? "LINK UP" : "LINK DOWN", s->port ? s->port : "-");
    col += tui_put(r.row, col, s->link_up ? TUI_SEL : TUI_ERR, r.col + r.w - col, buf);
    if (s->link_up)
        snprintf(buf, sizeof buf, "| %.0f S/s | crc %llu drop %llu | ", s->rate_hz, s->crc_errors, s->dropped);
    else /* nothing arrives: no rate to show */
        snprintf(buf, sizeof buf, "| -- S/s | crc %llu drop %llu | ", s->crc_errors, s->dropped);
    col += tui_put(r.row, col, (s->crc_errors || s->dropped) ? TUI_WARN : TUI_SEL, r.col + r.w - col, buf);
    if (s->store_open && s->session_id > 0)
        snprintf(buf, sizeof buf, "store: recording session %lld ", s->session_id);
    else if (s->store_open)
        snprintf(buf, sizeof buf, "store: open ");
    else
        snprintf(buf, sizeof buf, "store: none ");
    col += tui_put(r.row, col, s->store_open ? TUI_SEL : TUI_WARN, r.col + r.w - col, buf);
    if (s->paused)
        tui_put(r.row, col, TUI_WARN, r.col + r.w - col, "| scope paused ");
}
