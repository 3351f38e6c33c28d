/*
 * phasor_testcsv.c - see phasor_testcsv.h (test helper, not product code).
 */
#include "tests/helpers/phasor_testcsv.h"

#include <stdio.h>
#include <stdlib.h>

#include "db/rawcsv.h"

dataset *phasor_testcsv_read_gz(const char *path, ml_err *e)
{
    char cmd[1024];
    snprintf(cmd, sizeof cmd, "gzip -dc '%s'", path);
    FILE *f = popen(cmd, "r");
    if (!f) {
        ml_err_set(e, ML_EIO, "%s: cannot run gzip", path);
        return NULL;
    }
    dataset *d = NULL;
    ml_status s = rawcsv_read(f, path, &d, e);
    if (pclose(f) != 0 && s == ML_OK) {
        ds_free(d);
        ml_err_set(e, ML_EIO, "%s: gzip -dc failed", path);
        return NULL;
    }
    return s == ML_OK ? d : NULL;
}

const char *phasor_testcsv_data_path(const char *name, char *buf, size_t len)
{
    const char *dir = getenv("MOUNTLAB_TESTDATA");
    snprintf(buf, len, "%s/%s", dir && *dir ? dir : "tests/data", name);
    return buf;
}
