/*
 * svg.h - the one writer of markup: SVG elements and the HTML around them.
 *
 * A report is one HTML page of inline SVG charts; both are XML-like text
 * that must escape whatever came from outside (operator names, notes, rig
 * descriptors).  This module is the single place that does: text passes
 * through svg_text_escaped(), numbers through svg_num() (finite, short,
 * locale-free).  Output goes to a growing buffer in memory, so a report is
 * written whole or not at all (the caller then writes it to a temporary
 * file and renames it).
 *
 * Coordinates are SVG user units (px at 96 dpi), y growing downwards.
 *
 * Usage:
 *     svg_out o;
 *     svg_init(&o);
 *     svg_open(&o, 320, 200, "Bode magnitude of run 1");
 *     svg_line(&o, 0, 0, 320, 200, "#333", 1, NULL);
 *     svg_text(&o, 10, 20, SVG_START, 12, "#000", "K' N/mm");
 *     svg_close(&o);
 *     if (svg_failed(&o)) ...out of memory...
 *     fwrite(o.buf, 1, o.len, f);
 *     svg_free(&o);
 *
 * Not thread-safe per buffer; allocation failure is sticky (svg_failed).
 */
#ifndef ML_SVG_H
#define ML_SVG_H

#include <stddef.h>

typedef struct svg_out {
    char *buf; /* NUL-terminated text so far (owned) */
    size_t len, cap;
    int failed; /* 1: an allocation failed; the text is incomplete */
    int ids;    /* counter for svg_new_id */
} svg_out;

typedef enum svg_anchor { SVG_START, SVG_MIDDLE, SVG_END } svg_anchor;

void svg_init(svg_out *o);
void svg_free(svg_out *o);
int svg_failed(const svg_out *o);

/* Append formatted text verbatim (markup the caller wrote: no escaping). */
void svg_printf(svg_out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Append s with & < > " ' escaped (for element text and attribute values);
 * bytes below 0x20 other than tab and newline become spaces, and invalid
 * UTF-8 becomes U+FFFD (core/json's json_utf8_clean), so the page is valid
 * whatever the store holds. */
void svg_text_escaped(svg_out *o, const char *s);
/* Append a number for a coordinate: %.2f, or 0 if it is not finite. */
void svg_num(svg_out *o, double v);
/* A fresh id "<prefix><n>" for clip paths, unique within this buffer. */
void svg_new_id(svg_out *o, const char *prefix, char *out, size_t cap);

/* <svg> with a viewBox of w x h px, role="img" and a <title> (escaped). */
void svg_open(svg_out *o, double w, double h, const char *title);
void svg_close(svg_out *o);
/* A line; dash is a stroke-dasharray ("4 3") or NULL. */
void svg_line(svg_out *o, double x0, double y0, double x1, double y1, const char *stroke, double width,
              const char *dash);
/* A rectangle; fill and stroke may be "none". */
void svg_rect(svg_out *o, double x, double y, double w, double h, const char *fill, const char *stroke);
/* A filled circle of radius r. */
void svg_circle(svg_out *o, double cx, double cy, double r, const char *fill);
/* Text at (x, y) (the baseline), size px, escaped. */
void svg_text(svg_out *o, double x, double y, svg_anchor a, double size, const char *fill, const char *s);

#endif
