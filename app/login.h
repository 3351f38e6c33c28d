/*
 * login.h - who is at the rig: the operator recorded with a session when
 * none is given (`--operator`, `:operator NAME`, a file's metadata).
 *
 * A console started by a service, a container or `env -i` has no $USER;
 * the session's operator was then blank.  The name comes from $USER when
 * it is set and not empty, else from the password database's entry for
 * the effective user (getpwuid(geteuid())), else "unknown".
 *
 * Usage:
 *     char who[LOGIN_NAME_LEN];
 *     spec.operator_ = login_name(who, sizeof who);
 */
#ifndef ML_LOGIN_H
#define ML_LOGIN_H

#include <stddef.h>

/* Room for any name login_name writes (longer ones are cut). */
#define LOGIN_NAME_LEN 256

/* The operator's name into buf[len] (len > 0), never empty; returns buf. */
const char *login_name(char *buf, size_t len);

#endif
