/*
 * plot.h - a character-cell plot canvas: axes, ticks, lines, markers, error bars.
 *
 * The console draws every chart (scope, Bode, review, diagnosis) through this
 * module and nothing else.  It knows nothing of curses: a plot is a grid of
 * cells in caller memory, each holding either text or a 2x4 dot pattern, and
 * a colour role (an opaque small integer the caller chooses; ui/tui.h maps
 * roles to colours).  ui/tui.c blits the grid to the terminal; the tests read
 * it back as UTF-8 text.  So the geometry is testable without a terminal.
 *
 * Resolution.  Each cell holds 2 x 4 dots.  With Unicode the cell shows the
 * braille character U+2800 + bits, dot (col c, row r) having the bit
 *
 *          c=0   c=1
 *     r=0  0x01  0x08
 *     r=1  0x02  0x10
 *     r=2  0x04  0x20
 *     r=3  0x40  0x80
 *
 * (ISO/TR 11548-1).  In ASCII mode (no UTF-8 locale, or --ascii) the same dots
 * are kept and shown as one character per cell: dots in the upper half only
 * give '\'', in the lower half only '.', in both ':'.  Lines therefore keep the
 * same shape in both modes, at a coarser look.
 *
 * Axes.  A plot_axis maps data values to [0, 1] linearly or by log10 (log
 * axes refuse values <= 0: they map to NaN and are not drawn).  Ticks are
 * "nice" (1, 2, 5 x 10^k steps, Heckbert 1990) on linear axes and decades
 * (with 2 and 5 between when few decades show) on log axes.
 *
 * Coordinates.  Cells are (col, row) from the top-left of the plot.  The data
 * area is the rectangle inside the tick labels; dot coordinates (dx, dy) count
 * from its top-left, dy growing downwards.  Everything drawn is clipped to the
 * data area, so callers may pass any values, including NaN and infinities.
 *
 * Usage:
 *     plot_cell cells[80 * 20];
 *     plot p;
 *     plot_init(&p, cells, 80, 20, ascii);
 *     p.x = (plot_axis){1, 100, 1};             // log frequency, Hz
 *     plot_autoscale(&p.y, mag, n, 0);
 *     plot_frame(&p, "Hz", "N/mm", TUI_DIM);     // ticks, labels, data area
 *     plot_series(&p, f, mag, n, TUI_MODEL);     // roles: the console's (ui/tui.h)
 *     plot_errbar(&p, f0, m0 - s0, m0 + s0, TUI_DATA);
 *     plot_marker(&p, f0, m0, 'o', TUI_DATA);
 *     for each row: plot_row_utf8(&p, row, buf, sizeof buf);
 *
 * Pure and allocation-free; not thread-safe per plot.
 */
#ifndef ML_PLOT_H
#define ML_PLOT_H

#include <complex.h>
#include <stddef.h>
#include <stdint.h>

#include "ui/plot_axis.h"

#define PLOT_BRAILLE_BASE 0x2800u

typedef struct plot_cell {
    uint8_t dots; /* braille bit pattern (see above); 0 = none */
    uint8_t role; /* colour role of whatever is in the cell */
    char ch;      /* text or marker: printable ASCII, or a plot_glyph below
                       0x20; 0 = show the dots */
} plot_cell;

/* Frame and marker glyphs with a Unicode and an ASCII form. */
typedef enum plot_glyph {
    PLOT_G_NONE = 0,
    PLOT_G_VLINE,   /* │  | */
    PLOT_G_HLINE,   /* ─  - */
    PLOT_G_CORNER,  /* └  + */
    PLOT_G_TICK_B,  /* ┬  + (x tick on the axis line) */
    PLOT_G_TICK_L,  /* ┤  + (y tick on the axis line) */
    PLOT_G_BULLET,  /* ●  o (measured point) */
    PLOT_G_DIAMOND, /* ◆  x (second data set) */
    PLOT_G_COUNT
} plot_glyph;

/* plot.flags */
#define PLOT_HIDE_X 1u /* plot_frame: no x axis line or labels (stacked strips) */

