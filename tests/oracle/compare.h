/* compare.h - kiln's baked SH against the oracle path tracer, with the metric every oracle
 * test states:
 *   rel RMS = sqrt(sum over points, channels and the band's coefficients of (kiln - oracle)^2)
 *             / sqrt(sum of oracle^2)
 * separately for RGB and for A, band 0 = coefficient 0, band 1 = coefficients 1..3. The
 * oracle's own noise on the same metric (from its standard errors) is reported too. */
#ifndef KILN_ORACLE_COMPARE_H
#define KILN_ORACLE_COMPARE_H

#include <stdbool.h>
#include <stdint.h>

#include "../../pipeline/bake.h"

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

/* The same metric with RGB and A together: out[0] band 0, out[1] band 1 (for benchmarks that
 * print one figure per band). */
void kp_compare_bands(const float *kiln, const float *oracle, uint32_t n, double out[2]);

/* Squared distance from p to triangle t (Ericson's closest point on a triangle). */
double kp_point_tri_dist2(const kp_bake_tri *t, const double p[3]);

/* Picks up to max probe points among total candidates (3 doubles each) at least min_dist
 * metres from every triangle of s, walking the candidates with a stride coprime to common
 * grid sizes so the picks spread over the volume; writes them to out (and their candidate
 * indices to index_out unless NULL), returns the count. */
uint32_t kp_pick_probes(const kp_bake_scene *s, const double *points, uint32_t total, uint32_t max,
	double min_dist, double *out, uint32_t *index_out);

#endif
