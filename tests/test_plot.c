/*
 * test_plot.c - the plot canvas's geometry (ui/plot.h): axis mapping (linear
 * and log), nice numbers and ticks, tick labels, autoscale, braille dot
 * packing (U+2800 + ISO/TR 11548-1 bits), line clipping, error bars,
 * markers, the frame layout and the ASCII fallback.  Everything is checked
 * against hand-computed cells: the plot is a grid in memory, no terminal.
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "ui/plot.h"
#include "ui/views.h"

#define EPS 1e-12

static plot_cell cells[200 * 60];

/* Count set dots in the whole plot. */
static int count_dots(const plot *p)
{
    int n = 0;
    for (int i = 0; i < p->w * p->h; i++)
        n += __builtin_popcount(p->cell[i].dots);
    return n;
}

static int dot_set(const plot *p, int dx, int dy)
{
    static const uint8_t bit[4][2] = {{0x01, 0x08}, {0x02, 0x10}, {0x04, 0x20}, {0x40, 0x80}};
    const plot_cell *c = &p->cell[(p->ay + dy / 4) * p->w + p->ax + dx / 2];
    return (c->dots & bit[dy % 4][dx % 2]) != 0;
}

/* Linear axis: the ends map to 0 and 1, the middle to 1/2, outside beyond. */
static void test_axis_linear(void **st)
{
    (void)st;
    plot_axis a = {-2, 8, 0};
    assert_true(fabs(plot_axis_frac(&a, -2) - 0) < EPS);
    assert_true(fabs(plot_axis_frac(&a, 3) - 0.5) < EPS);
    assert_true(fabs(plot_axis_frac(&a, 8) - 1) < EPS);
    assert_true(fabs(plot_axis_frac(&a, 18) - 2) < EPS);
    assert_true(fabs(plot_axis_value(&a, 0.25) - 0.5) < EPS);
    assert_true(isnan(plot_axis_frac(&a, NAN)));
    assert_true(isnan(plot_axis_frac(&a, INFINITY)));
    plot_axis deg = {1, 1, 0};
    assert_true(isnan(plot_axis_frac(&deg, 1)));
}

/* Log axis: decades are equally spaced; zero and negatives are refused. */
static void test_axis_log(void **st)
{
    (void)st;
    plot_axis a = {1, 1000, 1};
    assert_true(fabs(plot_axis_frac(&a, 10) - 1.0 / 3) < EPS);
    assert_true(fabs(plot_axis_frac(&a, 100) - 2.0 / 3) < EPS);
    assert_true(fabs(plot_axis_frac(&a, sqrt(10)) - 1.0 / 6) < EPS);
    assert_true(isnan(plot_axis_frac(&a, 0)));
    assert_true(isnan(plot_axis_frac(&a, -5)));
    assert_true(fabs(plot_axis_value(&a, 0.5) - sqrt(1000)) < 1e-9);
    plot_axis bad = {0, 10, 1};
    assert_true(isnan(plot_axis_frac(&bad, 1)));
}

/* Heckbert's nice numbers, nearest and ceiling forms. */
static void test_nice_num(void **st)
{
    (void)st;
    assert_true(fabs(plot_nice_num(0.37, 1) - 0.5) < EPS);
    assert_true(fabs(plot_nice_num(1.2, 1) - 1) < EPS);
    assert_true(fabs(plot_nice_num(2.9, 1) - 2) < EPS);
    assert_true(fabs(plot_nice_num(7.5, 1) - 10) < EPS);
    assert_true(fabs(plot_nice_num(1.2, 0) - 2) < EPS);
    assert_true(fabs(plot_nice_num(2.0, 0) - 2) < EPS);
    assert_true(fabs(plot_nice_num(5.1, 0) - 10) < EPS);
    assert_true(fabs(plot_nice_num(3.2e-4, 1) - 5e-4) < 1e-16);
    assert_true(fabs(plot_nice_num(0, 1) - 1) < EPS); /* defined, not a crash */
}

