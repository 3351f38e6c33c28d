/*
 * rng.h - a small, seedable, reproducible random source for noise.
 *
 * xoshiro256** (Blackman & Vigna) seeded through splitmix64, and normal
 * deviates by the Marsaglia polar method.  A value type: copy it to fork a
 * stream; the same seed gives the same sequence on every machine.  Used by
 * the virtual rig's sensor noise and the synthetic-session generator.
 */
#ifndef ML_RNG_H
#define ML_RNG_H

#include <stdint.h>

typedef struct rng {
    uint64_t s[4];
    double spare; /* second polar deviate, valid when has_spare */
    int has_spare;
} rng;

/* Seed the generator (any 64-bit value, 0 included). */
void rng_seed(rng *r, uint64_t seed);
/* Uniform 64-bit integer. */
uint64_t rng_u64(rng *r);
/* Uniform in [0, 1). */
double rng_uniform(rng *r);
/* Standard normal deviate (mean 0, variance 1). */
double rng_normal(rng *r);

#endif
