/*
 * json.c - the JSON writer and the UTF-8 sanitiser (json.h).
 *
 * The workload is small texts (a descriptor, a report, a command's answer:
 * kilobytes), so the writer favours being obviously right over being fast:
 * one append primitive, one string escaper, one UTF-8 decoder shared by the
 * escaper and the sanitiser.
 */
#include "core/json.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- UTF-8 --------------------------------------------------------------- */

/* Decode one character at s[0..n), n >= 1.  Returns its code point and sets
 * *adv to its length, or returns -1 with *adv the length of the maximal
 * ill-formed subpart (the longest prefix of a well-formed sequence, at least
 * one byte: Unicode 15 table 3-7 and section 3.9's U+FFFD practice). */
static long utf8_next(const unsigned char *s, size_t n, size_t *adv)
{
    unsigned c = s[0];
    *adv = 1;
    if (c < 0x80)
        return (long)c;
    int need;
    unsigned lo = 0x80, hi = 0xBF; /* the second byte's range */
    long cp;
    if (c >= 0xC2 && c <= 0xDF) {
        need = 1, cp = c & 0x1F;
    } else if (c >= 0xE0 && c <= 0xEF) {
        need = 2, cp = c & 0x0F;
        if (c == 0xE0)
            lo = 0xA0; /* below: overlong */
        else if (c == 0xED)
            hi = 0x9F; /* above: UTF-16 surrogates */
    } else if (c >= 0xF0 && c <= 0xF4) {
        need = 3, cp = c & 0x07;
        if (c == 0xF0)
            lo = 0x90; /* below: overlong */
        else if (c == 0xF4)
            hi = 0x8F; /* above: past U+10FFFF */
    } else {
        return -1; /* 80..C1 (continuation, overlong lead), F5..FF */
    }
    for (int k = 1; k <= need; k++) {
        unsigned b = (size_t)k < n ? s[k] : 0;
        unsigned l = k == 1 ? lo : 0x80, h = k == 1 ? hi : 0xBF;
        if ((size_t)k >= n || b < l || b > h) {
            *adv = (size_t)k;
            return -1;
        }
        cp = (cp << 6) | (b & 0x3F);
    }
    *adv = (size_t)need + 1;
    return cp;
}

static const char fffd[] = "\xEF\xBF\xBD";

int json_utf8_valid(const char *s, size_t n)
{
    const unsigned char *p = (const unsigned char *)s;
    for (size_t i = 0, adv; i < n; i += adv)
        if (utf8_next(p + i, n - i, &adv) < 0)
            return 0;
    return 1;
}

size_t json_utf8_clean(char *dst, size_t cap, const char *src, size_t n)
{
    const unsigned char *p = (const unsigned char *)src;
    size_t need = 0, used = 0;
    int full = cap == 0; /* once a character does not fit, nothing after it is copied */
    for (size_t i = 0, adv; i < n; i += adv) {
        long cp = utf8_next(p + i, n - i, &adv);
        if (cp == 0)
            continue;
        const char *c = cp < 0 ? fffd : (const char *)p + i;
        size_t len = cp < 0 ? 3 : adv;
        if (!full && used + len < cap) {
            memcpy(dst + used, c, len);
            used += len;
        } else {
            full = 1;
        }
        need += len;
    }
    if (cap)
        dst[used] = 0;
    return need;
}

/* ---- numbers ------------------------------------------------------------- */

int json_fmt_double(char buf[JSON_NUM_MAX], double v)
{
    int n = 0;
    for (int prec = 15; prec <= 17; prec++) {
        n = snprintf(buf, JSON_NUM_MAX, "%.*g", prec, v);
        if (strtod(buf, NULL) == v)
            break;
    }
    return n;
}

/* ---- the writer ---------------------------------------------------------- */

void json_init(json_w *w, json_style style)
{
    memset(w, 0, sizeof *w);
    w->owned = 1;
    w->style = style;
}

