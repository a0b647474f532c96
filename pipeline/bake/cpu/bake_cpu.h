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
#include "pipeline/bake/settings.h"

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
	                           above it the lists are rebuilt each pass in chunks (same bytes) */
} kp_bake_cpu_tuning;

/* kp_bake_cpu with tuning (NULL = defaults). */
int kp_bake_cpu_tuned(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning, float *sh_out,
	kp_bake_stats *stats, kf_error *err);

#ifdef __cplusplus
}
#endif
#endif
