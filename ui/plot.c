/*
 * plot.c - the character-cell plot canvas of plot.h.
 *
 * Serves the console's redraw path: a full scope or Bode chart is a few
 * thousand cells and a few thousand dots, redrawn at most 30 times a second,
 * so the code favours plain loops over caches.  All drawing is clipped here,
 * once, so views never check bounds.
 */
#include "ui/plot.h"

#include <complex.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

/* Unicode and ASCII forms of each plot_glyph. */
static const struct {
    const char *utf8;
    char ascii;
} glyphs[PLOT_G_COUNT] = {
    [PLOT_G_NONE] = {" ", ' '},
    [PLOT_G_VLINE] = {"\xe2\x94\x82", '|'},
    [PLOT_G_HLINE] = {"\xe2\x94\x80", '-'},
    [PLOT_G_CORNER] = {"\xe2\x94\x94", '+'},
    [PLOT_G_TICK_B] = {"\xe2\x94\xac", '+'},
    [PLOT_G_TICK_L] = {"\xe2\x94\xa4", '+'},
    [PLOT_G_BULLET] = {"\xe2\x97\x8f", 'o'},
    [PLOT_G_DIAMOND] = {"\xe2\x97\x86", 'x'},
};

/* Bit of dot (c, r) in a braille cell, ISO/TR 11548-1. */
static const uint8_t dot_bit[4][2] = {{0x01, 0x08}, {0x02, 0x10}, {0x04, 0x20}, {0x40, 0x80}};

/* --- canvas -------------------------------------------------------------- */

void plot_init(plot *p, plot_cell *cells, int w, int h, int ascii)
{
    p->w = w < 1 ? 1 : w;
    p->h = h < 1 ? 1 : h;
    p->ascii = ascii;
    p->cell = cells;
    p->ax = p->ay = 0;
    p->aw = p->w;
    p->ah = p->h;
    p->x = (plot_axis){0, 1, 0};
    p->y = (plot_axis){0, 1, 0};
    p->flags = 0;
    p->label_w = 0;
    plot_clear(p);
}

void plot_clear(plot *p) { memset(p->cell, 0, sizeof *p->cell * (size_t)p->w * (size_t)p->h); }

void plot_set_area(plot *p, int ax, int ay, int aw, int ah)
{
    if (ax < 0)
        ax = 0;
    if (ay < 0)
        ay = 0;
    if (ax > p->w - 1)
        ax = p->w - 1;
    if (ay > p->h - 1)
        ay = p->h - 1;
    if (aw > p->w - ax)
        aw = p->w - ax;
    if (ah > p->h - ay)
        ah = p->h - ay;
    p->ax = ax;
    p->ay = ay;
    p->aw = aw < 1 ? 1 : aw;
    p->ah = ah < 1 ? 1 : ah;
}

static plot_cell *cell_at(plot *p, int col, int row)
{
    if (col < 0 || row < 0 || col >= p->w || row >= p->h)
        return NULL;
    return &p->cell[(size_t)row * (size_t)p->w + (size_t)col];
}

static void put_ch(plot *p, int col, int row, char ch, int role)
{
    plot_cell *c = cell_at(p, col, row);
    if (c) {
        c->ch = ch;
        c->role = (uint8_t)role;
    }
}

int plot_text(plot *p, int col, int row, const char *s, int role)
{
    int n = 0;
    for (; s && *s; s++, col++) {
        if (col < 0)
            continue;
        if (col >= p->w || row < 0 || row >= p->h)
            break;
        char ch = (unsigned char)*s >= 0x20 && (unsigned char)*s < 0x7f ? *s : '?';
        put_ch(p, col, row, ch, role);
        n++;
    }
    return n;
}

double plot_dot_x(const plot *p, double v) { return plot_axis_frac(&p->x, v) * (p->aw * 2 - 1); }

double plot_dot_y(const plot *p, double v) { return (1 - plot_axis_frac(&p->y, v)) * (p->ah * 4 - 1); }

void plot_dot(plot *p, int dx, int dy, int role)
{
    if (dx < 0 || dy < 0 || dx >= p->aw * 2 || dy >= p->ah * 4)
        return;
    plot_cell *c = cell_at(p, p->ax + dx / 2, p->ay + dy / 4);
    if (!c)
        return;
    c->dots |= dot_bit[dy % 4][dx % 2];
    if (!c->ch)
        c->role = (uint8_t)role;
}

