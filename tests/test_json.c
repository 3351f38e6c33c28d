/*
 * test_json.c - the JSON writer and the UTF-8 sanitiser (core/json.c).
 *
 * Guards issue 13's "four hand-written JSON writers with four escaping rules"
 * and issue 14's hostile text from the rig (a firmware name with '"', '\',
 * control characters or invalid UTF-8 made every run refuse, or was stored as
 * raw bytes): every string the writer emits is read back by an independent
 * strict parser written here from RFC 8259 and RFC 3629 (it shares no code
 * with the writer), and must decode to the input where the input was valid
 * UTF-8, or to the input with U+FFFD for each maximal ill-formed subpart where
 * it was not (the counts Python's decode(errors="replace") gives).  Numbers
 * read back bit for bit; non-finite ones are null.  Misuse of the writer is an
 * error from json_finish, never malformed text.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/json.h"

/* ---- an independent strict checker ---------------------------------------- */

/* RFC 3629 by decoding first and range-checking after (the writer does the
 * opposite: it checks each byte against table 3-7's ranges). */
static int utf8_ok(const unsigned char *s, size_t n)
{
    size_t i = 0;
    while (i < n) {
        unsigned c = s[i];
        int len = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 0;
        if (!len || i + (size_t)len > n)
            return 0;
        unsigned long cp = len == 1 ? c : c & (0x7Fu >> len);
        for (int k = 1; k < len; k++) {
            if ((s[i + k] & 0xC0) != 0x80)
                return 0;
            cp = cp << 6 | (s[i + k] & 0x3F);
        }
        static const unsigned long min[5] = {0, 0, 0x80, 0x800, 0x10000};
        if (cp < min[len] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
            return 0;
        i += (size_t)len;
    }
    return 1;
}

typedef struct parser {
    const char *p;
    char out[4096]; /* the last string decoded */
    size_t nout;
} parser;

static void ws(parser *q)
{
    while (*q->p == ' ' || *q->p == '\t' || *q->p == '\n' || *q->p == '\r')
        q->p++;
}

static int hex4(const char *s, unsigned *v)
{
    *v = 0;
    for (int i = 0; i < 4; i++) {
        char c = s[i];
        int d = c >= '0' && c <= '9'   ? c - '0'
                : c >= 'a' && c <= 'f' ? c - 'a' + 10
                : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                       : -1;
        if (d < 0)
            return -1;
        *v = *v * 16 + (unsigned)d;
    }
    return 0;
}

static void emit(parser *q, unsigned long cp)
{
    char *o = q->out + q->nout;
    if (cp < 0x80)
        o[0] = (char)cp, q->nout += 1;
    else if (cp < 0x800)
        o[0] = (char)(0xC0 | cp >> 6), o[1] = (char)(0x80 | (cp & 63)), q->nout += 2;
    else if (cp < 0x10000)
        o[0] = (char)(0xE0 | cp >> 12), o[1] = (char)(0x80 | (cp >> 6 & 63)), o[2] = (char)(0x80 | (cp & 63)),
        q->nout += 3;
    else
        o[0] = (char)(0xF0 | cp >> 18), o[1] = (char)(0x80 | (cp >> 12 & 63)),
        o[2] = (char)(0x80 | (cp >> 6 & 63)), o[3] = (char)(0x80 | (cp & 63)), q->nout += 4;
}

static int string(parser *q)
{
    if (*q->p != '"')
        return -1;
    q->p++;
    q->nout = 0;
    const char *start = q->p;
    while (*q->p != '"') {
        unsigned char c = (unsigned char)*q->p;
        if (c == 0 || c < 0x20 || q->nout > sizeof q->out - 8)
            return -1;
        if (c != '\\') {
            q->out[q->nout++] = (char)c;
            q->p++;
            continue;
        }
        q->p++;
        const char *esc = strchr("\"\\/bfnrt", *q->p);
        if (*q->p && esc) {
            q->out[q->nout++] = "\"\\/\b\f\n\r\t"[esc - "\"\\/bfnrt"];
            q->p++;
            continue;
        }
        unsigned u, u2;
        if (*q->p != 'u' || hex4(q->p + 1, &u))
            return -1;
        q->p += 5;
        unsigned long cp = u;
        if (u >= 0xD800 && u <= 0xDBFF) {
            if (q->p[0] != '\\' || q->p[1] != 'u' || hex4(q->p + 2, &u2) || u2 < 0xDC00 || u2 > 0xDFFF)
                return -1;
            cp = 0x10000 + ((unsigned long)(u - 0xD800) << 10) + (u2 - 0xDC00);
            q->p += 6;
        } else if (u >= 0xDC00 && u <= 0xDFFF) {
            return -1;
        }
        emit(q, cp);
    }
    if (!utf8_ok((const unsigned char *)start, (size_t)(q->p - start)))
        return -1;
    q->p++;
    return 0;
}

static int value(parser *q, int depth);

static int number(parser *q)
{
    const char *s = q->p;
    if (*s == '-')
        s++;
    if (*s == '0')
        s++;
    else if (*s >= '1' && *s <= '9')
        while (*s >= '0' && *s <= '9')
            s++;
    else
        return -1;
    if (*s == '.') {
        if (!(*++s >= '0' && *s <= '9'))
            return -1;
        while (*s >= '0' && *s <= '9')
            s++;
    }
    if (*s == 'e' || *s == 'E') {
        s++;
        if (*s == '+' || *s == '-')
            s++;
        if (!(*s >= '0' && *s <= '9'))
            return -1;
        while (*s >= '0' && *s <= '9')
            s++;
    }
    q->p = s;
    return 0;
}

static int value(parser *q, int depth)
{
    ws(q);
    if (depth > 64)
        return -1;
    char c = *q->p;
    if (c == '"')
        return string(q);
    if (c == '{' || c == '[') {
        char close = c == '{' ? '}' : ']';
        q->p++;
        ws(q);
        if (*q->p == close) {
            q->p++;
            return 0;
        }
        for (;;) {
            if (c == '{') {
                ws(q);
                if (string(q))
                    return -1;
                ws(q);
                if (*q->p++ != ':')
                    return -1;
            }
            if (value(q, depth + 1))
                return -1;
            ws(q);
            if (*q->p == ',') {
                q->p++;
                continue;
            }
            if (*q->p++ != close)
                return -1;
            return 0;
        }
    }
    for (const char *const *lit = (const char *const[]){"true", "false", "null", NULL}; *lit; lit++)
        if (strncmp(q->p, *lit, strlen(*lit)) == 0) {
            q->p += strlen(*lit);
            return 0;
        }
    return number(q);
}

/* 1 if text is exactly one strict JSON value (surrounding white space allowed). */
static int valid_json(const char *text)
{
    parser q = {.p = text};
    if (value(&q, 0))
        return 0;
    ws(&q);
    return *q.p == 0;
}

/* Write s[0..n) as a standalone string, check the text, return the decoded bytes. */
static size_t roundtrip(const char *s, size_t n, char *out)
{
    json_w w;
    ml_err e = {0};
    json_init(&w, JSON_SPACED);
    json_write_strn(&w, s, n);
    const char *t = json_finish(&w, &e);
    assert_non_null(t);
    for (const char *c = t; *c; c++)
        assert_true((unsigned char)*c >= 0x20); /* no raw control character survives */
    parser q = {.p = t};
    assert_int_equal(string(&q), 0);
    assert_int_equal(*q.p, 0);
    memcpy(out, q.out, q.nout);
    size_t len = q.nout;
    json_free(&w);
    return len;
}

#define FFFD "\xEF\xBF\xBD"

static void check_string(const char *in, size_t n, const char *want, size_t nwant)
{
    char out[4096];
    size_t len = roundtrip(in, n, out);
    assert_int_equal(len, nwant);
    assert_memory_equal(out, want, nwant);
}
#define CHECK(in, want) check_string(in, sizeof in - 1, want, sizeof want - 1)

/* ---- strings -------------------------------------------------------------- */

static void test_string_quotes_backslashes(void **state)
{
    (void)state;
    CHECK("a\"b\\c/d", "a\"b\\c/d");
    CHECK("\"\\\"\\\\", "\"\\\"\\\\");
    CHECK("", "");
    /* the exact escapes the commands always wrote */
    json_w w;
    json_init(&w, JSON_SPACED);
    json_write_str(&w, "q\"b\\n\n\x01\x1f\x7f");
    assert_string_equal(json_finish(&w, NULL), "\"q\\\"b\\\\n\\u000a\\u0001\\u001f\x7f\"");
    json_free(&w);
}

static void test_string_control_characters(void **state)
{
    (void)state;
    char in[32];
    for (int i = 0; i < 32; i++)
        in[i] = (char)i; /* NUL included: json_write_strn takes a length */
    check_string(in, sizeof in, in, sizeof in);
}

static void test_string_valid_utf8_kept(void **state)
{
    (void)state;
    CHECK("caf\xC3\xA9 \xE2\x82\xAC \xF0\x9D\x84\x9E \xEF\xBF\xBF \xF4\x8F\xBF\xBF \xED\x9F\xBF \xEE\x80\x80",
          "caf\xC3\xA9 \xE2\x82\xAC \xF0\x9D\x84\x9E \xEF\xBF\xBF \xF4\x8F\xBF\xBF \xED\x9F\xBF \xEE\x80\x80");
}

static void test_string_invalid_utf8_replaced(void **state)
{
    (void)state;
    CHECK("\x80", FFFD); /* a stray continuation byte */
    CHECK("a\xBF\xBF"
          "b",
          "a" FFFD FFFD "b");
    CHECK("\xFF\xFE", FFFD FFFD);                   /* never in UTF-8 */
    CHECK("\xF5\x80\x80\x80", FFFD FFFD FFFD FFFD); /* lead past U+10FFFF */
    CHECK("\xE2\x82", FFFD);                        /* truncated at the end: one subpart */
    CHECK("\xE2\x82"
          "A",
          FFFD "A"); /* truncated before ASCII */
    CHECK("\xF0\x9D\x84"
          "\"",
          FFFD "\""); /* truncated before a quote that is escaped */
    CHECK("\xC3", FFFD);
}

static void test_string_overlong_and_surrogates(void **state)
{
    (void)state;
    CHECK("\xC0\x80", FFFD FFFD);                                     /* overlong NUL */
    CHECK("\xC1\xBF", FFFD FFFD);                                     /* overlong U+007F */
    CHECK("\xC0\xA2", FFFD FFFD);                                     /* overlong '"': must not become a quote */
    CHECK("\xE0\x80\xAF", FFFD FFFD FFFD);                            /* overlong '/' */
    CHECK("\xE0\x9F\xBF", FFFD FFFD FFFD);                            /* overlong U+07FF */
    CHECK("\xF0\x80\x80\xAF", FFFD FFFD FFFD FFFD);                   /* overlong, four bytes */
    CHECK("\xF0\x8F\xBF\xBF", FFFD FFFD FFFD FFFD);                   /* overlong U+FFFF */
    CHECK("\xED\xA0\x80", FFFD FFFD FFFD);                            /* U+D800, a lone high surrogate */
    CHECK("\xED\xBF\xBF", FFFD FFFD FFFD);                            /* U+DFFF */
    CHECK("\xED\xA0\xBD\xED\xB2\xA9", FFFD FFFD FFFD FFFD FFFD FFFD); /* CESU-8 pair */
    CHECK("\xF4\x90\x80\x80", FFFD FFFD FFFD FFFD);                   /* U+110000 */
}

/* Random bytes, biased to the interesting ones: the output is always strict
 * JSON, and valid input comes back unchanged. */
static void test_string_random_bytes(void **state)
{
    (void)state;
    static const unsigned char pick[] = {0x00, 0x01, 0x1F, 0x20, '"',  '\\', '/',  'a',  0x7F,
                                         0x80, 0xBF, 0xC0, 0xC1, 0xC2, 0xDF, 0xE0, 0xED, 0xEF,
                                         0xF0, 0xF4, 0xF5, 0xFF, 0xA0, 0x9F, 0x8F};
    uint64_t x = 0x9E3779B97F4A7C15u;
    for (int it = 0; it < 20000; it++) {
        char in[24], out[4096];
        size_t n = (size_t)(it % 24);
        for (size_t i = 0; i < n; i++) {
            x ^= x << 13, x ^= x >> 7, x ^= x << 17;
            in[i] = (char)((x >> 8) & 1 ? pick[(x >> 16) % sizeof pick] : (x >> 24) & 0xFF);
        }
        size_t len = roundtrip(in, n, out);
        assert_true(utf8_ok((const unsigned char *)out, len));
        if (utf8_ok((const unsigned char *)in, n)) {
            assert_int_equal(len, n);
            assert_memory_equal(out, in, n);
        }
        /* the sanitiser agrees with the writer, less the NULs it drops */
        char clean[128], nonul[4096];
        size_t m = 0;
        for (size_t i = 0; i < len; i++)
            if (out[i])
                nonul[m++] = out[i];
        assert_int_equal(json_utf8_clean(clean, sizeof clean, in, n), m);
        assert_memory_equal(clean, nonul, m);
        assert_int_equal(json_utf8_valid(in, n), utf8_ok((const unsigned char *)in, n));
    }
}

/* ---- the sanitiser ------------------------------------------------------- */

static void test_utf8_clean(void **state)
{
    (void)state;
    char b[16];
    assert_int_equal(json_utf8_clean(b, sizeof b, "ok\xC3\xA9", 4), 4);
    assert_string_equal(b, "ok\xC3\xA9");
    assert_int_equal(json_utf8_clean(b, sizeof b,
                                     "a\xFF"
                                     "b",
                                     3),
                     5);
    assert_string_equal(b, "a" FFFD "b");
    assert_int_equal(json_utf8_clean(b, sizeof b, "a\0b", 3), 2); /* a NUL cannot be stored in a C string */
    assert_string_equal(b, "ab");
    /* truncation never cuts a character: 'ab' + U+20AC does not fit in 5 */
    assert_int_equal(json_utf8_clean(b, 5, "ab\xE2\x82\xAC", 5), 5);
    assert_string_equal(b, "ab");
    assert_int_equal(json_utf8_clean(b, 6, "ab\xE2\x82\xAC", 5), 5);
    assert_string_equal(b, "ab\xE2\x82\xAC");
    assert_int_equal(json_utf8_clean(NULL, 0, "\xFF\xFF", 2), 6);
    assert_true(json_utf8_valid("plain \xE2\x82\xAC", 9));
    assert_false(json_utf8_valid("\xED\xA0\x80", 3));
    assert_false(json_utf8_valid("\xC0\x80", 2));
    assert_false(json_utf8_valid("\xE2\x82", 2));
}

/* ---- numbers ------------------------------------------------------------- */

static void test_numbers(void **state)
{
    (void)state;
    static const double v[] = {0,
                               -0.0,
                               0.1,
                               0.1 + 0.2,
                               1000,
                               1e300,
                               -1e-300,
                               4.9406564584124654e-324,
                               1.7976931348623157e308,
                               2.0 / 3,
                               123456789012345678.0};
    for (size_t i = 0; i < sizeof v / sizeof *v; i++) {
        json_w w;
        json_init(&w, JSON_COMPACT);
        json_write_num(&w, v[i]);
        const char *t = json_finish(&w, NULL);
        assert_non_null(t);
        assert_true(valid_json(t));
        assert_true(strtod(t, NULL) == v[i]);
        assert_true(signbit(strtod(t, NULL)) == signbit(v[i]));
        json_free(&w);
    }
    char b[JSON_NUM_MAX];
    assert_int_equal(json_fmt_double(b, 0.1), 3);
    assert_string_equal(b, "0.1");
    json_fmt_double(b, 0.1 + 0.2);
    assert_string_equal(b, "0.30000000000000004");
    json_fmt_double(b, 1000);
    assert_string_equal(b, "1000");
}

static void test_non_finite_is_null(void **state)
{
    (void)state;
    json_w w;
    json_init(&w, JSON_SPACED);
    json_open_array(&w);
    json_write_num(&w, NAN);
    json_write_num(&w, INFINITY);
    json_write_numf(&w, "%.6g", -INFINITY);
    json_write_numf(&w, "%.1f", 2.25);
    json_write_numf(&w, "%.6g", 1.0 / 3);
    json_close_array(&w);
    assert_string_equal(json_finish(&w, NULL), "[null, null, null, 2.2, 0.333333]");
    json_free(&w);
}

/* ---- structure ------------------------------------------------------------ */

static void build(json_w *w)
{
    json_open_object(w);
    json_member_str(w, "name", "rig \"A\"");
    json_member_int(w, "n", -3);
    json_write_key(w, "list");
    json_open_array(w);
    json_write_uint(w, 18446744073709551615u);
    json_write_bool(w, 1);
    json_write_null(w);
    json_open_object(w);
    json_close_object(w);
    json_open_array(w);
    json_close_array(w);
    json_close_array(w);
    json_member_bool(w, "ok", 0);
    json_member_num(w, "x", 0.5);
    json_write_key(w, "s");
    json_write_str(w, NULL);
    json_close_object(w);
}

static void test_structure_and_styles(void **state)
{
    (void)state;
    json_w w;
    json_init(&w, JSON_SPACED);
    build(&w);
    assert_string_equal(json_finish(&w, NULL), "{\"name\": \"rig \\\"A\\\"\", \"n\": -3, \"list\": "
                                               "[18446744073709551615, true, null, {}, []], \"ok\": false, "
                                               "\"x\": 0.5, \"s\": null}");
    json_free(&w);
    json_init(&w, JSON_COMPACT);
    build(&w);
    const char *t = json_finish(&w, NULL);
    assert_string_equal(t, "{\"name\":\"rig \\\"A\\\"\",\"n\":-3,\"list\":[18446744073709551615,true,null,{},[]],"
                           "\"ok\":false,\"x\":0.5,\"s\":null}");
    assert_true(valid_json(t));
    json_free(&w);
    /* a separator for one container only */
    json_init(&w, JSON_SPACED);
    json_open_array(&w);
    json_set_separator(&w, ",\n ");
    for (int i = 0; i < 2; i++) {
        json_open_object(&w);
        json_member_int(&w, "a", i);
        json_member_int(&w, "b", i);
        json_close_object(&w);
    }
    json_close_array(&w);
    assert_string_equal(json_finish(&w, NULL), "[{\"a\": 0, \"b\": 0},\n {\"a\": 1, \"b\": 1}]");
    json_free(&w);
}

static void test_large_text_grows(void **state)
{
    (void)state;
    json_w w;
    json_init(&w, JSON_COMPACT);
    json_open_array(&w);
    for (int i = 0; i < 100000; i++)
        json_write_int(&w, i);
    json_close_array(&w);
    const char *t = json_finish(&w, NULL);
    assert_non_null(t);
    assert_int_equal(strlen(t), w.len);
    assert_true(valid_json(t));
    assert_non_null(strstr(t, ",99999]"));
    json_free(&w);
}

/* ---- misuse is an error, never bad text ---------------------------------- */

static void expect_error(json_w *w, ml_status code)
{
    ml_err e = {0};
    assert_null(json_finish(w, &e));
    assert_int_equal(e.code, code);
    assert_true(e.msg[0] != 0);
    json_free(w);
}

static void test_misuse(void **state)
{
    (void)state;
    json_w w;
    json_init(&w, JSON_SPACED); /* a key in an array */
    json_open_array(&w);
    json_write_key(&w, "k");
    json_close_array(&w);
    expect_error(&w, ML_EINVAL);
    json_init(&w, JSON_SPACED); /* a value without its key */
    json_open_object(&w);
    json_write_int(&w, 1);
    json_close_object(&w);
    expect_error(&w, ML_EINVAL);
    json_init(&w, JSON_SPACED); /* a key without its value */
    json_open_object(&w);
    json_write_key(&w, "k");
    json_close_object(&w);
    expect_error(&w, ML_EINVAL);
    json_init(&w, JSON_SPACED); /* the wrong close */
    json_open_object(&w);
    json_close_array(&w);
    expect_error(&w, ML_EINVAL);
    json_init(&w, JSON_SPACED); /* left open */
    json_open_array(&w);
    expect_error(&w, ML_EINVAL);
    json_init(&w, JSON_SPACED); /* nothing written */
    expect_error(&w, ML_EINVAL);
    json_init(&w, JSON_SPACED); /* two top-level values */
    json_write_int(&w, 1);
    json_write_int(&w, 2);
    expect_error(&w, ML_EINVAL);
    json_init(&w, JSON_SPACED); /* too deep */
    for (int i = 0; i <= JSON_MAX_DEPTH; i++)
        json_open_array(&w);
    expect_error(&w, ML_EINVAL);
}

static void test_caller_buffer_overflow(void **state)
{
    (void)state;
    char b[12];
    json_w w;
    json_init_buf(&w, JSON_SPACED, b, sizeof b);
    json_open_object(&w);
    json_member_str(&w, "key", "a long value");
    json_close_object(&w);
    assert_int_equal(strlen(b), sizeof b - 1); /* a terminated prefix */
    expect_error(&w, ML_ERANGE);
    json_init_buf(&w, JSON_SPACED, b, sizeof b);
    json_open_object(&w);
    json_member_int(&w, "k", 12);
    json_close_object(&w);
    assert_string_equal(json_finish(&w, NULL), "{\"k\": 12}");
    assert_ptr_equal(json_finish(&w, NULL), b);
    json_free(&w);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_string_quotes_backslashes),
        cmocka_unit_test(test_string_control_characters),
        cmocka_unit_test(test_string_valid_utf8_kept),
        cmocka_unit_test(test_string_invalid_utf8_replaced),
        cmocka_unit_test(test_string_overlong_and_surrogates),
        cmocka_unit_test(test_string_random_bytes),
        cmocka_unit_test(test_utf8_clean),
        cmocka_unit_test(test_numbers),
        cmocka_unit_test(test_non_finite_is_null),
        cmocka_unit_test(test_structure_and_styles),
        cmocka_unit_test(test_large_text_grows),
        cmocka_unit_test(test_misuse),
        cmocka_unit_test(test_caller_buffer_overflow),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
