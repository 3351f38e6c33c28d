/*
 * view_status.c - the controls panel and the status line.
 *
 * The controls show what is in effect on the rig (not what was typed): an
 * edit is only a proposal until the shell accepted it, and a refusal by an
 * interlock stays on screen, in the error role, until the next accepted
 * change.
 */
#include <stdio.h>
#include <string.h>

#include "ui/tui.h"
#include "ui/views.h"

static const struct {
    const char *name, *unit;
} fields[VIEW_F_COUNT] = {
    [VIEW_F_TEST] = {"Test", ""},         [VIEW_F_BIAS] = {"Bias", "A"},
    [VIEW_F_OSC] = {"Osc amp", "A"},      [VIEW_F_AMP] = {"Shaker amp", "mm"},
    [VIEW_F_FREQ] = {"Frequency", "Hz"},  [VIEW_F_FROM] = {"Sweep from", "Hz"},
    [VIEW_F_TO] = {"Sweep to", "Hz"},     [VIEW_F_POINTS] = {"Points", ""},
    [VIEW_F_SPACING] = {"Spacing", ""},
};

const char *view_field_name(view_field f) { return f < VIEW_F_COUNT ? fields[f].name : "?"; }
const char *view_field_unit(view_field f) { return f < VIEW_F_COUNT ? fields[f].unit : ""; }

static void field_value(const view_controls *c, int f, char *buf, size_t len)
{
    switch (f) {
    case VIEW_F_TEST: snprintf(buf, len, "%s", mount_test_name(c->test)); break;
    case VIEW_F_BIAS: snprintf(buf, len, "%.3f", c->bias_a); break;
    case VIEW_F_OSC: snprintf(buf, len, "%.3f", c->osc_a); break;
    case VIEW_F_AMP: snprintf(buf, len, "%.3f", c->amp_mm); break;
    case VIEW_F_FREQ: snprintf(buf, len, "%.2f", c->freq_hz); break;
    case VIEW_F_FROM: snprintf(buf, len, "%.2f", c->from_hz); break;
    case VIEW_F_TO: snprintf(buf, len, "%.2f", c->to_hz); break;
    case VIEW_F_POINTS: snprintf(buf, len, "%d", c->points); break;
    case VIEW_F_SPACING: snprintf(buf, len, "%s", c->log_spacing ? "log" : "lin"); break;
    default: buf[0] = 0;
    }
}

void view_controls_draw(view_rect r, const view_controls *c)
{
    if (r.w < 16 || r.h < 3)
        return;
    int row = r.row, end = r.row + r.h;
    tui_put(row++, r.col, TUI_TITLE, r.w, "Controls");
    int vcol = r.col + 11;
    for (int f = 0; f < VIEW_F_COUNT && row < end; f++) {
        if (f == VIEW_F_FROM && row + 1 < end)
            tui_put(row++, r.col, TUI_TITLE, r.w, "Sweep plan");
        int sel = f == c->sel;
        if (sel)
            tui_fill(row, r.col, r.w, TUI_SEL, ' ');
        tui_put(row, r.col, sel ? TUI_SEL : TUI_NORMAL, 11, fields[f].name);
        char val[72];
        if (sel && c->editing)
            snprintf(val, sizeof val, "%s_", c->edit);
        else
            field_value(c, f, val, sizeof val);
        int n = tui_put(row, vcol, sel ? TUI_SEL : TUI_NORMAL, r.col + r.w - vcol, val);
        if (fields[f].unit[0])
            tui_put(row, vcol + n + 1, sel ? TUI_SEL : TUI_DIM, r.col + r.w - vcol - n - 1,
                    fields[f].unit);
        row++;
    }
    if (row < end) {
        row++;
    }
    if (row < end) {
        if (c->busy)
            tui_printf(row++, r.col, TUI_OK, r.w, "%s %d/%d", c->state ? c->state : "running",
                       c->steps_done, c->steps_total);
        else
            tui_put(row++, r.col, TUI_DIM, r.w, c->state ? c->state : "idle");
    }
    if (row < end && c->busy && c->step_freq_hz > 0)
        tui_printf(row++, r.col, TUI_NORMAL, r.w, "at %.2f Hz, %.0f s left", c->step_freq_hz,
                   c->remaining_s);
    if (row < end)
        tui_put(row++, r.col, TUI_KEY, r.w, c->busy ? "x stop  h hold" : "s start sweep");
    if (c->refusal && row < end) {
        /* Wrap the refusal at blanks over the remaining rows: it must be read whole. */
        const char *s = c->refusal;
        while (*s && row < end) {
            int len = (int)strlen(s), n = len < r.w ? len : r.w;
            if (n < len) {
                int b = n;
                while (b > 0 && s[b] != ' ')
                    b--;
                if (b > 0)
                    n = b;
            }
            char line[256];
            snprintf(line, sizeof line, "%.*s", n, s);
            tui_put(row++, r.col, TUI_ERR, r.w, line);
            s += n;
            while (*s == ' ')
                s++;
        }
    }
}

void view_status_draw(view_rect r, const view_status *s)
{
    if (r.w < 10 || r.h < 1)
        return;
    tui_fill(r.row, r.col, r.w, TUI_SEL, ' ');
    char buf[512];
    int col = r.col;
    snprintf(buf, sizeof buf, " %s %s ", s->link_up ? "LINK UP" : "LINK DOWN",
             s->port ? s->port : "-");
    col += tui_put(r.row, col, s->link_up ? TUI_SEL : TUI_ERR, r.col + r.w - col, buf);
    snprintf(buf, sizeof buf, "| %.0f S/s | crc %llu drop %llu | ", s->rate_hz, s->crc_errors,
             s->dropped);
    col += tui_put(r.row, col, (s->crc_errors || s->dropped) ? TUI_WARN : TUI_SEL,
                   r.col + r.w - col, buf);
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
