/*
 * svg.c - markup into a growing buffer, escaped in one place (svg.h).
 */
#include "ui/svg.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/json.h"

void svg_init(svg_out *o) { memset(o, 0, sizeof *o); }

void svg_free(svg_out *o)
{
    free(o->buf);
    memset(o, 0, sizeof *o);
}

int svg_failed(const svg_out *o) { return o->failed; }

static int reserve(svg_out *o, size_t more)
{
    if (o->failed)
        return -1;
    if (o->len + more + 1 <= o->cap)
        return 0;
    size_t cap = o->cap ? o->cap : 4096;
    while (cap < o->len + more + 1)
        cap *= 2;
    char *p = realloc(o->buf, cap);
    if (!p) {
        o->failed = 1;
        return -1;
    }
    o->buf = p;
    o->cap = cap;
    return 0;
}

static void put(svg_out *o, const char *s, size_t n)
{
    if (reserve(o, n) != 0)
        return;
    memcpy(o->buf + o->len, s, n);
    o->len += n;
    o->buf[o->len] = 0;
}

void svg_printf(svg_out *o, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char small[512];
    int n = vsnprintf(small, sizeof small, fmt, ap);
    va_end(ap);
    if (n < 0) {
        o->failed = 1;
        return;
    }
    if ((size_t)n < sizeof small) {
        put(o, small, (size_t)n);
        return;
    }
    if (reserve(o, (size_t)n) != 0)
        return;
    va_start(ap, fmt);
    vsnprintf(o->buf + o->len, (size_t)n + 1, fmt, ap);
    va_end(ap);
    o->len += (size_t)n;
}

static void escaped(svg_out *o, const char *s)
{
    const char *run = s;
    for (const unsigned char *c = (const unsigned char *)s; *c; c++) {
        const char *rep = NULL;
        switch (*c) {
        case '&':
            rep = "&amp;";
            break;
        case '<':
            rep = "&lt;";
            break;
        case '>':
            rep = "&gt;";
            break;
        case '"':
            rep = "&quot;";
            break;
        case '\'':
            rep = "&#39;";
            break;
        default:
            if (*c < 0x20 && *c != '\t' && *c != '\n')
                rep = " ";
        }
        if (!rep)
            continue;
        put(o, run, (size_t)((const char *)c - run));
        put(o, rep, strlen(rep));
        run = (const char *)c + 1;
    }
    put(o, run, strlen(run));
}

void svg_text_escaped(svg_out *o, const char *s)
{
    if (!s)
        return;
    size_t n = strlen(s);
    if (json_utf8_valid(s, n)) {
        escaped(o, s);
        return;
    }
    /* text from outside that is not UTF-8: U+FFFD for each bad sequence */
    size_t need = json_utf8_clean(NULL, 0, s, n) + 1;
    char *clean = malloc(need);
    if (!clean) {
        o->failed = 1;
        return;
    }
    json_utf8_clean(clean, need, s, n);
    escaped(o, clean);
    free(clean);
}

void svg_num(svg_out *o, double v) { svg_printf(o, "%.2f", isfinite(v) ? v : 0.0); }

void svg_new_id(svg_out *o, const char *prefix, char *out, size_t cap)
{
    snprintf(out, cap, "%s%d", prefix, ++o->ids);
}

void svg_open(svg_out *o, double w, double h, const char *title)
{
    svg_printf(o,
               "<svg viewBox=\"0 0 %.0f %.0f\" width=\"%.0f\" "
               "height=\"%.0f\" role=\"img\" font-family=\"sans-serif\"><title>",
               w, h, w, h);
    svg_text_escaped(o, title);
    svg_printf(o, "</title>\n");
}

void svg_close(svg_out *o) { svg_printf(o, "</svg>\n"); }

void svg_line(svg_out *o, double x0, double y0, double x1, double y1, const char *stroke, double width,
              const char *dash)
{
    svg_printf(o, "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\" stroke=\"%s\" stroke-width=\"%.2g\"", x0,
               y0, x1, y1, stroke, width);
    if (dash)
        svg_printf(o, " stroke-dasharray=\"%s\"", dash);
    svg_printf(o, "/>\n");
}

void svg_rect(svg_out *o, double x, double y, double w, double h, const char *fill, const char *stroke)
{
    svg_printf(o, "<rect x=\"%.2f\" y=\"%.2f\" width=\"%.2f\" height=\"%.2f\" fill=\"%s\" stroke=\"%s\"/>\n", x, y,
               w, h, fill, stroke);
}

void svg_circle(svg_out *o, double cx, double cy, double r, const char *fill)
{
    svg_printf(o, "<circle cx=\"%.2f\" cy=\"%.2f\" r=\"%.2g\" fill=\"%s\"/>\n", cx, cy, r, fill);
}

void svg_text(svg_out *o, double x, double y, svg_anchor a, double size, const char *fill, const char *s)
{
    static const char *anchor[] = {"start", "middle", "end"};
    svg_printf(o, "<text x=\"%.2f\" y=\"%.2f\" text-anchor=\"%s\" font-size=\"%.3g\" fill=\"%s\">", x, y,
               anchor[a], size, fill);
    svg_text_escaped(o, s);
    svg_printf(o, "</text>\n");
}
