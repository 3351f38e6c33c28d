/*
 * test_svg.c - the markup writer: escaping in one place, numbers, growth.
 *
 * Guards: the five XML specials, invalid UTF-8 and control bytes in text and attributes
 * (an operator name or a note must never open a tag), non-finite numbers
 * written as 0 rather than "nan" (which would break the SVG), ids unique per
 * buffer, and output larger than any internal chunk kept whole.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "ui/svg.h"

static void test_escaping(void **state)
{
    (void)state;
    svg_out o;
    svg_init(&o);
    svg_text_escaped(&o, "<script>alert('x' & \"y\")</script>\x01\tok\n");
    assert_string_equal(o.buf, "&lt;script&gt;alert(&#39;x&#39; &amp; &quot;y&quot;)&lt;/script&gt; \tok\n");
    svg_free(&o);
    svg_init(&o);
    svg_text(&o, 1, 2, SVG_END, 10, "#000", "a<b");
    assert_non_null(strstr(o.buf, ">a&lt;b</text>"));
    assert_non_null(strstr(o.buf, "text-anchor=\"end\""));
    assert_false(svg_failed(&o));
    svg_free(&o);
    svg_init(&o);
    svg_text_escaped(&o, "a\xff<\xc3\xa9");
    assert_string_equal(o.buf, "a\xef\xbf\xbd&lt;\xc3\xa9"); /* bad byte -> U+FFFD; e-acute kept */
    svg_free(&o);
}

static void test_numbers_and_ids(void **state)
{
    (void)state;
    svg_out o;
    svg_init(&o);
    svg_num(&o, NAN);
    svg_printf(&o, " ");
    svg_num(&o, 1.005);
    svg_printf(&o, " ");
    svg_num(&o, -INFINITY);
    assert_string_equal(o.buf, "0.00 1.00 0.00");
    char a[16], b[16];
    svg_new_id(&o, "clip", a, sizeof a);
    svg_new_id(&o, "clip", b, sizeof b);
    assert_string_not_equal(a, b);
    svg_free(&o);
}

static void test_growth(void **state)
{
    (void)state;
    svg_out o;
    svg_init(&o);
    char big[3000];
    memset(big, 'a', sizeof big - 1);
    big[sizeof big - 1] = 0;
    for (int i = 0; i < 100; i++)
        svg_printf(&o, "%s", big);
    assert_int_equal(o.len, 100 * (sizeof big - 1));
    assert_int_equal(strlen(o.buf), o.len);
    svg_free(&o);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_escaping),
        cmocka_unit_test(test_numbers_and_ids),
        cmocka_unit_test(test_growth),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