void json_init_buf(json_w *w, json_style style, char *buf, size_t cap)
{
    memset(w, 0, sizeof *w);
    w->style = style;
    w->buf = buf;
    w->cap = cap;
    if (cap)
        buf[0] = 0;
    else
        w->err = ML_ERANGE;
}

void json_free(json_w *w)
{
    if (w->owned)
        free(w->buf);
    w->buf = NULL;
    w->len = w->cap = 0;
}

static void fail(json_w *w, ml_status s)
{
    if (w->err == ML_OK)
        w->err = s;
}

/* Append b[0..n): the one primitive every output goes through. */
static void put(json_w *w, const char *b, size_t n)
{
    if (w->err != ML_OK)
        return;
    if (w->len + n + 1 > w->cap) {
        if (!w->owned) {
            size_t room = w->cap - 1 - w->len; /* a prefix, still terminated */
            memcpy(w->buf + w->len, b, room);
            w->len += room;
            w->buf[w->len] = 0;
            fail(w, ML_ERANGE);
            return;
        }
        size_t cap = w->cap ? w->cap : 256;
        while (cap < w->len + n + 1)
            cap *= 2;
        char *nb = realloc(w->buf, cap);
        if (!nb) {
            fail(w, ML_ENOMEM);
            return;
        }
        w->buf = nb;
        w->cap = cap;
    }
    memcpy(w->buf + w->len, b, n);
    w->len += n;
    w->buf[w->len] = 0;
}

static void puts_(json_w *w, const char *s) { put(w, s, strlen(s)); }

/* Before a value (or a key): the separator, and the grammar's checks. */
static void begin_item(json_w *w, int is_key)
{
    if (w->err != ML_OK)
        return;
    if (w->depth == 0) {
        if (w->len || is_key) /* one value is the whole text; keys live in objects */
            fail(w, ML_EINVAL);
        return;
    }
    json_frame *top = &w->stack[w->depth - 1];
    if (w->want_value) { /* the value of the key just written */
        if (is_key)
            fail(w, ML_EINVAL);
        w->want_value = 0;
        return;
    }
    if (top->object != is_key) { /* a bare value in an object, or a key in an array */
        fail(w, ML_EINVAL);
        return;
    }
    if (top->nonempty)
        puts_(w, top->sep ? top->sep : w->style == JSON_SPACED ? ", " : ",");
    top->nonempty = 1;
}

static void open_(json_w *w, char object)
{
    begin_item(w, 0);
    if (w->err != ML_OK)
        return;
    if (w->depth == JSON_MAX_DEPTH) {
        fail(w, ML_EINVAL);
        return;
    }
    puts_(w, object ? "{" : "[");
    w->stack[w->depth].object = object;
    w->stack[w->depth].nonempty = 0;
    w->stack[w->depth].sep = NULL;
    w->depth++;
}

static void close_(json_w *w, char object)
{
    if (w->err != ML_OK)
        return;
    if (w->depth == 0 || w->stack[w->depth - 1].object != object || w->want_value) {
        fail(w, ML_EINVAL);
        return;
    }
    w->depth--;
    puts_(w, object ? "}" : "]");
}

void json_open_object(json_w *w) { open_(w, 1); }
void json_close_object(json_w *w) { close_(w, 1); }
void json_open_array(json_w *w) { open_(w, 0); }
void json_close_array(json_w *w) { close_(w, 0); }

void json_set_separator(json_w *w, const char *sep)
{
    if (w->depth == 0)
        fail(w, ML_EINVAL);
    else
        w->stack[w->depth - 1].sep = sep;
}

/* s[0..n) as a string literal, escaped and made valid UTF-8. */
static void put_string(json_w *w, const char *s, size_t n)
{
    static const char hex[] = "0123456789abcdef";
    const unsigned char *p = (const unsigned char *)s;
    puts_(w, "\"");
    size_t run = 0; /* start of the bytes that need no escape, copied in one go */
    for (size_t i = 0, adv; i < n; i += adv) {
        long cp = utf8_next(p + i, n - i, &adv);
        if (cp >= 0x20 && cp != '"' && cp != '\\')
            continue;
        put(w, s + run, i - run);
        if (cp < 0) {
            put(w, fffd, 3);
        } else if (cp == '"' || cp == '\\') {
            char esc[2] = {'\\', (char)cp};
            put(w, esc, 2);
        } else {
            char esc[6] = {'\\', 'u', '0', '0', hex[cp >> 4], hex[cp & 15]};
            put(w, esc, 6);
        }
        run = i + adv;
    }
    put(w, s + run, n - run);
    puts_(w, "\"");
}

