/*
 * test_report_tree.c - stored JSON rendered generically (ui/report_tree),
 * parsed by the store's json_tree (db/store.h).
 *
 * Guards: a field the report code has never heard of (as `diagnose` grows
 * new ones: a verdict "unexplained", a share, nested lists) still shows, with
 * its value; arrays of objects become one table with the union of their
 * members as columns; [lo, hi] pairs print as intervals; text from the store
 * is escaped; lookups by key; malformed JSON refused with ML_EPARSE.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "db/store.h"
#include "tests/helpers/test_tmpdir.h"
#include "ui/report_tree.h"

static store *st;

static int setup(void **state)
{
    (void)state;
    if (test_tmpdir_setup("test_report_tree") != 0)
        return -1;
    ml_err e = {0};
    return store_open(&st, test_tmpdir_path("t.db"), 0, &e) == ML_OK ? 0 : -1;
}

static int teardown(void **state)
{
    (void)state;
    store_close(st);
    return test_tmpdir_teardown();
}

static char *render(const char *json, report_tree *t, store_json_node **nodes, size_t *n)
{
    ml_err e = {0};
    assert_int_equal(store_json_tree(st, json, nodes, n, &e), ML_OK);
    assert_int_equal(report_tree_init(t, *nodes, *n), 0);
    svg_out o;
    svg_init(&o);
    report_tree_html(t, 0, &o);
    assert_false(svg_failed(&o));
    return o.buf;
}

static void test_unknown_fields_show(void **state)
{
    (void)state;
    const char *js = "{\"verdict\": \"unexplained\", \"unexplained_share\": 0.3125, "
                     "\"where\": [{\"test\": \"stiffness\", \"freq_hz\": [40, 80]}, "
                     "{\"test\": \"actuator\", \"what\": \"gain <falls> & lags\"}], "
                     "\"flags\": [true, null], \"nested\": {\"deeper\": {\"k\": 7}}}";
    report_tree t;
    store_json_node *nodes;
    size_t n;
    char *html = render(js, &t, &nodes, &n);
    assert_non_null(strstr(html, "<th>unexplained_share</th><td>0.3125</td>"));
    assert_non_null(strstr(html, "<th>verdict</th><td>unexplained</td>"));
    /* one table for the array of objects, with the union of columns in order */
    assert_non_null(strstr(html, "<tr><th>test</th><th>freq_hz</th><th>what</th></tr>"));
    assert_non_null(strstr(html, "<td>40 &hellip; 80</td>"));
    assert_non_null(strstr(html, "gain &lt;falls&gt; &amp; lags"));
    assert_non_null(strstr(html, "yes, &ndash;"));
    assert_non_null(strstr(html, "<th>k</th><td>7</td>"));
    assert_int_equal(report_tree_num(&t, 0, "unexplained_share"), 0.3125);
    assert_string_equal(report_tree_text(&t, 0, "verdict"), "unexplained");
    assert_true(isnan(report_tree_num(&t, 0, "verdict")));
    assert_int_equal(report_tree_child(&t, 0, "absent"), -1);
    free(html);
    report_tree_free(&t);
    store_json_free(nodes, n);
}

static void test_malformed(void **state)
{
    (void)state;
    store_json_node *nodes = NULL;
    size_t n = 0;
    ml_err e = {0};
    assert_int_equal(store_json_tree(st, "{\"a\": [1, 2", &nodes, &n, &e), ML_EPARSE);
    assert_null(nodes);
    assert_int_equal(n, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_unknown_fields_show),
        cmocka_unit_test(test_malformed),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
