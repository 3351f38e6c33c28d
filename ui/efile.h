/*
 * efile.h - effect files read from disk for the commands and the console.
 *
 * The commands take `--effect-file FILE` (simulate, rig) and `--effect FILE`
 * (diagnose); the console takes `:effect FILE`.  This module reads the file
 * (at most UEFF_TEXT_MAX bytes), compiles it (core/ueff.h) and keeps the
 * compiled effects of one command or console alive for as long as the
 * effect_sets that point at them: an efile_list owns them and frees them
 * together.
 *
 * Usage:
 *     efile_list fl = {0};
 *     int id;
 *     if (efile_add(&fl, "cubic.eff", &eff, &id, &e) != ML_OK) ...   // registered on eff, off
 *     effects_enable(&eff, id);
 *     ...
 *     efile_list_free(&fl);
 */
#ifndef ML_EFILE_H
#define ML_EFILE_H

#include "core/effects.h"
#include "core/ml_err.h"
#include "core/ueff.h"
#include "core/ueffs.h"

#define EFILE_MAX UEFFS_MAX

/* The keeper of core/ueffs.h: an efile_list may be handed to anything that
 * takes a ueffs (the store compiles an adopted model's texts into one). */
typedef ueffs efile_list;

/* Read and compile the file at path; *out is the caller's (ueff_free).
 * A file that cannot be read is ML_EIO naming it; a bad file is refused
 * with ueff_compile's FILE:LINE:COL message. */
ml_status efile_load(const char *path, ueff **out, ml_err *e);

/* Load path into l and register its effect on eff (switched off, at its
 * starting values); *id is its effect id.  A name that clashes with the
 * catalogue or another file is refused (ML_EINVAL). */
ml_status efile_add(efile_list *l, const char *path, effect_set *eff, int *id, ml_err *e);

/* Compile text (stored with an adopted model: `name` for messages) into l
 * and register it on eff. */
ml_status efile_add_text(efile_list *l, const char *name, const char *text, effect_set *eff, int *id, ml_err *e);

/* efile_add for each of the n paths: the candidates of `diagnose --effect`
 * and `design --effect`.  A file that is not an effect, or whose name is
 * taken, is refused (ML_EINVAL); one that cannot be read stays ML_EIO. */
ml_status efile_add_all(efile_list *l, const char **paths, int n, effect_set *eff, ml_err *e);

void efile_list_free(efile_list *l);

#endif