void json_write_key(json_w *w, const char *key)
{
    begin_item(w, 1);
    if (w->err != ML_OK)
        return;
    put_string(w, key ? key : "", key ? strlen(key) : 0);
    puts_(w, w->style == JSON_SPACED ? ": " : ":");
    w->want_value = 1;
}

void json_write_strn(json_w *w, const char *s, size_t n)
{
    begin_item(w, 0);
    put_string(w, s, n);
}

void json_write_str(json_w *w, const char *s)
{
    if (!s)
        json_write_null(w);
    else
        json_write_strn(w, s, strlen(s));
}

void json_write_num(json_w *w, double v)
{
    char b[JSON_NUM_MAX];
    begin_item(w, 0);
    if (!isfinite(v)) {
        puts_(w, "null");
        return;
    }
    put(w, b, (size_t)json_fmt_double(b, v));
}

void json_write_numf(json_w *w, const char *fmt, double v)
{
    char b[512]; /* %.1f of 1.8e308 is 311 characters */
    begin_item(w, 0);
    if (!isfinite(v)) {
        puts_(w, "null");
        return;
    }
    int n = snprintf(b, sizeof b, fmt, v);
    if (n < 0 || (size_t)n >= sizeof b)
        fail(w, ML_EINVAL);
    else
        put(w, b, (size_t)n);
}

void json_write_int(json_w *w, long long v)
{
    char b[32];
    begin_item(w, 0);
    put(w, b, (size_t)snprintf(b, sizeof b, "%lld", v));
}

void json_write_uint(json_w *w, unsigned long long v)
{
    char b[32];
    begin_item(w, 0);
    put(w, b, (size_t)snprintf(b, sizeof b, "%llu", v));
}

void json_write_bool(json_w *w, int v)
{
    begin_item(w, 0);
    puts_(w, v ? "true" : "false");
}

void json_write_null(json_w *w)
{
    begin_item(w, 0);
    puts_(w, "null");
}

void json_member_str(json_w *w, const char *key, const char *s)
{
    json_write_key(w, key);
    json_write_str(w, s);
}

void json_member_num(json_w *w, const char *key, double v)
{
    json_write_key(w, key);
    json_write_num(w, v);
}

void json_member_numf(json_w *w, const char *key, const char *fmt, double v)
{
    json_write_key(w, key);
    json_write_numf(w, fmt, v);
}

void json_member_int(json_w *w, const char *key, long long v)
{
    json_write_key(w, key);
    json_write_int(w, v);
}

void json_member_bool(json_w *w, const char *key, int v)
{
    json_write_key(w, key);
    json_write_bool(w, v);
}

const char *json_finish(json_w *w, ml_err *e)
{
    switch (w->err) {
    case ML_OK:
        break;
    case ML_ENOMEM:
        ml_err_set(e, ML_ENOMEM, "JSON: out of memory");
        return NULL;
    case ML_ERANGE:
        ml_err_set(e, ML_ERANGE, "JSON: the text does not fit in its %zu-byte buffer", w->cap);
        return NULL;
    default:
        ml_err_set(e, w->err,
                   "JSON: the writer was called out of order (a value where a key is due, "
                   "a close that does not match, or deeper than %d)",
                   JSON_MAX_DEPTH);
        return NULL;
    }
    if (w->depth || w->want_value || !w->len) {
        ml_err_set(e, ML_EINVAL, "JSON: the text is incomplete (%d containers open%s)", w->depth,
                   w->want_value ? ", a key without its value" : "");
        return NULL;
    }
    return w->buf;
}
