/*
 * serial.c - real serial ports through libserialport.
 */
#include "drivers/serial.h"

#include <libserialport.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct serial {
    struct sp_port *port;
    int fd;
};

static ml_status sp_fail(ml_err *e, ml_status code, const char *what, const char *name)
{
    char *m = sp_last_error_message();
    ml_err_set(e, code, "%s %s: %s", what, name, m ? m : "failed");
    if (m)
        sp_free_error_message(m);
    return code;
}

ml_status serial_open(serial **out, const char *name, int baud, ml_err *e)
{
    struct sp_port *p = NULL;
    if (sp_get_port_by_name(name, &p) != SP_OK)
        return ml_err_set(e, ML_ENOTFOUND, "no serial port named %s", name);
    if (sp_open(p, SP_MODE_READ_WRITE) != SP_OK) {
        sp_fail(e, ML_EIO, "open", name);
        sp_free_port(p);
        return ML_EIO;
    }
    if (sp_set_baudrate(p, baud) != SP_OK || sp_set_bits(p, 8) != SP_OK ||
        sp_set_parity(p, SP_PARITY_NONE) != SP_OK || sp_set_stopbits(p, 1) != SP_OK ||
        sp_set_flowcontrol(p, SP_FLOWCONTROL_NONE) != SP_OK) {
        sp_fail(e, ML_EIO, "configure", name);
        sp_close(p);
        sp_free_port(p);
        return ML_EIO;
    }
    sp_flush(p, SP_BUF_INPUT);
    serial *s = calloc(1, sizeof *s);
    if (!s) {
        sp_close(p);
        sp_free_port(p);
        return ml_err_set(e, ML_ENOMEM, "open %s: out of memory", name);
    }
    s->port = p;
    if (sp_get_port_handle(p, &s->fd) != SP_OK)
        s->fd = -1;
    *out = s;
    return ML_OK;
}

void serial_close(serial *s)
{
    if (!s)
        return;
    sp_close(s->port);
    sp_free_port(s->port);
    free(s);
}

int serial_fd(const serial *s) { return s->fd; }

ssize_t serial_read(serial *s, void *buf, size_t n, ml_err *e)
{
    enum sp_return r = sp_nonblocking_read(s->port, buf, n);
    if (r >= 0)
        return r;
    sp_fail(e, ML_ELINK, "read", sp_get_port_name(s->port));
    return -1;
}

ssize_t serial_write(serial *s, const void *buf, size_t n, ml_err *e)
{
    enum sp_return r = sp_nonblocking_write(s->port, buf, n);
    if (r >= 0)
        return r;
    sp_fail(e, ML_ELINK, "write", sp_get_port_name(s->port));
    return -1;
}

static void copy(char *dst, size_t len, const char *src) { snprintf(dst, len, "%s", src ? src : ""); }

ml_status serial_list(serial_info **out, size_t *n, ml_err *e)
{
    struct sp_port **ports = NULL;
    *out = NULL;
    *n = 0;
    if (sp_list_ports(&ports) != SP_OK)
        return sp_fail(e, ML_EIO, "list", "ports");
    size_t count = 0;
    while (ports[count])
        count++;
    serial_info *list = count ? calloc(count, sizeof *list) : NULL;
    if (count && !list) {
        sp_free_port_list(ports);
        return ml_err_set(e, ML_ENOMEM, "list ports: out of memory");
    }
    size_t k = 0;
    for (; ports[k]; k++) {
        serial_info *i = &list[k];
        memset(i, 0, sizeof *i);
        copy(i->name, sizeof i->name, sp_get_port_name(ports[k]));
        copy(i->description, sizeof i->description, sp_get_port_description(ports[k]));
        if (sp_get_port_transport(ports[k]) == SP_TRANSPORT_USB) {
            i->usb = 1;
            sp_get_port_usb_vid_pid(ports[k], &i->vid, &i->pid);
            copy(i->manufacturer, sizeof i->manufacturer, sp_get_port_usb_manufacturer(ports[k]));
            copy(i->product, sizeof i->product, sp_get_port_usb_product(ports[k]));
            copy(i->serial_no, sizeof i->serial_no, sp_get_port_usb_serial(ports[k]));
        }
    }
    *out = list;
    *n = k;
    sp_free_port_list(ports);
    return ML_OK;
}