/* Linear ticks: multiples of a nice step inside the range, exact zero. */
static void test_ticks_linear(void **st)
{
    (void)st;
    double t[PLOT_MAX_TICKS];
    plot_axis a = {0, 10, 0};
    int n = plot_ticks(&a, 6, t, PLOT_MAX_TICKS);
    assert_int_equal(n, 6);
    for (int i = 0; i < n; i++)
        assert_true(fabs(t[i] - 2.0 * i) < 1e-9);
    plot_axis b = {-1.3, 2.7, 0};
    n = plot_ticks(&b, 5, t, PLOT_MAX_TICKS);
    assert_int_equal(n, 4);
    assert_true(fabs(t[0] + 1) < 1e-12);
    assert_true(t[1] == 0.0); /* exactly zero, not 1e-17 */
    assert_true(fabs(t[3] - 2) < 1e-12);
    /* A range of 0.1..0.3 at 3 ticks: step 0.1. */
    plot_axis c = {0.1, 0.3, 0};
    n = plot_ticks(&c, 3, t, PLOT_MAX_TICKS);
    assert_int_equal(n, 3);
    assert_true(fabs(t[2] - 0.3) < 1e-12);
    /* cap is honoured; a degenerate axis has no ticks. */
    assert_int_equal(plot_ticks(&a, 6, t, 2), 2);
    plot_axis d = {3, 3, 0};
    assert_int_equal(plot_ticks(&d, 6, t, PLOT_MAX_TICKS), 0);
}

/* Log ticks: decades; 1-2-5 within less than three decades; thinned decades
 * when many; linear fallback inside one decade. */
static void test_ticks_log(void **st)
{
    (void)st;
    double t[PLOT_MAX_TICKS];
    plot_axis a = {1, 1000, 1};
    int n = plot_ticks(&a, 6, t, PLOT_MAX_TICKS);
    assert_int_equal(n, 4);
    assert_true(fabs(t[0] - 1) < 1e-12 && fabs(t[3] - 1000) < 1e-9);
    plot_axis b = {10, 200, 1};
    n = plot_ticks(&b, 6, t, PLOT_MAX_TICKS);
    assert_int_equal(n, 5);
    const double want[] = {10, 20, 50, 100, 200};
    for (int i = 0; i < 5; i++)
        assert_true(fabs(t[i] - want[i]) < 1e-9);
    plot_axis c = {1e-3, 1e9, 1}; /* 12 decades, room for 4 ticks */
    n = plot_ticks(&c, 4, t, PLOT_MAX_TICKS);
    assert_true(n >= 3 && n <= 6);
    for (int i = 1; i < n; i++)
        assert_true(t[i] > t[i - 1]);
    plot_axis d = {22, 38, 1}; /* no 1-2-5 inside */
    n = plot_ticks(&d, 4, t, PLOT_MAX_TICKS);
    assert_true(n >= 2);
    assert_true(t[0] >= 22 && t[n - 1] <= 38);
}

static void label_is(double v, double step, const char *want)
{
    char buf[16];
    plot_tick_label(v, step, buf, sizeof buf);
    if (strcmp(buf, want) != 0)
        fail_msg("label(%g, %g) = '%s', want '%s'", v, step, buf, want);
}

/* Tick labels: digits from the step, SI suffixes for large and small. */
static void test_tick_labels(void **st)
{
    (void)st;
    label_is(0, 1, "0");
    label_is(1e-17, 0.5, "0");
    label_is(2.5, 0.5, "2.5");
    label_is(-2.5, 0.5, "-2.5");
    label_is(0.25, 0.05, "0.25");
    label_is(100, 20, "100");
    label_is(1500, 500, "1500");
    label_is(15000, 5000, "15k");
    label_is(2.5e6, 5e5, "2.5M");
    label_is(0.005, 0.001, "5m");
    label_is(2e-5, 1e-5, "20u");
    label_is(1000, 0, "1000");
    label_is(0.5, 0, "0.5");
    label_is(NAN, 1, "?");
    char buf[16];
    plot_tick_label(-1.234567e22, 1e21, buf, sizeof buf);
    assert_true(strlen(buf) <= 7);
}

