/*
 * ueffs.h - written effects compiled from their texts and owned together.
 *
 * An effect_set only borrows the written effects registered on it
 * (effects.h): whoever compiles a ueff keeps it alive while any set uses
 * it.  A ueffs is that keeper for one command, one console, one shell or
 * one loaded model version: it compiles each text (core/ueff.h), registers
 * the effect on a set (switched off, its parameters at their starts), and
 * frees every effect it holds at once.  The texts come from files
 * (ui/efile.h reads them) or from the store, where an adopted model
 * version keeps the texts of its written effects (db/store.h), so that
 * app/ and db/ can own written effects without reaching into ui/.
 *
 * Usage:
 *     ueffs w = {0};
 *     int id;
 *     if (ueffs_add_text(&w, "cubic.eff", text, strlen(text), &eff, &id, &e) != ML_OK) ...
 *     effects_enable(&eff, id);
 *     ...                      // eff and its copies are valid until:
 *     ueffs_free(&w);
 *
 * Pure computation; a ueffs is used from one thread at a time, the effects
 * it holds are immutable and may be read from any.
 */
#ifndef ML_UEFFS_H
#define ML_UEFFS_H

#include <stddef.h>

#include "core/effects.h"
#include "core/ml_err.h"
#include "core/ueff.h"

#define UEFFS_MAX 16 /* effects one keeper holds */

typedef struct ueffs {
    int n;
    ueff *u[UEFFS_MAX];
} ueffs;

/* Take u (compiled by the caller) into l and register it on eff; *id is
 * its effect id.  On failure u is freed: a name that clashes with the
 * catalogue or another written effect of eff is refused (ML_EINVAL), as is
 * a keeper that is full. */
ml_status ueffs_keep(ueffs *l, ueff *u, effect_set *eff, int *id, ml_err *e);

/* Compile text[len] (file: the name for messages, kept as ueff_file) into
 * l and register it on eff (ueffs_keep).  A bad text is refused with
 * ueff_compile's "FILE:LINE:COL: expected ..." message. */
ml_status ueffs_add_text(ueffs *l, const char *file, const char *text, size_t len, effect_set *eff, int *id,
                         ml_err *e);

/* Free every effect l holds (no set that borrowed them may be used after). */
void ueffs_free(ueffs *l);

#endif
