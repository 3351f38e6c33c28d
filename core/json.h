/*
 * json.h - the one JSON writer of mountlab, and the UTF-8 sanitiser for text
 * that came from outside.
 *
 * Every JSON text the project emits (the commands' --json objects, the store's
 * descriptor, parameter and report columns, the diagnosis) is built here, so
 * there is one escaping rule and one number rule:
 *
 *   - strings are escaped per RFC 8259: '"' and '\' with a backslash, every
 *     control character U+0000..U+001F as \u00xx (lower-case hex, as the
 *     commands always wrote them); '/' and U+007F are left as they are (the
 *     RFC allows both);
 *   - invalid UTF-8 in a string (stray continuation bytes, truncated
 *     sequences, overlong encodings, UTF-16 surrogates U+D800..U+DFFF, code
 *     points above U+10FFFF, bytes F5..FF) becomes U+FFFD, one per maximal
 *     ill-formed subpart (Unicode 15, section 3.9, "best practice"; the same
 *     count Python's decode(errors="replace") gives), so the output is always
 *     valid UTF-8;
 *   - numbers are written in the shortest of %.15g, %.16g, %.17g that reads
 *     back (strtod) to exactly the same double (json_write_num), or in a
 *     printf format the caller states where an output has always used a
 *     shorter form (json_write_numf); a non-finite number (NaN, +-inf) is
 *     written as `null`, since JSON has no way to spell it;
 *   - commas between members and elements, and the ':' after a key, are the
 *     writer's business: callers only open, write and close.
 *
 * The writer fills either a growable heap buffer (json_init) or a caller's
 * fixed buffer (json_init_buf).  Errors are sticky: after the first one
 * (out of memory, the caller's buffer too small, nesting deeper than
 * JSON_MAX_DEPTH, a value where a key is due, a close that does not match)
 * every later call does nothing, and json_finish reports it.  The text is
 * NUL-terminated at every step.
 *
 * Usage:
 *     json_w w;
 *     json_init(&w, JSON_SPACED);
 *     json_open_object(&w);
 *     json_write_key(&w, "firmware");  json_write_str(&w, name_from_rig);
 *     json_write_key(&w, "rate_hz");   json_write_num(&w, 1000.0);
 *     json_close_object(&w);
 *     const char *text = json_finish(&w, &e);  // {"firmware": "...", "rate_hz": 1000}
 *     ...
 *     json_free(&w);
 *
 * Pure C11: no I/O; the caller prints the finished text.
 */
#ifndef ML_JSON_H
#define ML_JSON_H

#include <stddef.h>

#include "core/ml_err.h"

#define JSON_MAX_DEPTH 16
/* Room for any number json_fmt_double writes, NUL included. */
#define JSON_NUM_MAX 32

/* How members and elements are separated: JSON_COMPACT writes {"a":1,"b":2}
 * (the store's columns), JSON_SPACED writes {"a": 1, "b": 2} (the commands). */
typedef enum json_style { JSON_COMPACT, JSON_SPACED } json_style;

/* One open container (internal to the writer). */
typedef struct json_frame {
    char object;     /* 1 object, 0 array */
    char nonempty;   /* a member or element has been written */
    const char *sep; /* between members/elements (json_set_separator), NULL: the style's */
} json_frame;

typedef struct json_w {
    char *buf;     /* the text so far, NUL-terminated (NULL before the first byte of a growable writer) */
    size_t len;    /* bytes written, NUL excluded */
    size_t cap;    /* bytes of buf */
    int owned;     /* 1: buf is the writer's (json_init), 0: the caller's */
    ml_status err; /* the first error, ML_OK while none */
    json_style style;
    int depth;      /* open containers */
    int want_value; /* 1 after a key: the next call must write its value */
    json_frame stack[JSON_MAX_DEPTH];
} json_w;

/* A writer into a heap buffer that grows as needed; release with json_free. */
void json_init(json_w *w, json_style style);

/* A writer into the caller's buf[cap] (cap >= 1); text that does not fit is
 * an ML_ERANGE error (the buffer then holds a NUL-terminated prefix). */
void json_init_buf(json_w *w, json_style style, char *buf, size_t cap);

/* Free a growable writer's buffer (no-op for json_init_buf); w may be reused
 * after another json_init. */
void json_free(json_w *w);

/* Containers.  Each open needs its close; closing the wrong kind, or closing
 * an object right after a key, is an ML_EINVAL error. */
void json_open_object(json_w *w);
void json_close_object(json_w *w);
void json_open_array(json_w *w);
void json_close_array(json_w *w);

/* Use sep (a static string, e.g. ",\n ") between the members or elements of
 * the innermost open container instead of the style's "," or ", ". */
void json_set_separator(json_w *w, const char *sep);

/* A member's key inside an object (escaped as a string); its value follows. */
void json_write_key(json_w *w, const char *key);

/* Values: in an array, after a key, or as the whole text. */
void json_write_str(json_w *w, const char *s);            /* s NULL: null */
void json_write_strn(json_w *w, const char *s, size_t n); /* n bytes, NULs included (as \u0000) */
void json_write_num(json_w *w, double v);                 /* shortest round trip; non-finite: null */
/* v with a printf conversion for one double (fmt such as "%.6g", "%.10g",
 * "%.1f"); non-finite: null.  For outputs whose precision is part of their
 * documented form. */
void json_write_numf(json_w *w, const char *fmt, double v);
void json_write_int(json_w *w, long long v);
void json_write_uint(json_w *w, unsigned long long v);
void json_write_bool(json_w *w, int v);
void json_write_null(json_w *w);

/* Key-and-value shorthands: json_write_key(w, key) then the value. */
void json_member_str(json_w *w, const char *key, const char *s);
void json_member_num(json_w *w, const char *key, double v);
void json_member_numf(json_w *w, const char *key, const char *fmt, double v);
void json_member_int(json_w *w, const char *key, long long v);
void json_member_bool(json_w *w, const char *key, int v);

/* The text when it is complete (every container closed, no key waiting for
 * its value, no error): the writer's NUL-terminated buffer, owned by w.
 * Otherwise NULL and *e says why. */
const char *json_finish(json_w *w, ml_err *e);

/* The shortest of %.15g, %.16g, %.17g that reads back to exactly v, into
 * buf[JSON_NUM_MAX]; returns its length.  Non-finite v gives "nan", "-nan", "inf"
 * or "-inf" (for CSV and other text; json_write_num writes null instead).  The
 * project's one round-trip number format: the store and the raw CSV use it. */
int json_fmt_double(char buf[JSON_NUM_MAX], double v);

/* Copy src[0..n) to dst[cap] as valid UTF-8, each ill-formed subpart replaced
 * by U+FFFD (EF BF BD) and each NUL byte dropped, the result NUL-terminated
 * and never cut inside a character.  Returns the length the whole cleaned
 * text needs (NUL excluded), as snprintf does: a return >= cap means dst holds
 * a truncated prefix.  dst may be NULL when cap is 0.  For text from the rig
 * (the firmware name) before it is stored or shown. */
size_t json_utf8_clean(char *dst, size_t cap, const char *src, size_t n);

/* 1 if s[0..n) is well-formed UTF-8 (no overlong forms, no surrogates,
 * nothing above U+10FFFF), 0 otherwise. */
int json_utf8_valid(const char *s, size_t n);

#endif