/* Autoscale covers the data with nice ends; log keeps positives only. */
static void test_autoscale(void **st)
{
    (void)st;
    plot_axis a;
    double v[] = {0.3, NAN, 9.7, 4};
    plot_autoscale(&a, v, 4, 0);
    assert_true(a.lo <= 0.3 && a.hi >= 9.7);
    assert_true(a.lo >= -2 && a.hi <= 12);
    assert_true(fabs(a.lo / 2 - round(a.lo / 2)) < 1e-9); /* multiple of step 2 */
    double w[] = {3, 300, -1, 0};
    plot_autoscale(&a, w, 4, 1);
    assert_int_equal(a.log, 1);
    assert_true(fabs(a.lo - 2) < 1e-9 && fabs(a.hi - 500) < 1e-9);
    plot_autoscale(&a, v, 0, 0);
    assert_true(a.lo == -1 && a.hi == 1);
    double c[] = {5, 5, 5};
    plot_autoscale(&a, c, 3, 0);
    assert_true(a.lo < 5 && a.hi > 5);
    plot_axis_include(&a, -100, 3);
    assert_true(a.lo == -100 && a.hi > 5);
}

/* Braille packing: each dot of a cell sets its ISO/TR 11548-1 bit, and the
 * cell reads back as U+2800 + bits in UTF-8. */
static void test_braille_bits(void **st)
{
    (void)st;
    plot p;
    plot_init(&p, cells, 1, 1, 0);
    static const uint8_t bit[4][2] = {{0x01, 0x08}, {0x02, 0x10}, {0x04, 0x20}, {0x40, 0x80}};
    for (int r = 0; r < 4; r++)
        for (int c = 0; c < 2; c++) {
            plot_clear(&p);
            plot_dot(&p, c, r, 3);
            assert_int_equal(p.cell[0].dots, bit[r][c]);
            char u[5];
            assert_int_equal(plot_cell_utf8(&p, 0, 0, u), 3);
            unsigned cp = PLOT_BRAILLE_BASE + bit[r][c];
            assert_int_equal((unsigned char)u[0], 0xe2);
            assert_int_equal((unsigned char)u[1], 0x80 | ((cp >> 6) & 0x3f));
            assert_int_equal((unsigned char)u[2], 0x80 | (cp & 0x3f));
            assert_int_equal(u[3], 0);
        }
    plot_clear(&p);
    for (int r = 0; r < 4; r++)
        for (int c = 0; c < 2; c++)
            plot_dot(&p, c, r, 1);
    char u[5];
    plot_cell_utf8(&p, 0, 0, u);
    assert_string_equal(u, "\xe2\xa3\xbf"); /* U+28FF, all eight */
    plot_clear(&p);
    plot_cell_utf8(&p, 0, 0, u);
    assert_string_equal(u, " "); /* empty cell is a space, not U+2800 */
}

/* ASCII fallback: upper half ', lower half ., both :. */
static void test_ascii_dots(void **st)
{
    (void)st;
    assert_int_equal(plot_ascii_dots(0), ' ');
    assert_int_equal(plot_ascii_dots(0x01), '\'');
    assert_int_equal(plot_ascii_dots(0x10), '\'');
    assert_int_equal(plot_ascii_dots(0x04), '.');
    assert_int_equal(plot_ascii_dots(0x80), '.');
    assert_int_equal(plot_ascii_dots(0x41), ':');
    plot p;
    plot_init(&p, cells, 4, 2, 1);
    plot_dot(&p, 0, 0, 0);
    plot_dot(&p, 3, 7, 0);
    char row[64];
    plot_row_utf8(&p, 0, row, sizeof row);
    assert_string_equal(row, "'   ");
    plot_row_utf8(&p, 1, row, sizeof row);
    assert_string_equal(row, " .  ");
}

/* Lines: a horizontal line at the middle value sets exactly one dot per
 * column; the diagonal hits both corners and one dot per column. */
