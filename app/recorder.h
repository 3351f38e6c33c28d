/*
 * recorder.h - the live recording of a shell's runs: the window protocol
 * between the sweep engine's sample stream and the store's writer thread.
 *
 * The engine (core/sweep) says when a run begins, when a sample is the
 * first of a step's window (SWEEP_IN_FIRST), which samples are in the
 * window, and when a step is done; the recorder turns that into the
 * writer's messages (db/ingest) so that the store keeps exactly the windows
 * that were analysed:
 *   - a step is streamed: the window's first sample begins it in the
 *     writer, the window's samples are handed over as they arrive
 *     (recorder_flush, once per batch), and the step's result ends it;
 *   - a window that restarts (a retake, a resume after hold) first drops
 *     what was recorded of it, committed or not;
 *   - a program that ends inside a window drops that window
 *     (recorder_abort): only complete windows remain after an orderly end;
 *   - the rig's acceleration is recorded as the session's extra channel
 *     when recorder_set_accel(r, 1) was called for the session.
 * The window is also kept in memory (recorder_window) for the step's
 * analysis, with or without a writer.
 *
 * Every call that reaches the writer may fail (the writer stopped, or it
 * is block_ms behind: ML_ETIMEOUT, ML_EDB); the recorder's state is then
 * as if the step was aborted, and the caller stops the program.
 *
 * Usage:
 *     recorder *r = recorder_new(g, &e);               // g: NULL records nothing
 *     recorder_begin_run(r, 1, &sp, &e);
 *     recorder_first_sample(r, 1, 1, 20.0, &e);         // SWEEP_IN_FIRST
 *     recorder_add_sample(r, &s, accel_ms2, &e);        // each in-window sample
 *     recorder_flush(r, &e);                            // each batch
 *     recorder_window w = recorder_get_window(r);       // analyse it
 *     recorder_step_done(r, 1, 1, &sp, &result, &e);    // or recorder_abort(r, &e)
 *     recorder_free(r);
 *
 * Not thread-safe: the loop's thread calls everything.  Units: s, A, mm,
 * N, m/s^2, Hz.
 */
#ifndef ML_RECORDER_H
#define ML_RECORDER_H

#include <stddef.h>

#include "core/ml_err.h"
#include "core/sweep.h"
#include "db/ingest.h"

typedef struct recorder recorder;

/* g (not owned) is the writer of an open session, or NULL: then the
 * windows are only kept in memory.  NULL + ML_ENOMEM on failure. */
recorder *recorder_new(ingest *g, ml_err *e);
void recorder_free(recorder *r);

/* 1: the session records the acceleration channel (accel_ms2). */
void recorder_set_accel(recorder *r, int on);
/* 1: the session records the engine-force channel (fe_n, from sweep_sample's
 * fe_n), after accel_ms2 when both are (extension: the transmissibility test). */
void recorder_set_fe(recorder *r, int on);

/* A run begins (the session is open): its set-points (freq_hz varies per
 * step) and its plan text for the store.  Drops a window left open. */
ml_status recorder_begin_run(recorder *r, int run_no, const sweep_setpoints *sp, const char *plan, ml_err *e);

/* The first sample of a step's window: clears the in-memory window and, in
 * a run, begins step step_no at the run's set-points and freq_hz in the
 * writer (dropping what was recorded of a window begun before). */
ml_status recorder_first_sample(recorder *r, int run_no, int step_no, double freq_hz, ml_err *e);

/* One in-window sample into the in-memory window (ML_ENOMEM). */
ml_status recorder_add_sample(recorder *r, const sweep_sample *s, double accel_ms2, ml_err *e);

/* Hand the window's samples not handed yet to the writer. */
ml_status recorder_flush(recorder *r, ml_err *e);

/* The window as it stands, oldest first; valid until the next call. */
typedef struct recorder_window {
    const double *t, *current_a, *disp_mm, *force_n, *accel_ms2, *fe_n;
    size_t n;
} recorder_window;
recorder_window recorder_get_window(const recorder *r);

/* The step is complete: the rest of its samples and its result (may be
 * NULL: no fit) to the writer, and the in-memory window is cleared.
 * Should the streamed step not be this one (numbers or set-points differ:
 * a guard), it is recorded afresh from the in-memory copy, whole.  Outside
 * a run only the window is cleared. */
ml_status recorder_step_done(recorder *r, int run_no, int step_no, const sweep_setpoints *sp,
                             const store_result *res, ml_err *e);

/* Drop the step open in the writer, committed samples and all (ML_OK when
 * none is open).  The in-memory window is left as it is. */
ml_status recorder_abort(recorder *r, ml_err *e);

/* 1 while a step is begun in the writer and not ended. */
int recorder_step_open(const recorder *r);

#endif
