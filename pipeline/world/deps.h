/* deps.h - what each GI volume depends on: the files whose content reaches its influence
 * region and the higher-priority volumes it blends with. Used by `kiln graph`, `kiln query`
 * and the build's keys. */
#ifndef KILN_DEPS_H
#define KILN_DEPS_H

#include <stdbool.h>
#include <stdint.h>

#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

typedef struct kp_volume_deps {
	uint32_t *files; uint32_t file_count;     /* sorted file indices */
	uint32_t *volumes; uint32_t volume_count; /* higher-priority overlapping volumes, sorted */
	uint64_t instance_count, light_count;     /* inputs reaching the region (not excluded) */
} kp_volume_deps;

/* Computes the dependencies of volume vi: its own chain, the chains and scene files of the
 * instances (excluded ones too: their flag is an input) and lights that reach its region, its
 * wad's manifest, and the volumes of higher priority whose boxes overlap its box. 0, or -1
 * with err on out of memory (*out is then empty; kp_volume_deps_free may still be called). */
int kp_volume_deps_compute(const kp_world *w, const kp_index *ix, uint32_t vi, kp_volume_deps *out,
	kf_error *err);

void kp_volume_deps_free(kp_volume_deps *d);

/* True when the oriented boxes of volumes a and b intersect (separating axis test). */
bool kp_volumes_overlap(const kp_volume *a, const kp_volume *b);

/* All files reachable from file f along graph edges (f included), as a sorted index array:
 * *out malloc'd, returns the count; UINT32_MAX (and *out NULL) when out of memory. */
uint32_t kp_files_reachable(const kp_world *w, uint32_t f, uint32_t **out);

#endif