static void test_lines(void **st)
{
    (void)st;
    plot p;
    plot_init(&p, cells, 10, 5, 0);
    p.x = (plot_axis){0, 19, 0};
    p.y = (plot_axis){0, 19, 0};
    plot_segment(&p, 0, 19, 19, 19, 1); /* the top edge */
    assert_int_equal(count_dots(&p), 20);
    for (int x = 0; x < 20; x++)
        assert_true(dot_set(&p, x, 0));
    plot_clear(&p);
    plot_segment(&p, 0, 0, 19, 19, 1);
    assert_true(dot_set(&p, 0, 19) && dot_set(&p, 19, 0));
    assert_int_equal(count_dots(&p), 20);
    /* A series through three points equals its two segments. */
    plot_clear(&p);
    double xs[] = {0, 10, 19}, ys[] = {0, 19, 0};
    plot_series(&p, xs, ys, 3, 1);
    int n = count_dots(&p);
    assert_true(n >= 20 && n <= 40);
    assert_true(dot_set(&p, 10, 0));
}

/* Clipping: segments crossing or far outside the area set only dots inside,
 * never touch cells outside the data area, and huge or NaN coordinates
 * neither hang nor draw. */
static void test_clipping(void **st)
{
    (void)st;
    plot p;
    plot_init(&p, cells, 12, 6, 0);
    plot_set_area(&p, 2, 1, 8, 4); /* 16 x 16 dots */
    p.x = (plot_axis){0, 15, 0};
    p.y = (plot_axis){0, 15, 0};
    plot_segment(&p, -100, 7.5, 100, 7.5, 1); /* crosses the whole width */
    assert_int_equal(count_dots(&p), 16);
    plot_segment(&p, -1e6, -1e6, 1e6, 1e6, 1); /* the diagonal, clipped */
    assert_true(count_dots(&p) >= 16 + 15);
    for (int d = 0; d < 16; d++)
        assert_true(dot_set(&p, d, 15 - d));
    plot_segment(&p, -1e300, -1e300, 1e300, 1e300, 1); /* garbage: no hang */
    plot_clear(&p);
    int before = count_dots(&p);
    plot_segment(&p, 20, 20, 30, 40, 1); /* wholly outside */
    plot_segment(&p, NAN, 1, 5, 5, 1);
    plot_segment(&p, 1, INFINITY, 5, 5, 1);
    assert_int_equal(count_dots(&p), before);
    for (int r = 0; r < p.h; r++)
        for (int c = 0; c < p.w; c++)
            if (c < 2 || c >= 10 || r < 1 || r >= 5)
                assert_int_equal(p.cell[r * p.w + c].dots, 0);
    /* Log axis: a point at 0 breaks the series rather than drawing to -inf. */
    plot_clear(&p);
    p.x = (plot_axis){1, 100, 1};
    double xs[] = {1, 0, 100}, ys[] = {5, 5, 5};
    plot_series(&p, xs, ys, 3, 1);
    assert_int_equal(count_dots(&p), 2); /* two isolated points */
}

/* Error bars span ylo..yhi in one dot column; markers land in the cell of
 * their point and override the dots; a log x axis puts decade 10 of 1..100
 * in the middle column. */
static void test_errbar_marker_log(void **st)
{
    (void)st;
    plot p;
    plot_init(&p, cells, 11, 5, 1);
    p.x = (plot_axis){1, 100, 1};
    p.y = (plot_axis){0, 19, 0};
    plot_errbar(&p, 10, 4, 15, 2);
    int dx = (int)floor(plot_dot_x(&p, 10) + 0.5);
    assert_int_equal(dx, 11); /* (2*11-1)/2 = 10.5 rounds up: cell 5 of 0..10 */
    for (int y = 0; y < 20; y++)
        assert_int_equal(dot_set(&p, dx, y), y >= 4 && y <= 15);
    plot_marker(&p, 10, 9.5, PLOT_G_BULLET, 5);
    char u[5];
    int role = plot_cell_utf8(&p, 5, 2, u);
    assert_string_equal(u, "o");
    assert_int_equal(role, 5);
    p.ascii = 0;
    plot_cell_utf8(&p, 5, 2, u);
    assert_string_equal(u, "\xe2\x97\x8f");
    plot_marker(&p, 1000, 5, 'x', 5); /* outside: ignored */
    plot_marker(&p, NAN, 5, 'x', 5);
    int marks = 0;
    for (int i = 0; i < p.w * p.h; i++)
        marks += p.cell[i].ch != 0;
    assert_int_equal(marks, 1);
}