/* Liang-Barsky: clip the segment to [0,xmax]x[0,ymax]; 0 if nothing is left. */
static int clip(double *x0, double *y0, double *x1, double *y1, double xmax, double ymax)
{
    double t0 = 0, t1 = 1, dx = *x1 - *x0, dy = *y1 - *y0;
    double pp[4] = {-dx, dx, -dy, dy}, qq[4] = {*x0, xmax - *x0, *y0, ymax - *y0};
    for (int i = 0; i < 4; i++) {
        if (pp[i] == 0) {
            if (qq[i] < 0)
                return 0;
            continue;
        }
        double r = qq[i] / pp[i];
        if (pp[i] < 0) {
            if (r > t1)
                return 0;
            if (r > t0)
                t0 = r;
        } else {
            if (r < t0)
                return 0;
            if (r < t1)
                t1 = r;
        }
    }
    double ox = *x0, oy = *y0;
    *x0 = ox + t0 * dx;
    *y0 = oy + t0 * dy;
    *x1 = ox + t1 * dx;
    *y1 = oy + t1 * dy;
    return 1;
}

static void dot_line(plot *p, double fx0, double fy0, double fx1, double fy1, int role)
{
    if (!isfinite(fx0) || !isfinite(fy0) || !isfinite(fx1) || !isfinite(fy1))
        return;
    /* Dots are centred on integers: the area spans [-0.5, n-0.5]. */
    fx0 += 0.5, fy0 += 0.5, fx1 += 0.5, fy1 += 0.5;
    if (!clip(&fx0, &fy0, &fx1, &fy1, p->aw * 2 - 1e-9, p->ah * 4 - 1e-9))
        return;
    int x0 = (int)floor(fx0), y0 = (int)floor(fy0), x1 = (int)floor(fx1), y1 = (int)floor(fy1);
    int dx = x1 > x0 ? x1 - x0 : x0 - x1, sx = x0 < x1 ? 1 : -1;
    int dy = y1 > y0 ? y0 - y1 : y1 - y0, sy = y0 < y1 ? 1 : -1;
    int err = dx + dy;
    for (;;) {
        plot_dot(p, x0, y0, role);
        if (x0 == x1 && y0 == y1)
            break;
        int e2 = 2 * err;
        if (e2 >= dy) {
            err += dy;
            x0 += sx;
        }
        if (e2 <= dx) {
            err += dx;
            y0 += sy;
        }
    }
}

void plot_segment(plot *p, double x0, double y0, double x1, double y1, int role)
{
    dot_line(p, plot_dot_x(p, x0), plot_dot_y(p, y0), plot_dot_x(p, x1), plot_dot_y(p, y1), role);
}

void plot_series(plot *p, const double *x, const double *y, size_t n, int role)
{
    double px = NAN, py = NAN;
    for (size_t i = 0; i < n; i++) {
        double dx = plot_dot_x(p, x[i]), dy = plot_dot_y(p, y[i]);
        if (isfinite(dx) && isfinite(dy)) {
            if (isfinite(px))
                dot_line(p, px, py, dx, dy, role);
            else
                dot_line(p, dx, dy, dx, dy, role);
        }
        px = dx;
        py = dy;
    }
}

void plot_errbar(plot *p, double x, double ylo, double yhi, int role)
{
    double dx = plot_dot_x(p, x), d0 = plot_dot_y(p, ylo), d1 = plot_dot_y(p, yhi);
    dot_line(p, dx, d0, dx, d1, role);
}

void plot_marker(plot *p, double x, double y, char glyph, int role)
{
    double dx = plot_dot_x(p, x) + 0.5, dy = plot_dot_y(p, y) + 0.5;
    if (!(dx >= 0 && dy >= 0 && dx < p->aw * 2 && dy < p->ah * 4))
        return;
    put_ch(p, p->ax + (int)dx / 2, p->ay + (int)dy / 4, glyph, role);
}

void plot_vline(plot *p, double x, int role)
{
    double dx = plot_dot_x(p, x);
    dot_line(p, dx, 0, dx, p->ah * 4 - 1, role);
}

/* The y ticks plot_frame uses for ah rows, their labels, and the widest. */
static int y_labels(const plot *p, int ah, double *yt, char lab[][16], int *ny)
{
    int want = ah / 2 + 1;
    *ny = plot_ticks(&p->y, want > 6 ? 6 : want, yt, PLOT_MAX_TICKS);
    double ystep = (!p->y.log && *ny > 1) ? yt[1] - yt[0] : 0;
    int lw = 1;
    for (int i = 0; i < *ny; i++) {
        plot_tick_label(yt[i], ystep, lab[i], 16);
        int l = (int)strlen(lab[i]);
        if (l > lw)
            lw = l;
    }
    return lw;
}

int plot_label_width(const plot *p, int ah)
{
    double yt[PLOT_MAX_TICKS];
    char lab[PLOT_MAX_TICKS][16];
    int ny;
    return y_labels(p, ah, yt, lab, &ny);
}

