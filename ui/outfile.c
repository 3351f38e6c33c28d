/*
 * outfile.c - temporary file, then rename (outfile.h).
 */
#include "ui/outfile.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

ml_status outfile_open(outfile *of, const char *path, ml_err *e)
{
    memset(of, 0, sizeof *of);
    of->path = path;
    if (!path || !*path)
        return ml_err_set(e, ML_EINVAL, "no output file given");
    if (strcmp(path, "-") == 0) {
        of->f = stdout;
        return ML_OK;
    }
    size_t n = strlen(path) + 32;
    of->tmp = malloc(n);
    if (!of->tmp)
        return ml_err_set(e, ML_ENOMEM, "out of memory");
    snprintf(of->tmp, n, "%s.tmp%ld", path, (long)getpid());
    of->f = fopen(of->tmp, "wbx");
    if (!of->f) {
        int err = errno;
        free(of->tmp);
        of->tmp = NULL;
        return ml_err_set(e, ML_EIO, "cannot write %s: %s", path, strerror(err));
    }
    return ML_OK;
}

ml_status outfile_commit(outfile *of, ml_err *e)
{
    if (!of->tmp) {
        int bad = fflush(of->f) != 0 || ferror(of->f);
        return bad ? ml_err_set(e, ML_EIO, "write to stdout failed: %s", strerror(errno)) : ML_OK;
    }
    int bad = ferror(of->f);
    int err = bad ? EIO : 0;
    if (fclose(of->f) != 0 && !bad) {
        bad = 1;
        err = errno;
    }
    of->f = NULL;
    if (!bad && rename(of->tmp, of->path) != 0) {
        bad = 1;
        err = errno;
    }
    if (bad)
        unlink(of->tmp);
    free(of->tmp);
    of->tmp = NULL;
    return bad ? ml_err_set(e, ML_EIO, "write %s: %s", of->path, strerror(err)) : ML_OK;
}

void outfile_abort(outfile *of)
{
    if (of->tmp) {
        if (of->f)
            fclose(of->f);
        unlink(of->tmp);
        free(of->tmp);
    }
    of->f = NULL;
    of->tmp = NULL;
}