/* The frame: y labels right-aligned left of a vertical axis, an axis line
 * with ticks and x labels below, the unit on top, the data area in between. */
static void test_frame_layout(void **st)
{
    (void)st;
    plot p;
    plot_init(&p, cells, 40, 10, 1);
    p.x = (plot_axis){1, 100, 1};
    p.y = (plot_axis){0, 300, 0};
    plot_frame(&p, "Hz", "N/mm", 0);
    char row[256];
    plot_row_utf8(&p, 0, row, sizeof row);
    assert_true(strncmp(row, "N/mm", 4) == 0);
    assert_int_equal(p.ay, 1);
    assert_int_equal(p.ah, 10 - 1 - 2);
    assert_int_equal(p.ax, 4); /* "300" + axis */
    assert_int_equal(p.aw, 36);
    plot_row_utf8(&p, p.ay, row, sizeof row);
    assert_true(strncmp(row, "300+", 4) == 0);
    plot_row_utf8(&p, p.ay + p.ah - 1, row, sizeof row);
    assert_true(strncmp(row, "  0+", 4) == 0);
    plot_row_utf8(&p, p.ay + p.ah, row, sizeof row);
    assert_true(strncmp(row, "   ++--", 7) == 0); /* corner, tick at 1 Hz */
    plot_row_utf8(&p, p.h - 1, row, sizeof row);
    assert_non_null(strstr(row, "10"));
    assert_non_null(strstr(row, "50"));
    assert_true(strcmp(row + strlen(row) - 2, "Hz") == 0);
    /* Unicode frame glyphs. */
    plot_init(&p, cells, 40, 10, 0);
    p.y = (plot_axis){0, 300, 0};
    plot_frame(&p, NULL, NULL, 0);
    plot_row_utf8(&p, p.ay + p.ah, row, sizeof row);
    assert_non_null(strstr(row, "\xe2\x94\x94")); /* corner */
    /* Hidden x axis: the data area reaches the bottom row. */
    plot_init(&p, cells, 40, 6, 1);
    p.flags = PLOT_HIDE_X;
    plot_frame(&p, "s", NULL, 0);
    assert_int_equal(p.ay + p.ah, 6);
}

/* Tiny and odd sizes never write outside the plot. */
static void test_tiny(void **st)
{
    (void)st;
    plot_cell guard[3 * 3 + 8];
    memset(guard, 0x55, sizeof guard);
    plot p;
    plot_init(&p, guard, 3, 3, 0);
    p.y = (plot_axis){-1e9, 1e9, 0};
    plot_frame(&p, "a long x label", "a long y label", 1);
    plot_segment(&p, 0, 0, 1, 1, 1);
    plot_text(&p, -5, 1, "hello world", 1);
    for (int i = 9; i < 17; i++)
        assert_int_equal(guard[i].dots, 0x55);
    char row[64];
    assert_true(plot_row_utf8(&p, 0, row, 4) <= 3);
}

/* The scope's trigger (ui/view_scope.c), the time-axis geometry of the
 * live scope: it starts the window on a rising crossing of the reference
 * through its mean, with a full window after it, and moves by whole periods
 * as samples arrive, so a periodic trace stands still. */
