/* settings.h - what every backend of the bake shares: the discretisation constants (list
 * texels, the walk's skip distances, far surfels, list splitting), the reading of the
 * options (defaults, limits), the final gather's directions and the geometric bounce tail.
 * The CPU baker's knobs for tests (bake_cpu.h) override some of these constants per bake; the
 * Vulkan baker uses them as they are. */
#ifndef KILN_BAKE_SETTINGS_H
#define KILN_BAKE_SETTINGS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pipeline/bake/bake.h"

#ifdef __cplusplus
extern "C" {
#endif

#define KP_BAKE_MAX_RAYS (1u << 20)

/* Lists hold each surfel in every texel its footprint touches and a walk accepts a surfel
 * only where the ray passes through its footprint, so the texel size changes only the speed
 * (entries per surfel against list length), never the result beyond rounding: no holes at
 * any size, no edge fattening. 1: a footprint touches about 4 texels. */
#define KP_BAKE_TEXEL_RATIO 1.0
/* A surfel's ray ignores its own surface (surfel.h) up to KP_BAKE_PLANE_EPS spacings ahead
 * (rounding puts a coplanar neighbour's plane a hair off), every other surface only up to
 * KP_BAKE_NEAR_EPS (rounding at the origin): a floor surfel next to a wall sees the wall, so
 * no ray slips under it at a corner. Points ignore crossings up to KP_BAKE_NEAR_EPS. */
#define KP_BAKE_PLANE_EPS 0.05
#define KP_BAKE_NEAR_EPS 0.002
/* Geometry outside the region (the bake scene holds whole triangles that touch it: the
 * ground under a volume runs on for tens of metres) is surfelized too, with cells of about
 * 0.25 x their distance from the region (about 14 degrees seen from its edge, finer from
 * inside), kept up to 2 region diagonals out: without it every ray leaving the region low
 * sees sky instead of ground (forest volumes: A 9% too bright, RGB 13-25% too dark). */
#define KP_BAKE_FAR_RATIO 0.25
#define KP_BAKE_FAR_EXTENT 2.0
#define KP_BAKE_SHADOW_OFFSET 0.1

/* List walk acceleration (pipeline/bake/lists.h, kp_list_split): speed only, the links are the
 * same bytes with any values. A texel of more than KP_LIST_SPLIT_MIN entries, of which at
 * least KP_LIST_SPLIT_SMALL_MIN are small (footprint box under KP_LIST_SMALL texels on both
 * axes), bins its small entries into a grid of about KP_LIST_SMALL_PER_CELL entries per cell
 * (at most KP_LIST_SMALL_MAXK cells a side) over their union box. */
#define KP_LIST_SPLIT_MIN 32
#define KP_LIST_SPLIT_SMALL_MIN 16
#define KP_LIST_SMALL 0.25
#define KP_LIST_SMALL_PER_CELL 2.0
#define KP_LIST_SMALL_MAXK 32

/* kiln bake --preview: the fastest bake that still shows the lighting's shape, for an artist's
 * quick look: at most KP_PREVIEW_RAYS directions (the final gather twice that, whatever the
 * volume authors), at most KP_PREVIEW_BOUNCES bounce passes, surfels KP_PREVIEW_SPACING_MUL
 * times as far apart. Applied to options already resolved from the volume's settings (zeros
 * are the defaults). The result is part of the key like any setting, so a later kiln build
 * bakes the volume's own settings again. */
#define KP_PREVIEW_RAYS 64
#define KP_PREVIEW_BOUNCES 3
#define KP_PREVIEW_SPACING_MUL 2.0
void kp_bake_preview(kp_bake_options *o);

/* Both backends' reading of the options: checks the region and points (finite) and resolves
 * spacing, ray counts (bounce passes' and the final gather's) and bounce passes from opt's
 * zeros to the defaults; 0 or -1 with err. */
int kp_bake_settings(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, double *spacing, uint32_t *rays, uint32_t *resolve_rays,
	uint32_t *bounces, kf_error *err);

/* The final gather's resolve_rays directions (3 doubles each): the bounce passes' rays
 * directions (kp_directions(rays, seed)) followed by an independently rotated set of the
 * rest, so the gather reuses the bounce passes' point links; resolve_rays <= rays: a set of
 * its own. Both backends gather along these. */
void kp_resolve_directions(uint32_t rays, uint32_t resolve_rays, uint64_t seed, double *dirs);

/* The bounces past the last of B >= 2 passes as a geometric tail: from lout
 * (4 per surfel, pass B), lprev0 (pass B - 1) and lprev1 (pass B - 2), extends each
 * surfel's last change in place by the cloud-wide area-weighted ratio r: r / (1 - r). */
void kp_bake_bounce_tail(uint32_t S, const float *area, float *lout, const float *lprev0,
	const float *lprev1, double gain_out[4]);

/* A final gather that stops (bake.target_error, docs/baker.md): it runs in rounds over
 * kp_resolve_directions' own set, round 0 the bounce passes' rays directions (their point
 * links come with theirs), the rest of the set dealt into `rounds` later rounds of about
 * max(KP_GATHER_ROUND_MIN, rays / KP_GATHER_ROUND_DIV) directions, round k every rounds-th
 * direction of the spherical Fibonacci set from a residue in bit-reversed order (each round
 * spread over the whole sphere, and so is every prefix of them): a gather that runs every
 * round is the gather without a target, up to the order of its sums.
 * Each time the later rounds double (2, 4, 8, ...), the error of every point's band-0 mean (RGB
 * and A) is estimated from the two halves of them (the first and the second half of the
 * rounds: in bit-reversed order, equally stratified): half the difference of their means,
 * scaled by the later directions' share of all gathered; the volume's estimate is the root sum
 * of those squared over the root sum of the means squared, the band-0 relative RMS the
 * benchmarks measure. The gather stops when that is at most the
 * target, or when every round is done. Serial over the points in their order: the stop
 * depends on the data only, never on threads, chunks or time. */
#define KP_GATHER_ROUND_MIN 16u
#define KP_GATHER_ROUND_DIV 4u

typedef struct kp_gather_rounds {
	uint32_t points;
	uint32_t rays, step;  /* round 0's directions; a later round's (the last may hold more) */
	uint32_t rounds;      /* later rounds */
	uint32_t max_dirs;    /* every round's: resolve_rays */
	uint32_t dirs_done;   /* gathered so far */
	uint32_t later;       /* later rounds done */
	double target;
	const uint8_t *skip;  /* NULL, or per point: nonzero = not in the estimate (kp_bake_options) */
	double error;         /* the estimate after the last round; INFINITY before two later rounds */
	double *last;         /* 4 per point: the band-0 sums after round 0 */
	double *sum;          /* 4 per point: the later rounds' band-0 sums at the last check */
	uint32_t half_dirs[2]; /* [0]: the later directions at the last check */
	uint32_t *residue;    /* rounds: each later round's residue, in order */
} kp_gather_rounds;

/* Rounds for point_count points, rays bounce directions, resolve_rays at most, target > 0,
 * the estimate over the points skip (NULL or per point, kept by pointer) does not mark; the
 * caller gathers in rounds only when resolve_rays holds round 0 and two later rounds
 * (kp_gather_rounds_apply). 0, or -1 with err when out of memory. */
int kp_gather_rounds_init(kp_gather_rounds *r, uint32_t point_count, uint32_t rays,
	uint32_t resolve_rays, double target, const uint8_t *skip, kf_error *err);

/* Whether a bake with these settings gathers in rounds. */
bool kp_gather_rounds_apply(uint32_t rays, uint32_t resolve_rays, double target);

/* Every round's directions in order, r->max_dirs of them (3 doubles each): the first r->rays
 * are kp_directions(rays, seed), the bounce passes' own; then the later rounds one after
 * another. 0, or -1 with err when out of memory. */
int kp_gather_rounds_directions(const kp_gather_rounds *r, uint64_t seed, double *dirs, kf_error *err);

/* How many directions the next round holds (it starts at r->dirs_done). */
uint32_t kp_gather_rounds_next(const kp_gather_rounds *r);

/* The round that gathered directions [r->dirs_done, r->dirs_done + n) has ended; band0 points
 * at point 0's band-0 sums over every direction so far (4 doubles: the sums of Y0 (L(d) +
 * L(-d)) per channel), each next point `stride` doubles on. True when the gather stops here. */
bool kp_gather_rounds_end(kp_gather_rounds *r, uint32_t n, const double *band0, size_t stride);

void kp_gather_rounds_free(kp_gather_rounds *r);

#ifdef __cplusplus
}
#endif
#endif
