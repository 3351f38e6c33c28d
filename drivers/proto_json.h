/*
 * proto_json.h - a rig's DESCRIPTOR as the JSON the store keeps (rigs.descriptor).
 *
 * drivers/proto is freestanding (firmware code: no malloc, no stdio), so the
 * host-side text form of its structures lives here, written with core/json
 * (the firmware id escaped and made valid UTF-8, non-finite limits as null).
 * The text is byte-identical to the one the console has always stored for a
 * sane rig, so store_add_rig still finds the rig it already knows.
 *
 * Usage (where the session is opened, app/shell):
 *     char name[PROTO_FW_LEN * 3 + 1];       // each byte may become U+FFFD
 *     proto_json_fw_name(d, name, sizeof name);
 *     json_w w;  json_init(&w, JSON_SPACED);
 *     proto_json_desc(d, &w);
 *     const char *desc = json_finish(&w, e);
 *     if (desc) store_add_rig(st, name, desc, &rig_id, e);
 *     json_free(&w);
 */
#ifndef ML_PROTO_JSON_H
#define ML_PROTO_JSON_H

#include <stddef.h>

#include "core/json.h"
#include "drivers/proto.h"

/* {"fw": "...", "version": 1, "rate_hz": 10000, "tests": 15, "caps": 1,
 *  "coil_limit_a": 2.6, "gap_current_a": 2, "travel_mm": 2, "freq_max_hz": 250}
 * into w (limits at %.17g; A, A, mm, Hz). */
void proto_json_desc(const proto_desc *d, json_w *w);

/* The firmware id (NUL-padded, at most PROTO_FW_LEN bytes, not necessarily
 * terminated) as a NUL-terminated, valid UTF-8 string in buf[cap]; cap of
 * PROTO_FW_LEN * 3 + 1 always holds it.  Returns buf. */
char *proto_json_fw_name(const proto_desc *d, char *buf, size_t cap);

#endif
