/*
 * phasor_testcsv.c - see phasor_testcsv.h (test helper, not product code).
 */
#include "tests/helpers/phasor_testcsv.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

dataset *phasor_testcsv_read_gz(const char *path, ml_err *e)
{
    char cmd[1024];
    snprintf(cmd, sizeof cmd, "gzip -dc '%s'", path);
    FILE *f = popen(cmd, "r");
    if (!f) {
        ml_err_set(e, ML_EIO, "%s: cannot run gzip", path);
        return NULL;
    }
    dataset *d = ds_new();
    char line[4096];
    int lineno = 0, header = 0, ncol = 0;
    ds_run *run = NULL;
    ds_step *step = NULL;
    while (d && fgets(line, sizeof line, f)) {
        lineno++;
        if (line[0] == '#') {
            if (strncmp(line, "# sample_rate_hz=", 17) == 0)
                d->sample_rate_hz = atof(line + 17);
            continue;
        }
        if (!header) {
            header = 1;
            for (char *tok = strtok(line, ",\r\n"); tok; tok = strtok(NULL, ",\r\n"), ncol++)
                if (ncol >= 11 && d->nextra < DS_MAX_EXTRA)
                    snprintf(d->extra_name[d->nextra++], DS_NAME_LEN, "%s", tok);
            continue;
        }
        char *c[16];
        int k = 0;
        for (char *tok = strtok(line, ",\r\n"); tok && k < 16; tok = strtok(NULL, ",\r\n"))
            c[k++] = tok;
        if (k != ncol) {
            ml_err_set(e, ML_EPARSE, "%s line %d: %d columns", path, lineno, k);
            ds_free(d), d = NULL;
            break;
        }
        int rn = atoi(c[0]), sn = atoi(c[2]);
        if (!run || run->run_no != rn) {
            int t = mount_test_parse(c[1], 1);
            run = ds_add_run(d, rn, (mount_test)(t < 0 ? 0 : t));
            step = NULL;
        }
        if (!step || step->step_no != sn)
            step = ds_add_step(run, sn, atof(c[3]), atof(c[4]), atof(c[5]), atof(c[6]));
        double ex[DS_MAX_EXTRA];
        for (int j = 0; j < d->nextra; j++)
            ex[j] = atof(c[11 + j]);
        ds_add_sample(d, step, atof(c[7]), atof(c[8]), atof(c[9]), atof(c[10]), ex);
    }
    pclose(f);
    if (d && ds_count_steps(d) == 0) {
        ml_err_set(e, ML_EIO, "%s: no data", path);
        ds_free(d), d = NULL;
    }
    return d;
}