typedef struct plot {
    int w, h;           /* size in cells */
    int ascii;          /* 1: show dots as ASCII (see above) */
    plot_cell *cell;    /* w*h cells, row-major, caller-owned */
    int ax, ay, aw, ah; /* data area in cells (set by plot_frame or plot_set_area) */
    plot_axis x, y;     /* the axes the drawing functions map through */
    unsigned flags;     /* PLOT_HIDE_X */
    int label_w;        /* plot_frame: y labels take at least this many cells
                               (aligns stacked charts); 0 = as wide as needed */
} plot;

/* --- canvas -------------------------------------------------------------- */

/* Attach w*h cells (w, h >= 1) and clear them; the data area starts as the
 * whole plot and both axes as [0, 1]. */
void plot_init(plot *p, plot_cell *cells, int w, int h, int ascii);

/* Blank every cell (keeps size, area and axes). */
void plot_clear(plot *p);

/* Set the data area explicitly (clamped to the plot). */
void plot_set_area(plot *p, int ax, int ay, int aw, int ah);

/* Lay out and draw the frame for the current axes: y tick labels on the
 * left, an axis line at the left and bottom of the data area, x tick labels
 * below it, ylabel (unit) above the y labels and xlabel at the right of the
 * x labels.  Sets the data area to what remains.  Either label may be NULL. */
void plot_frame(plot *p, const char *xlabel, const char *ylabel, int role);

/* Width the y tick labels of the current y axis need for a data area of ah
 * rows (what plot_frame would use), for aligning stacked charts. */
int plot_label_width(const plot *p, int ah);

/* Data-area dot coordinate of data value v along x / y (may be outside the
 * area; NaN when plot_axis_frac is). */
double plot_dot_x(const plot *p, double v);
double plot_dot_y(const plot *p, double v);

/* Set the dot (dx, dy) of the data area; ignored outside it. */
void plot_dot(plot *p, int dx, int dy, int role);

/* A straight line between two data points, clipped to the data area
 * (Liang-Barsky in dot space, so far-off points cost nothing). */
void plot_segment(plot *p, double x0, double y0, double x1, double y1, int role);

/* A polyline through (x[i], y[i]); non-finite points break the line. */
void plot_series(plot *p, const double *x, const double *y, size_t n, int role);

/* A vertical error bar from ylo to yhi at x (a dot line in one column). */
void plot_errbar(plot *p, double x, double ylo, double yhi, int role);

/* A marker (printable ASCII or a plot_glyph) at the cell holding data point
 * (x, y); ignored outside the data area.  Markers override dots in their
 * cell. */
void plot_marker(plot *p, double x, double y, char glyph, int role);

/* A vertical cursor line at data x (dots in every row of one column). */
void plot_vline(plot *p, double x, int role);

/* ASCII text at cell (col, row), clipped to the plot; returns the number of
 * cells written. */
int plot_text(plot *p, int col, int row, const char *s, int role);

/* --- phase ------------------------------------------------------------- */

/* The phase of h in degrees on the branch nearest ref_deg (within +-180 of
 * it): the one unwrapping rule of every chart.  A curve passes its previous
 * point's phase as ref (the first: 0, the principal value); a measured
 * point passes the curve's phase at its frequency, so a point and the curve
 * through it are never drawn 360 degrees apart.  NAN for a non-finite h. */
double plot_phase_deg(double complex h, double ref_deg);

/* --- reading back -------------------------------------------------------- */

/* The UTF-8 form of cell (col, row) in out (>= 4 bytes + NUL); returns the
 * cell's role.  A blank cell gives " ". */
int plot_cell_utf8(const plot *p, int col, int row, char out[5]);

/* The character that ASCII mode shows for dot pattern bits (' ' for 0). */
char plot_ascii_dots(uint8_t bits);

/* Row `row` as UTF-8 text (w cells, trailing blanks kept) into buf; returns
 * the bytes written (excluding NUL), truncated to fit cap. */
size_t plot_row_utf8(const plot *p, int row, char *buf, size_t cap);

#endif
