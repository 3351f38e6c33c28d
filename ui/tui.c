/*
 * tui.c - curses behind tui.h: screen setup, signals, keys, colour roles.
 *
 * Process-wide state by necessity: curses has one screen and signals have
 * one handler.  Signal handlers only write one byte to a non-blocking
 * self-pipe (async-signal-safe); the event loop reads it through
 * tui_signals().  The fatal-signal handler is the one exception: it calls
 * endwin() so that a crash does not leave the operator's terminal raw, then
 * re-raises the signal with the default action.
 */
#include "ui/tui.h"

#include <curses.h>
#include <errno.h>
#include <fcntl.h>
#include <langinfo.h>
#include <locale.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <unistd.h>

static struct {
    int open;
    int unicode, colour;
    int pipe[2];
    SCREEN *scr;
    attr_t attr[TUI_ROLE_COUNT];
    struct sigaction old[8];
} T = {.pipe = {-1, -1}};

static const int caught[] = {SIGINT, SIGTERM, SIGHUP, SIGWINCH, SIGSEGV, SIGBUS, SIGFPE, SIGABRT};
#define NCAUGHT (int)(sizeof caught / sizeof caught[0])

static void on_signal(int sig)
{
    int saved = errno;
    char c = sig == SIGWINCH ? 'w' : sig == SIGINT ? 'i' : 'q';
    if (T.pipe[1] >= 0 && write(T.pipe[1], &c, 1) < 0) {
        /* pipe full: a byte of the same kind is already waiting */
    }
    errno = saved;
}

static void on_fatal(int sig)
{
    if (T.open)
        endwin();
    signal(sig, SIG_DFL);
    raise(sig);
}

static void install_signals(void)
{
    for (int i = 0; i < NCAUGHT; i++) {
        struct sigaction sa;
        memset(&sa, 0, sizeof sa);
        sigemptyset(&sa.sa_mask);
        int fatal = i >= 4;
        sa.sa_handler = fatal ? on_fatal : on_signal;
        sa.sa_flags = fatal ? SA_RESETHAND : SA_RESTART;
        sigaction(caught[i], &sa, &T.old[i]);
    }
}

static void restore_signals(void)
{
    for (int i = 0; i < NCAUGHT; i++)
        sigaction(caught[i], &T.old[i], NULL);
}

/* Roles as colours (fg on the default background) or, without colour, as
 * attributes that still tell the roles apart. */
static void setup_roles(void)
{
    static const struct {
        short fg;
        attr_t extra, mono;
    } map[TUI_ROLE_COUNT] = {
        [TUI_NORMAL] = {-1, 0, A_NORMAL},
        [TUI_DIM] = {COLOR_BLUE, 0, A_DIM},
        [TUI_TITLE] = {COLOR_CYAN, A_BOLD, A_BOLD},
        [TUI_KEY] = {COLOR_YELLOW, A_BOLD, A_BOLD},
        [TUI_SEL] = {-1, A_REVERSE, A_REVERSE},
        [TUI_OK] = {COLOR_GREEN, 0, A_NORMAL},
        [TUI_WARN] = {COLOR_YELLOW, A_BOLD, A_BOLD},
        [TUI_ERR] = {COLOR_RED, A_BOLD, A_BOLD | A_UNDERLINE},
        [TUI_FORCE] = {COLOR_MAGENTA, 0, A_NORMAL},
        [TUI_DISP] = {COLOR_CYAN, 0, A_NORMAL},
        [TUI_CURR] = {COLOR_YELLOW, 0, A_NORMAL},
        [TUI_MODEL] = {COLOR_GREEN, 0, A_NORMAL},
        [TUI_DATA] = {COLOR_RED, A_BOLD, A_BOLD},
        [TUI_DATA2] = {COLOR_BLUE, A_BOLD, A_UNDERLINE},
    };
    for (int r = 0; r < TUI_ROLE_COUNT; r++) {
        if (!T.colour) {
            T.attr[r] = map[r].mono;
            continue;
        }
        if (map[r].fg < 0) {
            T.attr[r] = map[r].extra;
            continue;
        }
        init_pair((short)r, map[r].fg, -1);
        T.attr[r] = COLOR_PAIR(r) | map[r].extra;
    }
}