void plot_frame(plot *p, const char *xlabel, const char *ylabel, int role)
{
    int top = ylabel ? 1 : 0, bottom = (p->flags & PLOT_HIDE_X) ? 0 : 2;
    int ah = p->h - top - bottom;
    if (ah < 1)
        ah = 1;
    double yt[PLOT_MAX_TICKS], xt[PLOT_MAX_TICKS];
    char lab[PLOT_MAX_TICKS][16];
    int ny;
    int lw = y_labels(p, ah, yt, lab, &ny);
    if (lw < p->label_w)
        lw = p->label_w;
    if (lw > p->w / 3)
        lw = p->w / 3;
    plot_set_area(p, lw + 1, top, p->w - lw - 1, ah);
    if (ylabel)
        plot_text(p, 0, 0, ylabel, role);
    /* y axis with labels; a label is skipped when its row is taken. */
    for (int r = 0; r < p->ah; r++)
        put_ch(p, lw, p->ay + r, PLOT_G_VLINE, role);
    int last_row = -1;
    for (int i = ny - 1; i >= 0; i--) {
        int row = p->ay + (int)floor((plot_dot_y(p, yt[i]) + 0.5) / 4);
        if (row < p->ay || row >= p->ay + p->ah || row == last_row)
            continue;
        last_row = row;
        int l = (int)strlen(lab[i]);
        plot_text(p, lw - (l > lw ? lw : l), row, lab[i], role);
        put_ch(p, lw, row, PLOT_G_TICK_L, role);
    }
    if (bottom == 0)
        return;
    int arow = p->ay + p->ah, lrow = arow + 1;
    put_ch(p, lw, arow, PLOT_G_CORNER, role);
    for (int c = 0; c < p->aw; c++)
        put_ch(p, p->ax + c, arow, PLOT_G_HLINE, role);
    int xl = xlabel ? (int)strlen(xlabel) : 0, xend = p->w;
    if (xl > 0 && xl < p->aw / 2) {
        plot_text(p, p->w - xl, lrow, xlabel, role);
        xend = p->w - xl - 1;
    }
    int want_x = p->aw / 9;
    int nx = plot_ticks(&p->x, want_x < 2 ? 2 : want_x > 10 ? 10 : want_x, xt, PLOT_MAX_TICKS);
    double xstep = (!p->x.log && nx > 1) ? xt[1] - xt[0] : 0;
    int free_from = 0;
    for (int i = 0; i < nx; i++) {
        int col = p->ax + (int)floor((plot_dot_x(p, xt[i]) + 0.5) / 2);
        if (col < p->ax || col >= p->ax + p->aw)
            continue;
        put_ch(p, col, arow, PLOT_G_TICK_B, role);
        char l[16];
        plot_tick_label(xt[i], xstep, l, sizeof l);
        int len = (int)strlen(l), start = col - len / 2;
        if (start < 0)
            start = 0;
        if (start + len > xend)
            start = xend - len; /* the last label slides left of the unit */
        if (start < free_from)
            continue;
        plot_text(p, start, lrow, l, role);
        free_from = start + len + 1;
    }
}

/* --- reading back -------------------------------------------------------- */

char plot_ascii_dots(uint8_t bits)
{
    int up = (bits & 0x1b) != 0, low = (bits & 0xe4) != 0;
    return up && low ? ':' : up ? '\'' : low ? '.' : ' ';
}

int plot_cell_utf8(const plot *p, int col, int row, char out[5])
{
    out[0] = ' ';
    out[1] = 0;
    if (col < 0 || row < 0 || col >= p->w || row >= p->h)
        return 0;
    const plot_cell *c = &p->cell[(size_t)row * (size_t)p->w + (size_t)col];
    if (c->ch) {
        if ((unsigned char)c->ch < PLOT_G_COUNT) {
            if (p->ascii)
                out[0] = glyphs[(int)c->ch].ascii;
            else
                snprintf(out, 5, "%s", glyphs[(int)c->ch].utf8);
        } else {
            out[0] = c->ch;
        }
    } else if (c->dots) {
        if (p->ascii) {
            out[0] = plot_ascii_dots(c->dots);
        } else {
            unsigned cp = PLOT_BRAILLE_BASE + c->dots;
            out[0] = (char)(0xe0 | (cp >> 12));
            out[1] = (char)(0x80 | ((cp >> 6) & 0x3f));
            out[2] = (char)(0x80 | (cp & 0x3f));
            out[3] = 0;
        }
    }
    return c->role;
}

size_t plot_row_utf8(const plot *p, int row, char *buf, size_t cap)
{
    size_t n = 0;
    if (cap == 0)
        return 0;
    for (int col = 0; col < p->w; col++) {
        char u[5];
        plot_cell_utf8(p, col, row, u);
        size_t l = strlen(u);
        if (n + l + 1 > cap)
            break;
        memcpy(buf + n, u, l);
        n += l;
    }
    buf[n] = 0;
    return n;
}

double plot_phase_deg(double complex h, double ref_deg)
{
    double ph = carg(h) * (180.0 / M_PI);
    if (!isfinite(ph) || !isfinite(creal(h)) || !isfinite(cimag(h)))
        return NAN;
    if (!isfinite(ref_deg))
        return ph;
    return ph + 360.0 * round((ref_deg - ph) / 360.0);
}
