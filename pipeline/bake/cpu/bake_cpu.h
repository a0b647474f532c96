/* bake_cpu.h - the CPU reference baker's tuning knobs, for tests and experiments (the
 * discretisation both backends share is settings.h).
 *
 * kp_bake_cpu (pipeline/bake/bake.h) is kp_bake_cpu_tuned with every knob at its default. The
 * knobs change the discretisation, never the quantity baked: tests use them to measure what
 * a choice costs (texel ratio: leaks against edge fattening) and to run the memory-bounded
 * path on small scenes. */
#ifndef KILN_BAKE_CPU_H
#define KILN_BAKE_CPU_H

#include <stdint.h>

#include "pipeline/bake/bake.h"
#include "pipeline/bake/lists.h"
#include "pipeline/bake/settings.h"
#include "pipeline/bake/surfel.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct kp_bake_cpu_tuning {
	double texel_ratio;     /* list texel / surfel spacing, 0 = KP_BAKE_TEXEL_RATIO */
	double plane_eps;       /* own-surface skip distance / surfel spacing, 0 = KP_BAKE_PLANE_EPS */
	double shadow_offset;   /* shadow ray origin offset / surfel spacing, 0 = KP_BAKE_SHADOW_OFFSET */
	double far_ratio;       /* far surfel size / distance outside the region, 0 = KP_BAKE_FAR_RATIO,
	                           < 0 = no far surfels (clip to the region) */
	double far_extent;      /* how far beyond the region far surfels are kept / the region's
	                           diagonal, 0 = KP_BAKE_FAR_EXTENT, < 0 = no far surfels */
	int no_tail;            /* 1: stop after the bounce passes (no geometric tail for the
	                           bounces not run): measures what B passes alone give */
	uint64_t link_budget;   /* bytes for neighbour links kept across passes, 0 = 512 MiB;
	                           above it the surfels' links alone are kept when they fit (the
	                           points' made in the resolve in chunks), else the lists are
	                           rebuilt each pass in chunks; the same bytes every way */
	/* called (may be NULL) from the baking thread with every surfel's outgoing radiance (4
	 * per surfel, as kp_bake_cpu_surfel_light.lout) after the direct light (stage "direct",
	 * pass 0), after each bounce pass k (stage "bounce", pass k) and after the geometric tail
	 * (stage "tail", pass = the passes run) when it runs: kiln bake --stop-after's dump. It
	 * changes nothing the bake computes. */
	void (*on_pass)(void *user, const char *stage, uint32_t pass, const kp_surfels *s,
		const float *lout);
	void *on_pass_user;
} kp_bake_cpu_tuning;

/* kp_bake_cpu with tuning (NULL = defaults). */
int kp_bake_cpu_tuned(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning, float *sh_out,
	kp_bake_stats *stats, kf_error *err);

/* ---- what the bake works on, for kiln debug (cmd/debug.c) ----
 *
 * The baker's own steps, exported so a debug view shows exactly what a bake uses rather than
 * a copy that could drift: kp_bake_cpu_tuned calls these same functions. */

/* The surfel cloud a bake of scene with opt and tuning cuts: kp_surfelize_far at the spacing
 * kp_bake_settings resolves (in *spacing, may be NULL), the far ratio and far extent (x the
 * region's diagonal) of the tuning or settings.h. opt->threads and opt->cancel are used.
 * Returns 0, or -1 with err (KF_ERR_CANCELLED when cancelled); *out is then empty. */
int kp_bake_cpu_surfelize(const kp_bake_scene *scene, const kp_bake_options *opt,
	const kp_bake_cpu_tuning *tuning, kp_surfels *out, double *spacing, kf_error *err);

/* What the list grids of a bake cover: the region, the points and every surfel's footprint
 * box (with room for its reach). */
void kp_bake_cpu_bounds(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_surfels *s, kf_aabb *out);

/* The list grid of bounce direction k (0 <= k < the resolved rays, in *rays, may be NULL) that
 * a bake of scene at the points with opt and tuning builds over the cloud s (which must be
 * kp_bake_cpu_surfelize's): the direction kp_directions(rays, seed) gives, the texel (the
 * spacing x the texel ratio), the bounds of kp_bake_cpu_bounds and the jitter of (seed, k), the
 * seed resolved as the bake resolves it (0 means 1). *max_texels (may be NULL) gets
 * kp_list_grid_max_texels, what kp_lists_alloc needs. Returns 0, or -1 with err
 * (KF_ERR_SCHEMA when k is out of range, KF_ERR_LIMIT for a grid the bake would refuse). */
int kp_bake_cpu_list_grid(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning, const kp_surfels *s,
	uint32_t k, kp_list_grid *g, uint32_t *rays, uint64_t *max_texels, kf_error *err);

/* Every surfel's light after a bake's bounce passes (kp_bake_cpu_surfel_light). */
typedef struct kp_bake_cpu_surfel_light {
	kp_surfels s;   /* the cloud baked: kp_bake_cpu_surfelize's */
	float *lout;    /* 4 per surfel: outgoing radiance after the last bounce pass and the
	                   geometric tail, what the samples' final gather reads: RGB (emission +
	                   albedo / pi x irradiance from the lights and their bounces, sky black)
	                   and A (the light of a uniform white unit sky after its bounces, with the
	                   monochrome albedo) */
	float *sky;     /* 1 per surfel: the A irradiance the last bounce pass gathered over pi:
	                   1 under an open hemisphere of unit sky, 0 where none reaches (the sky
	                   light bounced up to passes - 1 times included); all 0 when passes is 0 */
	uint32_t passes; /* bounce passes run (0 for KP_BOUNCES_NONE: lout is the direct light) */
} kp_bake_cpu_surfel_light;

/* Bakes scene with opt and tuning as kp_bake_cpu_tuned does and hands back the surfels and
 * their light instead of resolving the points: the points (may be 0) only widen the list
 * grids' bounds (kp_bake_cpu_bounds), so pass the bake's to get its bytes exactly. Returns 0,
 * or -1 with err (*out then empty). Free with kp_bake_cpu_surfel_light_free. */
int kp_bake_cpu_surfel_light_of(const kp_bake_scene *scene, const double *points,
	uint32_t point_count, const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning,
	kp_bake_cpu_surfel_light *out, kf_error *err);

void kp_bake_cpu_surfel_light_free(kp_bake_cpu_surfel_light *l);

#ifdef __cplusplus
}
#endif
#endif