static void test_scope_trigger(void **st)
{
    (void)st;
    enum { N = 12000 };
    static double t[N], y[N];
    const double f = 10, fs = 10000, ph = 0.3, win = 0.3;
    for (int i = 0; i < N; i++) {
        t[i] = i / fs;
        y[i] = 0.5 + 2 * sin(2 * M_PI * f * t[i] + ph);
    }
    size_t n1 = 10000, k1 = view_scope_trigger(t, y, n1, f, win);
    assert_true(t[n1 - 1] - t[k1] >= win - 1 / fs);
    assert_true(y[k1 - 1] < 0.5 && y[k1] >= 0.5); /* rising, through the mean */
    double phase = fmod(2 * M_PI * f * t[k1] + ph, 2 * M_PI);
    assert_true(phase < 2 * M_PI / fs * f * 1.5 || phase > 2 * M_PI - 1e-9);
    /* 1370 samples later the window has moved by a whole number of periods. */
    size_t k2 = view_scope_trigger(t, y, n1 + 1370, f, win);
    double periods = (t[k2] - t[k1]) * f;
    assert_true(k2 > k1);
    assert_true(fabs(periods - round(periods)) < 1.5 * f / fs);
    /* A flat reference: the rig clock's phase (t * f an integer). */
    for (int i = 0; i < N; i++)
        y[i] = 1.0;
    size_t k3 = view_scope_trigger(t, y, n1, f, win);
    assert_true(fabs(t[k3] * f - round(t[k3] * f)) < 1.5 * f / fs);
    /* No excitation: the newest full window. */
    size_t k4 = view_scope_trigger(t, y, n1, 0, win);
    assert_true(t[n1 - 1] - t[k4] >= win && t[n1 - 1] - t[k4] < win + 2 / fs);
    /* Too few samples: the start. */
    assert_int_equal(view_scope_trigger(t, y, 1, f, win), 0);
}

/* Issue 15: the 80 Hz point plotted at +180 deg while the model curve ran
 * on to -200: points and curves unwrapped differently.  plot_phase_deg is
 * the one rule: the branch of arg(h) nearest the reference. */
static void test_phase_unwrap(void **state)
{
    (void)state;
    const double D = M_PI / 180;
    /* principal value with reference 0 */
    assert_true(fabs(plot_phase_deg(cexp(I * 170 * D), 0) - 170) < 1e-9);
    assert_true(fabs(plot_phase_deg(cexp(-I * 170 * D), 0) + 170) < 1e-9);
    /* a curve passing -180: each sample on the branch of the previous one */
    double prev = 0, last = 0;
    for (int k = 0; k <= 40; k++) {
        double want = -5.0 * k; /* 0 .. -200 deg */
        last = plot_phase_deg(cexp(I * want * D), prev);
        assert_true(fabs(last - want) < 1e-9);
        prev = last;
    }
    assert_true(fabs(last + 200) < 1e-9);
    /* a measured point at +179.29 deg (principal) beside the curve at -180.66:
     * on the curve's branch it is -180.71, not 360 deg away */
    double pt = plot_phase_deg(cexp(I * 179.29 * D), -180.66);
    assert_true(fabs(pt + 180.71) < 1e-9);
    /* and near +179.34 it stays +179.29 */
    assert_true(fabs(plot_phase_deg(cexp(I * 179.29 * D), 179.34) - 179.29) < 1e-9);
    /* non-finite in, NAN out; a non-finite reference gives the principal value */
    assert_true(isnan(plot_phase_deg(NAN + 0 * I, 0)));
    assert_true(fabs(plot_phase_deg(cexp(I * 30 * D), NAN) - 30) < 1e-9);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_axis_linear),   cmocka_unit_test(test_axis_log),
        cmocka_unit_test(test_nice_num),      cmocka_unit_test(test_ticks_linear),
        cmocka_unit_test(test_ticks_log),     cmocka_unit_test(test_tick_labels),
        cmocka_unit_test(test_autoscale),     cmocka_unit_test(test_braille_bits),
        cmocka_unit_test(test_ascii_dots),    cmocka_unit_test(test_lines),
        cmocka_unit_test(test_clipping),      cmocka_unit_test(test_errbar_marker_log),
        cmocka_unit_test(test_frame_layout),  cmocka_unit_test(test_tiny),
        cmocka_unit_test(test_scope_trigger), cmocka_unit_test(test_phase_unwrap),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
