/* shard.h - the volumes of a plan split among N machines (kiln build --shard I/N, kiln plan),
 * the same way on every machine: the partition depends on the keys and the estimated costs
 * alone, which depend on the world's content alone.
 *
 * A volume and the volumes it blends with (its dependencies, transitively, and theirs: a
 * connected group of the blending graph) are one *unit*: a unit goes to one shard whole, so
 * a volume never waits for a higher-priority volume another machine bakes. A volume's cost is
 * its estimated bake (pipeline/volume/estimate.h): samples (voxels) x surfels (at least one
 * of each); a unit's is the sum of its volumes'. Units are dealt out largest cost first (ties:
 * the smallest key in the unit first), each to the shard with the least cost so far (ties: the
 * lowest shard), the longest-processing-time rule, within 4/3 of the best balance.
 *
 * Every shard uploads what it baked to the shared cache; a last build without --shard then
 * finds every volume in the cache and bakes nothing (docs/farm.md). */
#ifndef KILN_SHARD_H
#define KILN_SHARD_H

#include <stdint.h>

#include "formats/error.h"
#include "pipeline/build/plan.h"

typedef struct kp_shard_job {
	uint32_t vol;           /* volume index in the world */
	uint64_t samples;       /* kp_volume_estimate's samples and surfels (rounded) */
	uint64_t surfels;
	double cost;            /* samples x surfels */
	uint32_t unit;          /* its unit: the index of the unit's first volume in priority order */
	uint32_t shard;         /* 0-based */
} kp_shard_job;

typedef struct kp_shard_plan {
	uint32_t count;         /* volumes */
	uint32_t shards;
	kp_shard_job *jobs;     /* by volume index */
	double *load;           /* per shard: the sum of its jobs' costs */
} kp_shard_plan;

/* Splits plan p's volumes among shards (1 or more). 0, or -1 with err (KF_ERR_NOMEM; an
 * estimate's error: a singular instance transform); free with kp_shard_plan_free either way. */
int kp_shard_plan_make(const kp_plan *p, uint32_t shards, kp_shard_plan *out, kf_error *err);

void kp_shard_plan_free(kp_shard_plan *sp);

/* Parses "I/N" (0 <= I < N <= 65536); 0, or -1 when it is not that. */
int kp_shard_parse(const char *s, uint32_t *index, uint32_t *count);

#endif
