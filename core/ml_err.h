/*
 * ml_err.h - the one error type of mountlab's libraries.
 *
 * Every fallible function in core/, drivers/, db/ and ui/ returns an
 * ml_status and, where it can say more, fills a caller-owned ml_err with a
 * human sentence naming what went wrong and where ("line 12: freq_hz is not
 * a number", "open /dev/ttyACM0: Permission denied").  The OS's or SQLite's
 * own text is appended to the message by the layer that saw it; callers
 * never need errno afterwards.  Library code never prints and never exits:
 * only main() turns an ml_status into an exit code (ml_status_exit()).
 *
 * Usage:
 *     ml_err e = {0};
 *     if (store_open(&st, path, 0, &e) != ML_OK)
 *         return cli_fail(&e);   // ui/: "mountlab: <e.msg>" on stderr, exit 1 or 2
 */
#ifndef ML_ERR_H
#define ML_ERR_H

#include <stddef.h>

typedef enum ml_status {
    ML_OK = 0,     /* success */
    ML_EINVAL,     /* bad argument or input: a refusal (cli.md exit 2) */
    ML_ERANGE,     /* a number outside its physical or declared bounds (exit 2) */
    ML_EPARSE,     /* malformed text: CSV, script, H(s), key=value (exit 2) */
    ML_EINTERLOCK, /* a set-point refused by an interlock before anything moved (exit 2) */
    ML_ENOTFOUND,  /* no such session, port, effect, parameter (exit 2) */
    ML_ENOMEM,     /* allocation failed (exit 1) */
    ML_EIO,        /* an OS call failed; msg carries strerror (exit 1) */
    ML_ETIMEOUT,   /* no answer in time: rig silent, ack missing (exit 1) */
    ML_EPROTO,     /* the peer broke the protocol: version, capability (exit 1) */
    ML_ELINK,      /* the link was lost: port vanished, rig died (exit 1) */
    ML_EDB,        /* the store failed; msg carries SQLite's text (exit 1) */
    ML_ENUMERIC,   /* a numerical method failed to converge or is singular (exit 1) */
    ML_ELIMIT,     /* a run-time abort limit tripped mid-sweep (exit 1) */
    ML_ECANCEL,    /* the operator or a signal stopped the work (exit 1) */
    ML_STATUS_COUNT
} ml_status;

#define ML_ERR_MSG 512

typedef struct ml_err {
    ml_status code;
    char msg[ML_ERR_MSG];
} ml_err;

/* Record code and a printf-style message in *e (e may be NULL: then only the
 * code is returned).  Returns code, so `return ml_err_set(e, ML_EINVAL, ...)`
 * reads naturally.  An existing message is replaced. */
ml_status ml_err_set(ml_err *e, ml_status code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* Prefix the existing message with context ("import data.csv: " + msg).
 * Returns e->code (ML_OK if e is NULL). */
ml_status ml_err_prefix(ml_err *e, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* A fixed English phrase for each status ("bad argument", "link lost"). */
const char *ml_status_str(ml_status code);

/* The process exit status cli.md assigns to a status: 0 for ML_OK, 2 for a
 * refusal (EINVAL, ERANGE, EPARSE, EINTERLOCK, ENOTFOUND), 1 otherwise. */
int ml_status_exit(ml_status code);

#endif
