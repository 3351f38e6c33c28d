/*
 * login.c - the operator's login name (see login.h).
 */
#include "app/login.h"

#include <pwd.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

const char *login_name(char *buf, size_t len)
{
    const char *u = getenv("USER");
    if (!u || !*u) {
        const struct passwd *pw = getpwuid(geteuid());
        u = pw && pw->pw_name && *pw->pw_name ? pw->pw_name : "unknown";
    }
    snprintf(buf, len, "%s", u);
    return buf;
}
