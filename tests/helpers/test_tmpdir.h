/*
 * test_tmpdir.h - a private temporary folder per test program, for the
 * tests that work on real files (SQLite stores, CSVs).
 */
#ifndef ML_TEST_TMPDIR_H
#define ML_TEST_TMPDIR_H

/* cmocka group setup/teardown: make /tmp/<name>.XXXXXX, remove it after. */
int test_tmpdir_setup(const char *name);
int test_tmpdir_teardown(void);

/* dir/name in that folder (a static buffer, valid until the next call). */
const char *test_tmpdir_path(const char *name);

#endif
