/*
 * peer.h - what the console accepts from a rig: the descriptor's ranges,
 * the firmware name as text, and the comparison that notices a rig that
 * changed under a running session.
 *
 * A rig is a microcontroller on a cable: its firmware has bugs, boards
 * reboot, and someone will plug in the wrong device.  Everything it says
 * that sizes a buffer, a wait or a loop, or that becomes a time or a stored
 * number, is checked here against a physical or protocol range before the
 * link (drivers/link.c) believes it.  The rules are one table,
 * peer_desc_rules[], that the check, docs/protocol.md ("Descriptor
 * validation") and tests/test_proto.c all read.
 *
 * Pure computation: no I/O, no allocation; the messages go into ml_err.
 *
 * Usage:
 *     ml_err e = {0};
 *     if (peer_desc_check(&desc, &e) != ML_OK)   // ML_EPROTO
 *         ...   // e.msg: "descriptor field rate_hz = 4e+09 Hz is outside 1000..100000 Hz"
 *     char fw[PEER_FW_TEXT];
 *     peer_text_sanitise(desc.fw, PROTO_FW_LEN, fw, sizeof fw);  // valid UTF-8, no controls
 */
#ifndef ML_PEER_H
#define ML_PEER_H

#include <stddef.h>

#include "core/ml_err.h"
#include "drivers/proto.h"

/* A rule: the field (named as in docs/protocol.md), its unit, and the
 * accepted closed range lo..hi (lo excluded when lo_open).  For a scale the
 * range is on its full scale, scale x 32767 counts. */
typedef struct peer_rule {
    const char *field;
    const char *unit;
    double lo, hi;
    int lo_open;
} peer_rule;

/* Indices into peer_desc_rules[] (one row each, in this order). */
typedef enum peer_rule_id {
    PEER_R_NCHANNELS,  /* 3..4 */
    PEER_R_MAX_BATCH,  /* 1..PROTO_MAX_BATCH */
    PEER_R_SOS_MAX,    /* 0..PROTO_SOS_MAX */
    PEER_R_RATE,       /* 1000..100000 Hz: enough samples for a 250 Hz fit, and what a
                             full-speed USB CDC link (~1 MB/s) carries with 4 channels */
    PEER_R_FS_CURRENT, /* scale[0] x 32767: 1..100 A */
    PEER_R_FS_DISP,    /* scale[1] x 32767: 0.1..100 mm */
    PEER_R_FS_FORCE,   /* scale[2] x 32767: 1..100000 N */
    PEER_R_FS_ACCEL,   /* scale[3] x 32767: 1..1000000 m/s^2 (only with 4 channels) */
    PEER_R_COIL,       /* coil_limit_a: > 0 .. 2.6 A, the coil's rating (MOUNT_COIL_RATING_A) */
    PEER_R_GAP,        /* gap_current_a: > 0 .. 2.6 A (and <= coil_limit_a) */
    PEER_R_TRAVEL,     /* travel_mm: > 0 .. 10 mm */
    PEER_R_PLUNGER,    /* plunger_travel_mm: > 0 .. 10 mm */
    PEER_R_FREQ_MAX,   /* freq_max_hz: > 0 .. 25000 Hz (and <= rate_hz / 4) */
    PEER_R_COUNT
} peer_rule_id;

extern const peer_rule peer_desc_rules[PEER_R_COUNT];

/* Check every field of d against the table and the cross-field rules:
 *   version == PROTO_VERSION;
 *   nchannels == 4 exactly when caps has PROTO_CAP_ACCEL;
 *   scales finite and positive, their full scale within the rule's range;
 *   the current channel's full scale at least coil_limit_a (a clamp must be
 *   measurable); gap_current_a <= coil_limit_a;
 *   freq_max_hz <= rate_hz / 4 (four samples a cycle at the highest
 *   frequency);
 *   limits finite.
 * ML_OK, or ML_EPROTO with a sentence naming the field, its value and the
 * accepted range (the first rule broken, in table order). */
ml_status peer_desc_check(const proto_desc *d, ml_err *e);

/* Bytes peer_text_sanitise needs for a PROTO_FW_LEN-byte name at most. */
#define PEER_FW_TEXT (PROTO_FW_LEN * 3 + 1)

/* Copy the first n bytes of in (stopping at a NUL) into out (cap bytes,
 * always NUL-terminated) as valid UTF-8: core/json's json_utf8_clean (each
 * maximal ill-formed subpart becomes U+FFFD), then each control character
 * (C0, DEL, C1) becomes U+FFFD too.  Output is cut only between characters.
 * n <= 64; cap >= 3 * n + 1 keeps everything.  Returns the bytes written
 * (without the NUL). */
size_t peer_text_sanitise(const char *in, size_t n, char *out, size_t cap);

/* Write d as one JSON object through the project's JSON writer (w is
 * positioned for a value): firmware (fw_text, already sanitised), version,
 * channels, max_batch, tests (names), caps, accel, controller_sections,
 * rate_hz, scales {current_a, disp_mm, force_n, accel_ms2} (units per count),
 * coil_limit_a, gap_current_a, travel_mm, plunger_travel_mm, freq_max_hz.
 * A non-finite number is written as null.  `probe --json`'s "rig" (the
 * store keeps its own, older shape: drivers/proto_json). */
struct json_w;
void peer_desc_json(struct json_w *w, const proto_desc *d, const char *fw_text);

/* 0 when a and b describe the same rig; else 1 and a sentence in buf naming
 * the first field that differs, "rate_hz 10000 -> 20000" (buf may be NULL). */
int peer_desc_diff(const proto_desc *a, const proto_desc *b, char *buf, size_t len);

#endif
