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

#include "formats/volume.h"
#include "pipeline/bake/bake.h"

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

/* Picks up to max probe points in open air among total candidates (3 doubles each): not
 * inside geometry (pipeline/volume/validity.h kp_validity_mark; a point in the ground slab is dark in
 * the path tracer and in no engine's view) and at least min_dist metres from every triangle
 * of s, walking those candidates with a stride coprime to common grid sizes so the picks
 * spread over the volume; writes them to out (and their candidate indices to index_out
 * unless NULL), returns the count (0 if the validity pass runs out of memory). */
uint32_t kp_pick_probes(const kp_bake_scene *s, const double *points, uint32_t total, uint32_t max,
	double min_dist, double *out, uint32_t *index_out);

/* n points of an R3 quasi-random sequence over the box (the transform of [-1,1]^3) into out
 * (3 doubles each): spread without a grid, so probes do not sit on a uniform volume's own
 * samples. */
void kp_box_r3_points(const kf_mat4 *box, uint32_t n, double *out);

/* The SH (16 floats each) the runtime sampler (formats/sampler.h, trilinear, through the
 * indirection for variable resolution, zero normal offset) reads from vol at n points; the
 * volume's contents move into the sampler and are released (*vol is zeroed). 0 or -1 with
 * err. */
int kp_sample_runtime(kf_volume *vol, const double *points, uint32_t n, float *sh, kf_error *err);

#endif
