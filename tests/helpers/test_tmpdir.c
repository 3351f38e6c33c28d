/*
 * test_tmpdir.c - the test programs' private temporary folder.
 */
#include "tests/helpers/test_tmpdir.h"

#include <stdio.h>
#include <stdlib.h>

static char dir[256];

int test_tmpdir_setup(const char *name)
{
    snprintf(dir, sizeof dir, "/tmp/%s.XXXXXX", name);
    return mkdtemp(dir) ? 0 : -1;
}

int test_tmpdir_teardown(void)
{
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    return system(cmd) == 0 ? 0 : -1;
}

const char *test_tmpdir_path(const char *name)
{
    static char p[512];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    return p;
}
