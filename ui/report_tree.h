/*
 * report_tree.h - stored JSON (a diagnosis, an identification, a rig
 * descriptor) rendered as HTML tables, generically.
 *
 * The report shows what a stored report contains, not what this file
 * expects it to contain: objects become two-column tables, arrays of
 * objects become one table with a column per member (the union over the
 * rows, in order of first appearance), arrays of scalars a list, numbers
 * four significant digits (whole ones in full), a pair of numbers (the
 * [lo, hi] of an interval) as "lo ... hi".  So a field that `diagnose` or `identify` adds later
 * shows up without a change here.  All text is escaped by ui/svg.
 *
 * The tree comes from store_json_tree() (db/store.h): node 0 the root,
 * parents before children.
 */
#ifndef ML_REPORT_TREE_H
#define ML_REPORT_TREE_H

#include <stddef.h>

#include "db/store.h"
#include "ui/svg.h"

typedef struct report_tree {
    const store_json_node *node;
    size_t n;
    int *first, *next; /* first child and next sibling of each node, -1: none */
} report_tree;

/* Index the children of nodes[0..n); 0 or -1 on out of memory. */
int report_tree_init(report_tree *t, const store_json_node *nodes, size_t n);
void report_tree_free(report_tree *t);

/* The child of node `at` named key (an object member), or -1. */
int report_tree_child(const report_tree *t, int at, const char *key);
/* Its number (NAN if absent or not a number) / text (NULL if not text). */
double report_tree_num(const report_tree *t, int at, const char *key);
const char *report_tree_text(const report_tree *t, int at, const char *key);

/* Append node `at` as HTML (a table, a list or a value). */
void report_tree_html(const report_tree *t, int at, svg_out *o);

/* Append a number the way the report prints numbers: whole numbers below
 * 1e9 in full, others %.4g, a dash if not finite. */
void report_tree_num_html(svg_out *o, double v);

#endif
