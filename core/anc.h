/*
 * anc.h - adaptive cancellation at one frequency: a narrowband filtered-x LMS.
 *
 * What the engine mounts of production cars do (issue 24): the engine's order
 * is known (a tachometer gives its phase theta), and the coil current's
 * component at that frequency, u = Re(W e^{j theta}) (A), is adapted sample by
 * sample to minimise the force F_T transmitted to the chassis.  With the
 * secondary path S = F_T/I at the frequency (N/A; the model's, with the engine
 * mass on the mount: mount_transmissibility(h = 1) - mount_transmissibility(h = 0))
 * and its estimate S_hat, the update is
 *
 *     W <- W - mu * e * conj(S_hat e^{j theta}),   e = F_T measured (N),
 *
 * whose average is dW/dn = -(mu/2) conj(S_hat) S (W - W_opt), W_opt = -D/S (D the
 * F_T phasor without control).  It converges while the phase of S_hat is within
 * 90 degrees of S's (at 60 degrees wrong, at half the rate); mu is set from a
 * time constant: mu = 2 / (|S_hat|^2 tau fs), so with S_hat = S the error's
 * envelope falls as e^{-t/tau}.
 *
 * Safety, inside the algorithm so every host runs the same rules:
 *  - saturation: |W| (the oscillation amplitude of the coil current) is held
 *    within w_max, which the host derives from the interlocks (below the bias,
 *    bias + |W| below the gap-closing current and within the coil's rating):
 *    W is projected back onto that disc and the state says ANC_SATURATED;
 *  - divergence: the error's envelope at the frequency (F_T less its running
 *    mean, demodulated and smoothed by two one-pole stages of ANC_ENV_TAU_S,
 *    so the ripple at twice the frequency is below a per cent of the
 *    envelope at 10 Hz) is watched; once it exceeds diverge_ratio
 *    times the level it had when the adaptation started (after a first time
 *    constant), or W has sat on the limit for hold_s with the error no lower
 *    than at the start (going nowhere: a wrong estimate), the adaptation
 *    stops itself: W = 0, ANC_DIVERGED, and the reason kept.  Held on the
 *    limit with the error lower (the optimum lies beyond the interlocks: the
 *    best the coil may do) it stays ANC_SATURATED and says so.
 *
 * The reference is the host's: it passes cos and sin of the order's phase
 * theta each sample (the virtual rig its excitation's phase, the firmware its
 * phase accumulator), so a frequency that moves is followed at once.
 *
 * This is firmware code, like drivers/proto.c: freestanding (no malloc, no
 * stdio, no libm), all state in the caller's anc struct, double precision on
 * the host and the same arithmetic in float where ANC_FLOAT is defined.
 *
 * Usage (each sample, the host's loop):
 *     anc a; anc_init(&a, &cfg);                 // cfg: fs, tau, S_hat, w_max
 *     anc_start(&a);                             // from W = 0
 *     for (;;) { u = anc_output(&a, cs, sn);     // add u to the coil current, A
 *                ... sample F_T ...
 *                anc_update(&a, ft, cs, sn); }   // the same sample's cos, sin
 *
 * Units: A, N, N/A, s, rad.
 */
#ifndef ML_ANC_H
#define ML_ANC_H

#define ANC_ENV_TAU_S 0.1   /* the envelope's time constant, s */
#define ANC_SETTLE_TAUS 1.0 /* divergence is judged after this many tau_s from the start */
#define ANC_PRIME_S 0.5     /* the envelope's settling before the first adaptation, s */

#ifdef ANC_FLOAT
typedef float anc_real;
#else
typedef double anc_real;
#endif

typedef enum anc_state {
    ANC_OFF,       /* not adapting, no output */
    ANC_ADAPTING,  /* adapting; the error has not yet fallen 30 dB */
    ANC_CONVERGED, /* the error's envelope is 30 dB or more below its start */
    ANC_SATURATED, /* W held on the interlocks' disc |W| = w_max */
    ANC_DIVERGED,  /* stopped itself (anc_why says why); output 0 */
    ANC_STATE_COUNT
} anc_state;

/* Why an adaptation stopped (ANC_DIVERGED). */
typedef enum anc_why {
    ANC_WHY_NONE,
    ANC_WHY_GREW,   /* the error's envelope grew past diverge_ratio x its start */
    ANC_WHY_PINNED, /* W sat on the limit for hold_s, the error no lower than at the start */
    ANC_WHY_COUNT
} anc_why;

typedef struct anc_config {
    anc_real fs_hz;         /* sample rate, Hz (> 0) */
    anc_real tau_s;         /* adaptation time constant with S_hat = S, s (> 0) */
    anc_real s_re, s_im;    /* S_hat, the secondary path F_T/I at the frequency, N/A */
    anc_real w_max_a;       /* |W| at most this, A (the interlocks; > 0) */
    anc_real diverge_ratio; /* stop when the envelope exceeds this x its start (e.g. 3) */
    anc_real hold_s;        /* stop when pinned on the limit this long with no progress, s */
} anc_config;

typedef struct anc {
    anc_config c;
    anc_real mu;             /* the step, A/N^2 per sample, from tau */
    anc_real w_re, w_im;     /* W, A */
    anc_real env_re, env_im; /* demodulated error, running mean (phasor of F_T, N) */
    anc_real m1_re, m1_im;   /* the first of its two one-pole stages */
    anc_real k_env;          /* their smoothing per sample (ANC_ENV_TAU_S each) */
    anc_real dc, k_dc;       /* F_T's running mean (the static preload), taken out first */
    anc_real start2;         /* |envelope|^2 when adaptation began, N^2 */
    anc_real sat2;           /* |envelope|^2 when W last reached the limit, N^2 */
    long n, n_sat;           /* samples adapted; of them, on the limit in a row */
    long n_env;              /* samples demodulated since anc_init */
    int primed;              /* the envelope had ANC_PRIME_S to settle when adapting began */
    anc_state state;
    anc_why why;
} anc;

/* "off", "adapting", "converged", "saturated", "diverged"; the reasons
 * "none", "grew", "pinned" (for people; never parsed back). */
const char *anc_state_name(anc_state s);
const char *anc_why_name(anc_why w);

/* Configure (the state is OFF, W = 0).  Returns 0, or -1 for a config out of
 * range (non-positive fs, tau or w_max, S_hat = 0, ratio <= 1): then a stays OFF. */
int anc_init(anc *a, const anc_config *c);

/* Begin adapting from W = 0.  The envelope's level once it has had
 * ANC_PRIME_S since anc_init (it is kept while OFF) is the level the 30 dB and
 * the divergence are measured from; adaptation waits for it. */
void anc_start(anc *a);

/* A new S_hat (the frequency moved): W is kept, so the adaptation tracks. */
void anc_retune(anc *a, anc_real s_re, anc_real s_im);

/* Stop: output 0 from now on, state OFF (a diverged adaptation stays DIVERGED). */
void anc_stop(anc *a);

/* The current excursion to add this sample, A: Re(W e^{j theta}) with
 * cs = cos theta, sn = sin theta. */
anc_real anc_output(const anc *a, anc_real cs, anc_real sn);

/* The force F_T measured this sample (N), at the same theta: demodulate,
 * and (ADAPTING, CONVERGED, SATURATED) adapt and watch. */
void anc_update(anc *a, anc_real ft_n, anc_real cs, anc_real sn);

/* The error's envelope at the frequency, N (the amplitude of F_T there). */
anc_real anc_error_amp(const anc *a);
/* The envelope when the adaptation began (the level its 30 dB are measured
 * from), N; 0 before. */
anc_real anc_start_amp(const anc *a);

#endif
