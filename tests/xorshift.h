/* xorshift.h - the tests' small seeded generator (xorshift64, one state per test program):
 * the same sequence on every machine, so a failing case can be run again. */
#ifndef KILN_TEST_XORSHIFT_H
#define KILN_TEST_XORSHIFT_H

#include <stdint.h>

static uint64_t rng_state = 0x9e3779b97f4a7c15ull;

static inline uint64_t rnd(void)
{
	rng_state ^= rng_state << 13;
	rng_state ^= rng_state >> 7;
	rng_state ^= rng_state << 17;
	return rng_state;
}

/* Uniform in [0, 1), 53 bits. */
static inline double rnd01(void) { return (double)(rnd() >> 11) / 9007199254740992.0; }

#endif
