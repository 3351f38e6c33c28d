/*
 * pty.c - pseudo-terminals through plain termios.
 */
#include "drivers/pty.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

ml_status pty_set_raw(int fd, ml_err *e)
{
    struct termios t;
    if (tcgetattr(fd, &t) != 0)
        return ml_err_set(e, ML_EIO, "tcgetattr: %s", strerror(errno));
    cfmakeraw(&t);
    t.c_cflag |= CLOCAL | CREAD;
    t.c_cflag &= ~(tcflag_t)CRTSCTS;
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    if (tcsetattr(fd, TCSANOW, &t) != 0)
        return ml_err_set(e, ML_EIO, "tcsetattr: %s", strerror(errno));
    return ML_OK;
}

ml_status pty_open_pair(int *master, int *keep, char *path, size_t len, ml_err *e)
{
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0)
        return ml_err_set(e, ML_EIO, "posix_openpt: %s", strerror(errno));
    if (grantpt(m) != 0 || unlockpt(m) != 0 || ptsname_r(m, path, len) != 0) {
        ml_err_set(e, ML_EIO, "grantpt/unlockpt/ptsname: %s", strerror(errno));
        close(m);
        return ML_EIO;
    }
    int s = open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (s < 0) {
        ml_err_set(e, ML_EIO, "open %s: %s", path, strerror(errno));
        close(m);
        return ML_EIO;
    }
    if (pty_set_raw(s, e) != ML_OK || fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK) != 0 ||
        fcntl(m, F_SETFD, FD_CLOEXEC) != 0) {
        ml_err_prefix(e, "pty %s: ", path);
        close(s);
        close(m);
        return ML_EIO;
    }
    *master = m;
    *keep = s;
    return ML_OK;
}

ml_status pty_open(const char *path, int *fd, ml_err *e)
{
    int f = open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (f < 0)
        return ml_err_set(e, errno == ENOENT ? ML_ENOTFOUND : ML_EIO, "open %s: %s", path, strerror(errno));
    if (!isatty(f)) {
        close(f);
        return ml_err_set(e, ML_EINVAL, "open %s: not a terminal", path);
    }
    if (pty_set_raw(f, e) != ML_OK) {
        close(f);
        return ml_err_prefix(e, "%s: ", path);
    }
    tcflush(f, TCIFLUSH);
    *fd = f;
    return ML_OK;
}

int pty_is_pty(const char *path)
{
    if (strncmp(path, "/dev/pts/", 9) == 0)
        return 1;
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISCHR(st.st_mode))
        return 0;
    /* Linux: Unix98 pty slaves are majors 136..143 (the /dev/pts range). */
    unsigned maj = (unsigned)(st.st_rdev >> 8) & 0xFFFu;
    return maj >= 136 && maj <= 143;
}

ssize_t pty_read(int fd, void *buf, size_t n, ml_err *e)
{
    ssize_t r = read(fd, buf, n);
    if (r > 0)
        return r;
    if (r == 0) {
        /* Raw mode with VMIN = VTIME = 0 reads 0 both for "nothing yet" and
         * for a slave whose master has gone (Linux); only poll tells them apart. */
        struct pollfd p = {fd, POLLIN, 0};
        if (poll(&p, 1, 0) == 1 && (p.revents & (POLLHUP | POLLERR))) {
            ml_err_set(e, ML_ELINK, "the port hung up (the other end closed or died)");
            return -1;
        }
        return 0;
    }
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)
        return 0;
    ml_err_set(e, errno == EIO ? ML_ELINK : ML_EIO, "read: %s", strerror(errno));
    return -1;
}

ssize_t pty_write(int fd, const void *buf, size_t n, ml_err *e)
{
    ssize_t r = write(fd, buf, n);
    if (r >= 0)
        return r;
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)
        return 0;
    ml_err_set(e, errno == EIO ? ML_ELINK : ML_EIO, "write: %s", strerror(errno));
    return -1;
}

void pty_close(int fd)
{
    if (fd >= 0)
        close(fd);
}