ml_status tui_open(const tui_opts *o, ml_err *e)
{
    if (T.open)
        return ML_OK;
    if (!isatty(STDIN_FILENO) || !isatty(STDOUT_FILENO))
        return ml_err_set(e, ML_EINVAL,
                          "the console needs a terminal on stdin and stdout "
                          "(use 'mountlab run' for scripts)");
    setlocale(LC_ALL, "");
    const char *cs = nl_langinfo(CODESET);
    T.unicode = !o->ascii && cs && strcmp(cs, "UTF-8") == 0;
    if (pipe(T.pipe) != 0)
        return ml_err_set(e, ML_EIO, "signal pipe: %s", strerror(errno));
    for (int i = 0; i < 2; i++) {
        fcntl(T.pipe[i], F_SETFL, fcntl(T.pipe[i], F_GETFL) | O_NONBLOCK);
        fcntl(T.pipe[i], F_SETFD, FD_CLOEXEC);
    }
    T.scr = newterm(NULL, stdout, stdin);
    if (!T.scr) {
        close(T.pipe[0]);
        close(T.pipe[1]);
        T.pipe[0] = T.pipe[1] = -1;
        return ml_err_set(e, ML_EINVAL, "cannot drive terminal type '%s'",
                          getenv("TERM") ? getenv("TERM") : "(unset)");
    }
    set_term(T.scr);
    T.open = 1;
    install_signals();
    atexit(tui_close);
    cbreak();
    noecho();
    nonl();
    keypad(stdscr, TRUE);
    nodelay(stdscr, TRUE);
    set_escdelay(25);
    curs_set(0);
    const char *nc = getenv("NO_COLOR");
    T.colour = !o->mono && !(nc && *nc) && has_colors();
    if (T.colour) {
        start_color();
        use_default_colors();
    }
    setup_roles();
    erase();
    return ML_OK;
}

void tui_close(void)
{
    if (!T.open)
        return;
    T.open = 0;
    curs_set(1);
    endwin();
    delscreen(T.scr);
    T.scr = NULL;
    restore_signals();
    close(T.pipe[0]);
    close(T.pipe[1]);
    T.pipe[0] = T.pipe[1] = -1;
    fflush(stdout);
}

int tui_unicode(void) { return T.unicode; }
int tui_colour(void) { return T.colour; }
int tui_input_fd(void) { return STDIN_FILENO; }
int tui_signal_fd(void) { return T.pipe[0]; }

unsigned tui_signals(void)
{
    unsigned bits = 0;
    char buf[64];
    ssize_t n;
    while (T.pipe[0] >= 0 && (n = read(T.pipe[0], buf, sizeof buf)) > 0)
        for (ssize_t i = 0; i < n; i++)
            bits |= buf[i] == 'w' ? TUI_SIG_RESIZE : buf[i] == 'i' ? TUI_SIG_INTR : TUI_SIG_QUIT;
    return bits;
}

void tui_resize(void)
{
    struct winsize ws;
    /* resizeterm queues a KEY_RESIZE; callers treat that as "redraw" only,
     * so a resize cannot feed itself. */
    if (ioctl(STDOUT_FILENO, TIOCGWINSZ, &ws) == 0 && ws.ws_row > 0 && ws.ws_col > 0 &&
        (ws.ws_row != LINES || ws.ws_col != COLS))
        resizeterm(ws.ws_row, ws.ws_col);
    clearok(curscr, TRUE);
}

int tui_cols(void) { return T.open ? COLS : 80; }
int tui_rows(void) { return T.open ? LINES : 24; }

