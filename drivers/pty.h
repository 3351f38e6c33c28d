/*
 * pty.h - the termios transport: pseudo-terminal pairs and raw tty fds.
 *
 * libserialport refuses pseudo-terminals by design, so the virtual rig and
 * anything else on a pty go through here: plain POSIX termios, raw mode
 * (8 bits, no echo, no line discipline, no flow control), O_NONBLOCK.
 * Used by drivers/rig.c (which creates the pair and serves the master) and
 * drivers/link.c (which opens the slave by path, as it would any port).
 *
 * Reads and writes never block; a hangup (the other end closed or died) is
 * reported as ML_ELINK so the link can tell "gone" from "nothing yet".
 */
#ifndef ML_PTY_H
#define ML_PTY_H

#include <stddef.h>
#include <sys/types.h>

#include "core/ml_err.h"

/* Create a pty pair (posix_openpt, grantpt, unlockpt, ptsname_r), set the
 * slave side raw, and return the master fd (O_NONBLOCK, close-on-exec) and
 * the slave's path in path[len].  *keep gets an fd on the slave that the
 * caller keeps open for the pair's life: without it the master reads EIO
 * and polls POLLHUP whenever no client has the slave open. */
ml_status pty_open_pair(int *master, int *keep, char *path, size_t len, ml_err *e);

/* Open a tty device by path, raw, O_NONBLOCK, O_NOCTTY, input flushed (stale
 * bytes from before we came are not ours).  ML_ENOTFOUND if it does not
 * exist, ML_EIO otherwise (OS text in the message). */
ml_status pty_open(const char *path, int *fd, ml_err *e);

/* Put fd in raw mode. */
ml_status pty_set_raw(int fd, ml_err *e);

/* 1 if path names a pseudo-terminal slave (under /dev/pts/, or a tty whose
 * device is a pty), else 0.  Never opens anything that is not a tty. */
int pty_is_pty(const char *path);

/* Non-blocking read/write.  Return bytes moved (0: nothing now), or -1 with
 * *e set: ML_ELINK on hangup (EIO), ML_EIO on other failures. */
ssize_t pty_read(int fd, void *buf, size_t n, ml_err *e);
ssize_t pty_write(int fd, const void *buf, size_t n, ml_err *e);

void pty_close(int fd);

#endif
