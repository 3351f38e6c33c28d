/*
 * fuzz_tf.c - libFuzzer target for the controller parser (core/tf.c).
 *
 * Any bytes as H(s) text: tf_parse must either refuse them with a message
 * naming H(s) (and leave *h alone), or return a ratio whose coefficients are
 * finite, whose denominator leads with 1, and which tf_format writes back as
 * text that parses to the very same coefficients.  Accepted, proper H are
 * also pushed through tf_to_ss and tf_tustin, which must not crash.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_errno.h>

#include "core/tf.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv);

/* As main() does: GSL reports through return codes, never aborts (found by
 * fuzz_tf: a root finder that did not converge aborted the process). */
int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    gsl_set_error_handler_off();
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size > 4096)
        return 0;
    char *text = malloc(size + 1);
    if (!text)
        return 0;
    memcpy(text, data, size);
    text[size] = 0;
    tf h, keep, b;
    memset(&h, 0x5a, sizeof h);
    keep = h;
    ml_err e = {0};
    if (tf_parse(&h, text, &e) != ML_OK) {
        if (!strstr(e.msg, "H(s)") || memcmp(&h, &keep, sizeof h) != 0)
            abort();
        free(text);
        return 0;
    }
    if (h.den[h.nd] != 1.0)
        abort();
    for (int i = 0; i <= TF_MAX_DEG; i++)
        if (!isfinite(h.num[i]) || !isfinite(h.den[i]))
            abort();
    char out[2048];
    tf_format(&h, out, sizeof out);
    if (tf_parse(&b, out, &e) != ML_OK || b.nn != h.nn || b.nd != h.nd)
        abort();
    for (int i = 0; i <= h.nn; i++)
        if (b.num[i] != h.num[i])
            abort();
    for (int i = 0; i <= h.nd; i++)
        if (b.den[i] != h.den[i])
            abort();
    if (tf_is_proper(&h)) {
        sim_ctrl_ss c;
        sim_ctrl_sos s;
        (void)tf_to_ss(&h, &c, &e);
        (void)tf_tustin(&h, 2000, 40, &s, &e);
    }
    free(text);
    return 0;
}