int tui_key(void)
{
    if (!T.open)
        return TUI_KEY_NONE;
    int c = getch();
    switch (c) {
    case ERR:
        return TUI_KEY_NONE;
    case KEY_UP:
        return TUI_KEY_UP;
    case KEY_DOWN:
        return TUI_KEY_DOWN;
    case KEY_LEFT:
        return TUI_KEY_LEFT;
    case KEY_RIGHT:
        return TUI_KEY_RIGHT;
    case KEY_PPAGE:
        return TUI_KEY_PGUP;
    case KEY_NPAGE:
        return TUI_KEY_PGDN;
    case KEY_HOME:
        return TUI_KEY_HOME;
    case KEY_END:
        return TUI_KEY_END;
    case KEY_BACKSPACE:
    case 127:
    case 8:
        return TUI_KEY_BACKSPACE;
    case KEY_DC:
        return TUI_KEY_DELETE;
    case KEY_ENTER:
    case '\n':
    case '\r':
        return TUI_KEY_ENTER;
    case 27:
        return TUI_KEY_ESC;
    case '\t':
        return TUI_KEY_TAB;
    case KEY_BTAB:
        return TUI_KEY_BTAB;
    case KEY_F(1):
        return TUI_KEY_F1;
    case KEY_RESIZE:
        return TUI_KEY_RESIZE;
    default:
        return (c >= 0 && c < 0x100) ? c : TUI_KEY_NONE;
    }
}

void tui_erase(void)
{
    if (T.open)
        erase();
}

static attr_t role_attr(int role) { return (role >= 0 && role < TUI_ROLE_COUNT) ? T.attr[role] : A_NORMAL; }

int tui_put(int row, int col, int role, int maxw, const char *s)
{
    if (!T.open || row < 0 || row >= LINES || col >= COLS || !s)
        return 0;
    int room = COLS - col;
    if (maxw < 0 || maxw > room)
        maxw = room;
    char buf[1024];
    size_t n = 0;
    int cells = 0;
    /* Copy whole code points (one cell each) until maxw cells are used. */
    while (*s && cells < maxw && n + 5 < sizeof buf) {
        unsigned char c = (unsigned char)*s;
        int len = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 1;
        if (c < 0x20 || c == 0x7f || (len == 1 && c >= 0x80)) {
            buf[n++] = '?';
            s++;
        } else if (len > 1 && !T.unicode) {
            buf[n++] = '?';
            s += len;
        } else {
            for (int i = 0; i < len && *s; i++)
                buf[n++] = *s++;
        }
        cells++;
    }
    buf[n] = 0;
    if (col < 0)
        return 0;
    attrset(role_attr(role));
    mvaddstr(row, col, buf);
    attrset(A_NORMAL);
    return cells;
}

int tui_printf(int row, int col, int role, int maxw, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    return tui_put(row, col, role, maxw, buf);
}

void tui_fill(int row, int col, int w, int role, char ch)
{
    if (!T.open || row < 0 || row >= LINES)
        return;
    if (col < 0) {
        w += col;
        col = 0;
    }
    if (col + w > COLS)
        w = COLS - col;
    if (w <= 0)
        return;
    attrset(role_attr(role));
    mvhline(row, col, (chtype)(unsigned char)ch, w);
    attrset(A_NORMAL);
}

void tui_rule(int row, int col, int w, int role, const char *title)
{
    if (!T.open || row < 0 || row >= LINES)
        return;
    for (int i = 0; i < w; i++)
        tui_put(row, col + i, role, 1, T.unicode ? "\xe2\x94\x80" : "-");
    if (title && *title)
        tui_printf(row, col + 2, TUI_TITLE, w - 4, " %s ", title);
}

void tui_blit(int row, int col, const plot *p)
{
    if (!T.open)
        return;
    for (int r = 0; r < p->h && row + r < LINES; r++) {
        if (row + r < 0)
            continue;
        for (int c = 0; c < p->w && col + c < COLS; c++) {
            const plot_cell *pc = &p->cell[(size_t)r * (size_t)p->w + (size_t)c];
            if (!pc->ch && !pc->dots)
                continue;
            char u[5];
            int role = plot_cell_utf8(p, c, r, u);
            attrset(role_attr(role));
            mvaddstr(row + r, col + c, u);
        }
    }
    attrset(A_NORMAL);
}

void tui_cursor(int row, int col)
{
    if (!T.open)
        return;
    if (row < 0) {
        curs_set(0);
        return;
    }
    curs_set(1);
    move(row, col);
}

void tui_flush(void)
{
    if (T.open)
        refresh();
}

void tui_repaint(void)
{
    if (T.open)
        clearok(curscr, TRUE);
}
