/*
 * serial.h - the libserialport transport for real ports (USB CDC, UARTs).
 *
 * Opens a port by name ("/dev/ttyACM0", "COM3") at 8N1 with no flow
 * control, non-blocking, and lists the ports present with their USB
 * descriptions for `mountlab ports`.  Pseudo-terminals are not serial ports
 * to libserialport (it refuses them by design); drivers/pty.c serves those.
 * OS error text from libserialport (sp_last_error_message) is kept in the
 * ml_err message.
 */
#ifndef ML_SERIAL_H
#define ML_SERIAL_H

#include <stddef.h>
#include <sys/types.h>

#include "core/ml_err.h"

typedef struct serial serial;

/* Open name at baud (bits/s), 8N1, no flow control.  ML_ENOTFOUND if no such
 * port, ML_EIO if it cannot be opened or configured. */
ml_status serial_open(serial **out, const char *name, int baud, ml_err *e);
void serial_close(serial *s); /* NULL is fine */

/* The OS descriptor, for poll(). */
int serial_fd(const serial *s);

/* Non-blocking; return bytes moved (0: none now) or -1 with *e set
 * (ML_ELINK: the port went away). */
ssize_t serial_read(serial *s, void *buf, size_t n, ml_err *e);
ssize_t serial_write(serial *s, const void *buf, size_t n, ml_err *e);

typedef struct serial_info {
    char name[64];         /* "/dev/ttyACM0" */
    char description[128]; /* libserialport's one-line description */
    int usb;               /* 1 if a USB device (the fields below are valid) */
    int vid, pid;          /* USB vendor and product id */
    char manufacturer[64], product[64], serial_no[64];
} serial_info;

/* Every serial port the system has, as one array *out of *n entries
 * (malloc'ed: free() it; NULL when there are none).  On failure *out is NULL
 * and *n 0. */
ml_status serial_list(serial_info **out, size_t *n, ml_err *e);

#endif
