/*
 * ml_err.c - messages and exit codes for the project's one error type.
 */
#include "ml_err.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

static const char *const status_text[ML_STATUS_COUNT] = {
    [ML_OK] = "ok",
    [ML_EINVAL] = "bad argument",
    [ML_ERANGE] = "value out of range",
    [ML_EPARSE] = "malformed input",
    [ML_EINTERLOCK] = "refused by an interlock",
    [ML_ENOTFOUND] = "not found",
    [ML_ENOMEM] = "out of memory",
    [ML_EIO] = "input/output error",
    [ML_ETIMEOUT] = "timed out",
    [ML_EPROTO] = "protocol error",
    [ML_ELINK] = "link lost",
    [ML_EDB] = "store error",
    [ML_ENUMERIC] = "numerical failure",
    [ML_ELIMIT] = "limit tripped",
    [ML_ECANCEL] = "cancelled",
};

ml_status ml_err_set(ml_err *e, ml_status code, const char *fmt, ...)
{
    if (e) {
        va_list ap;
        e->code = code;
        va_start(ap, fmt);
        vsnprintf(e->msg, sizeof e->msg, fmt, ap);
        va_end(ap);
    }
    return code;
}

ml_status ml_err_prefix(ml_err *e, const char *fmt, ...)
{
    if (!e)
        return ML_OK;
    char head[ML_ERR_MSG], old[ML_ERR_MSG];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(head, sizeof head, fmt, ap);
    va_end(ap);
    memcpy(old, e->msg, sizeof old);
    snprintf(e->msg, sizeof e->msg, "%s%s", head, old);
    return e->code;
}

const char *ml_status_str(ml_status code)
{
    if ((int)code < 0 || code >= ML_STATUS_COUNT)
        return "unknown error";
    return status_text[code];
}

int ml_status_exit(ml_status code)
{
    switch (code) {
    case ML_OK:
        return 0;
    case ML_EINVAL:
    case ML_ERANGE:
    case ML_EPARSE:
    case ML_EINTERLOCK:
    case ML_ENOTFOUND:
        return 2;
    default:
        return 1;
    }
}
