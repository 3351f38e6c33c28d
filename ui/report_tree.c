/*
 * report_tree.c - generic HTML for stored JSON (report_tree.h).
 */
#include "ui/report_tree.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

int report_tree_init(report_tree *t, const store_json_node *nodes, size_t n)
{
    memset(t, 0, sizeof *t);
    t->node = nodes;
    t->n = n;
    t->first = malloc((n ? n : 1) * sizeof *t->first);
    t->next = malloc((n ? n : 1) * sizeof *t->next);
    int *last = malloc((n ? n : 1) * sizeof *last);
    if (!t->first || !t->next || !last) {
        free(last);
        report_tree_free(t);
        return -1;
    }
    for (size_t i = 0; i < n; i++)
        t->first[i] = t->next[i] = last[i] = -1;
    for (size_t i = 0; i < n; i++) {
        int p = nodes[i].parent;
        if (p < 0 || (size_t)p >= n)
            continue;
        if (last[p] < 0)
            t->first[p] = (int)i;
        else
            t->next[last[p]] = (int)i;
        last[p] = (int)i;
    }
    free(last);
    return 0;
}

void report_tree_free(report_tree *t)
{
    free(t->first);
    free(t->next);
    t->first = t->next = NULL;
}

int report_tree_child(const report_tree *t, int at, const char *key)
{
    if (at < 0 || (size_t)at >= t->n)
        return -1;
    for (int c = t->first[at]; c >= 0; c = t->next[c])
        if (strcmp(t->node[c].key, key) == 0)
            return c;
    return -1;
}

double report_tree_num(const report_tree *t, int at, const char *key)
{
    int c = report_tree_child(t, at, key);
    return c >= 0 && t->node[c].type == STORE_JSON_NUMBER ? t->node[c].num : NAN;
}

const char *report_tree_text(const report_tree *t, int at, const char *key)
{
    int c = report_tree_child(t, at, key);
    return c >= 0 && t->node[c].type == STORE_JSON_TEXT ? t->node[c].text : NULL;
}

void report_tree_num_html(svg_out *o, double v)
{
    if (isfinite(v) && v == floor(v) && fabs(v) < 1e9)
        svg_printf(o, "%.0f", v); /* counts, rates, ids: whole */
    else if (isfinite(v))
        svg_printf(o, "%.4g", v);
    else
        svg_printf(o, "&ndash;");
}

static int is_scalar(const store_json_node *n)
{
    return n->type != STORE_JSON_ARRAY && n->type != STORE_JSON_OBJECT;
}

static void scalar(const store_json_node *n, svg_out *o)
{
    switch (n->type) {
    case STORE_JSON_NULL:
        svg_printf(o, "&ndash;");
        break;
    case STORE_JSON_TRUE:
        svg_printf(o, "yes");
        break;
    case STORE_JSON_FALSE:
        svg_printf(o, "no");
        break;
    case STORE_JSON_NUMBER:
        report_tree_num_html(o, n->num);
        break;
    case STORE_JSON_TEXT:
        svg_text_escaped(o, n->text);
        break;
    default:
        break;
    }
}

/* Whether every child of at is of type ty (and there is one). */
static int all_children(const report_tree *t, int at, store_json_type ty)
{
    int any = 0;
    for (int c = t->first[at]; c >= 0; c = t->next[c]) {
        if (t->node[c].type != ty)
            return 0;
        any = 1;
    }
    return any;
}

static void array_of_objects(const report_tree *t, int at, svg_out *o)
{
    /* columns: the union of the members' names, in order of first appearance */
    enum { MAX_COLS = 24 };
    const char *col[MAX_COLS];
    int ncol = 0;
    for (int r = t->first[at]; r >= 0; r = t->next[r])
        for (int c = t->first[r]; c >= 0; c = t->next[c]) {
            int k = 0;
            while (k < ncol && strcmp(col[k], t->node[c].key) != 0)
                k++;
            if (k == ncol && ncol < MAX_COLS)
                col[ncol++] = t->node[c].key;
        }
    svg_printf(o, "<table class=\"tree\"><thead><tr>");
    for (int k = 0; k < ncol; k++) {
        svg_printf(o, "<th>");
        svg_text_escaped(o, col[k]);
        svg_printf(o, "</th>");
    }
    svg_printf(o, "</tr></thead><tbody>\n");
    for (int r = t->first[at]; r >= 0; r = t->next[r]) {
        svg_printf(o, "<tr>");
        for (int k = 0; k < ncol; k++) {
            svg_printf(o, "<td>");
            int c = report_tree_child(t, r, col[k]);
            if (c >= 0)
                report_tree_html(t, c, o);
            svg_printf(o, "</td>");
        }
        svg_printf(o, "</tr>\n");
    }
    svg_printf(o, "</tbody></table>\n");
}

static int is_interval(const report_tree *t, int at)
{
    int c = t->first[at];
    return t->node[at].type == STORE_JSON_ARRAY && c >= 0 && t->next[c] >= 0 && t->next[t->next[c]] < 0 &&
           t->node[c].type == STORE_JSON_NUMBER && t->node[t->next[c]].type == STORE_JSON_NUMBER;
}

void report_tree_html(const report_tree *t, int at, svg_out *o)
{
    if (at < 0 || (size_t)at >= t->n)
        return;
    const store_json_node *n = &t->node[at];
    if (is_scalar(n)) {
        scalar(n, o);
        return;
    }
    if (t->first[at] < 0) {
        svg_printf(o, "<span class=\"none\">none</span>");
        return;
    }
    if (n->type == STORE_JSON_ARRAY && all_children(t, at, STORE_JSON_OBJECT)) {
        array_of_objects(t, at, o);
        return;
    }
    if (n->type == STORE_JSON_ARRAY) {
        int c = t->first[at];
        if (is_interval(t, at)) {
            report_tree_num_html(o, t->node[c].num);
            svg_printf(o, " &hellip; ");
            report_tree_num_html(o, t->node[t->next[c]].num);
            return;
        }
        for (int k = 0; c >= 0; c = t->next[c], k++) {
            if (k)
                svg_printf(o, ", ");
            report_tree_html(t, c, o);
        }
        return;
    }
    svg_printf(o, "<table class=\"kv\">");
    for (int c = t->first[at]; c >= 0; c = t->next[c]) {
        svg_printf(o, "<tr><th>");
        svg_text_escaped(o, t->node[c].key);
        svg_printf(o, "</th><td>");
        report_tree_html(t, c, o);
        svg_printf(o, "</td></tr>");
    }
    svg_printf(o, "</table>\n");
}
