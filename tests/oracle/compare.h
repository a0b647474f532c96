/* compare.h - kiln's baked SH against the oracle path tracer, with the metric every oracle
 * test states:
 *   rel RMS = sqrt(sum over points, channels and the band's coefficients of (kiln - oracle)^2)
 *             / sqrt(sum of oracle^2)
 * separately for RGB and for A, band 0 = coefficient 0, band 1 = coefficients 1..3. The
 * oracle's own noise on the same metric (from its standard errors) is reported too. */
#ifndef KILN_ORACLE_COMPARE_H
#define KILN_ORACLE_COMPARE_H

#include <stdint.h>

enum { KP_CMP_RGB0, KP_CMP_RGB1, KP_CMP_A0, KP_CMP_A1, KP_CMP_COUNT };

typedef struct kp_compare {
	double rel[KP_CMP_COUNT];   /* kiln vs oracle, relative RMS */
	double noise[KP_CMP_COUNT]; /* the oracle's own, same metric */
} kp_compare;

/* Fills out from n points of kiln and oracle SH ([point][coef][RGBA]) and the oracle's
 * standard errors (may be NULL: noise 0). */
void kp_compare_sh(const float *kiln, const float *oracle, const float *std_error, uint32_t n,
	kp_compare *out);

extern const char *const kp_compare_label[KP_CMP_COUNT];

#endif
