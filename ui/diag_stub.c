/*
 * diag_stub.c - a stand-in for diagnose_predictor_name (core/diagnose.h)
 * until the lead's core/diagnose_text.c, which defines it, is merged.
 *
 * Weak: the core's definition, once linked, takes its place with no
 * change here; delete this file at that merge.
 */
#include "core/diagnose.h"

__attribute__((weak)) const char *diagnose_predictor_name(diag_predictor p)
{
    switch (p) {
    case DIAG_PRED_CLOSED:
        return "closed form";
    case DIAG_PRED_BALANCE:
        return "harmonic balance";
    case DIAG_PRED_TIME:
        return "time domain";
    }
    return "?";
}
