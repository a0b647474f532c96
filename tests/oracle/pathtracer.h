/* pathtracer.h - the oracle: a brute-force Monte Carlo path tracer on Embree 3 that computes
 * exactly what pipeline/bake/bake.h defines as baked at a point, independently of the bakers.
 *
 * What it computes at a point x, per sample direction w (stratified uniform over the sphere):
 *  - RGB: the radiance arriving at x from w: emission of surfaces seen along the path, plus
 *    next-event estimation of the analytic lights at every surface hit (shadow rays), after
 *    any number of diffuse bounces, sky black. The analytic lights seen DIRECTLY from x are
 *    not included: they are delta lights, applied at runtime as direct light, and a volume
 *    stores only what they (and emitters) give after at least one bounce.
 *  - A:   the same path with the sky = 1 (white, uniform), no lights or emission, the
 *    throughput multiplied by the Rec.709 luminance of each albedo.
 * and projects it onto real L1 SH (Y0 = 0.282095, Y1..3 = 0.488603 (y, z, x)):
 *    sh[c][ch] += L * Y_c(w) * 4 pi / samples.
 *
 * Emitter sampling (unless no_emitter_sampling): emissive triangles are also sampled
 * directly - a triangle chosen with probability ~ area x max channel of its mean emitted
 * radiance (emissive texture averaged over 64 points), a point uniform on it, a shadow ray -
 * at the probe (one per direction, stratified on the same grid; no cosine: the estimate is
 * Le Y_c(wi) w / pdf with pdf the sampler's solid-angle density) and at every diffuse vertex
 * (Le albedo/pi cos w / pdf). Each emitter point reached is weighted by the power heuristic
 * w = p^2 / (p^2 + q^2) between the strategy that produced it (p) and the other (q: the
 * probe's uniform density 1/(4 pi) or the vertex's cosine density cos/pi, against the
 * sampler's density), so nothing is counted twice and the sum stays unbiased; only the
 * front of a one-sided emitter emits (both sides of a two-sided one).
 *
 * Conventions, matched to the bakers:
 *  - the triangles given are the whole world: a ray that misses all of them reaches the sky
 *    (scene->region is ignored; flatten already keeps only what reaches it);
 *  - a triangle's front is the side its vertex normals point to: sign(dot(Ng, n0+n1+n2))
 *    with Ng = (p1-p0) x (p2-p0); a ray hitting the back of a one-sided triangle gets
 *    radiance 0 (for A too: it blocks the sky). KP_TRI_TWO_SIDED or a double-sided material
 *    make both sides fronts;
 *  - surfaces are Lambertian with the flat (geometric) normal of the side that was hit;
 *  - albedo = base_color.rgb x vertex colour.rgb x base texture (sRGB decoded, bilinear,
 *    repeat); emitted radiance = emissive x emissive texture (same sampling);
 *  - lights: directional E = lux x colour x cos; point/spot E = cd / d^2 x
 *    clamp(1 - (d/range)^4, 0, 1)^2 (range 0 = infinite) x cos, spot x t^2 with
 *    t = clamp((dot(dir, -wi) - cos_outer) / max(1e-3, cos_inner - cos_outer), 0, 1)
 *    (KHR_lights_punctual's recommended smooth falloff).
 * Deterministic: each point has its own random stream seeded from (seed, point index), so the
 * result does not depend on the thread count. */
#ifndef KILN_ORACLE_PATHTRACER_H
#define KILN_ORACLE_PATHTRACER_H

#include <stdint.h>

#include "formats/error.h"
#include "pipeline/bake/bake.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A participating medium (fog) for the path tracer, its own definition (no code of the
 * baker's): inside the box [lo, hi] only, extinction sigma_t(p) = sigma_t (homogeneous,
 * height 0) or sigma_t exp(-(p.y - y0) / height), single-scattering albedo RGB (the A path
 * multiplies by its Rec.709 luminance), isotropic phase function 1 / (4 pi). Paths sample
 * free flights analytically (the optical depth of both densities has a closed form along a
 * ray, inverted exactly); at a medium collision the analytic lights are sampled as at a
 * surface, with the phase function instead of the cosine, and the path goes on in a uniform
 * direction; emitters are found there by that direction alone (weight 1, no emitter sample).
 * Every shadow ray (lights, emitter samples) carries the medium's transmittance. With a
 * medium, what is computed at x is the radiance arriving there as above, through the medium:
 * attenuated, plus what the medium scatters towards x (its single scattering of the analytic
 * lights included: that light has met the medium, so it is not direct). */
typedef struct kp_oracle_medium {
	double sigma_t;      /* 1/m, at height y0 for a height falloff; 0 = no medium */
	double albedo[3];    /* single-scattering albedo sigma_s / sigma_t, RGB, in [0, 1] */
	double height;       /* > 0: the falloff's scale height H (metres); 0: homogeneous */
	double y0;
	double lo[3], hi[3]; /* the box it fills (world) */
} kp_oracle_medium;

/* Options; zero means the default. */
typedef struct kp_oracle_options {
	uint32_t samples;     /* directions per point, 0 = 4096 (rounded down to a grid
	                         of nz x nphi strata, nphi even, at least 1) */
	uint32_t max_bounces; /* reflections along a path, 0 = 64 (Russian roulette ends most
	                         paths long before; the truncation is below 1e-6 for albedo 0.8) */
	uint32_t rr_start;    /* reflections before Russian roulette starts, 0 = 3 */
	uint64_t seed;        /* 0 = 1 */
	uint32_t threads;     /* 0 = all cores; the result does not depend on it */
	float *std_error;     /* if not NULL, receives point_count * 16 standard errors of the
	                         estimates in sh_out, from the spread within pairs of
	                         neighbouring strata (slightly conservative) */
	int no_emitter_sampling; /* nonzero: emitters are found only by the sampled directions
	                         (the brute-force estimator, for tests of the default one) */
	const kp_oracle_medium *medium; /* NULL, or the fog the paths cross (above) */
} kp_oracle_options;

/* Computes the L1 SH (definition above and in bake.h) at point_count world points (3 doubles
 * each) into sh_out[point_count * 16], [point][coefficient][channel R,G,B,A]. Returns 0, or
 * -1 with err (KF_ERR_SCHEMA: bad material index or non-finite vertex; KF_ERR_DEVICE:
 * Embree failed; KF_ERR_LIMIT: out of memory). */
int kp_oracle_sh(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_oracle_options *opt, float *sh_out, kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
