/*
 * proto_json.c - the DESCRIPTOR as stored JSON (proto_json.h).
 */
#include "drivers/proto_json.h"

#include <string.h>

/* The rig's text: up to its first NUL, never past its field. */
static size_t fw_len(const proto_desc *d)
{
    const char *z = memchr(d->fw, 0, PROTO_FW_LEN);
    return z ? (size_t)(z - d->fw) : PROTO_FW_LEN;
}

void proto_json_desc(const proto_desc *d, json_w *w)
{
    json_open_object(w);
    json_write_key(w, "fw");
    json_write_strn(w, d->fw, fw_len(d));
    json_write_key(w, "version");
    json_write_uint(w, d->version);
    json_write_key(w, "rate_hz");
    json_write_uint(w, d->rate_hz);
    json_write_key(w, "tests");
    json_write_uint(w, d->tests);
    json_write_key(w, "caps");
    json_write_uint(w, d->caps);
    json_member_numf(w, "coil_limit_a", "%.17g", d->coil_limit_a);
    json_member_numf(w, "gap_current_a", "%.17g", d->gap_current_a);
    json_member_numf(w, "travel_mm", "%.17g", d->travel_mm);
    json_member_numf(w, "freq_max_hz", "%.17g", d->freq_max_hz);
    json_close_object(w);
}

char *proto_json_fw_name(const proto_desc *d, char *buf, size_t cap)
{
    json_utf8_clean(buf, cap, d->fw, fw_len(d));
    return buf;
}
