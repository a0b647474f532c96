/* blend.h - offline priority blending (the seed: where volumes overlap, the lower-priority
 * volume takes the higher one's result, so the runtime's hard switch between boxes shows no
 * seam).
 *
 * Every voxel centre of the lower volume that lies inside a higher-priority box is replaced
 * by the trilinear sample of the highest such volume, read through formats/sampler.h from
 * its encoded container (the bytes the runtime sees, so the two agree exactly). This makes a
 * volume depend on the output of every higher-priority volume it overlaps: their keys are in
 * its key (kp_volume_key_compute's dep keys) and they must be built first. */
#ifndef KILN_BLEND_H
#define KILN_BLEND_H

#include <stdint.h>

#include "../formats/error.h"
#include "world.h"

/* Blends volume vi's baked SH (bake layout, dims from kp_volume_grid) with the encoded
 * containers at kvol_paths (its higher-priority overlapping volumes, kp_volume_deps order).
 * *replaced (may be NULL) gets the number of voxels taken over. -1 with err when a container
 * cannot be read. */
int kp_blend_volume(const kp_world *w, uint32_t vi, const uint32_t dims[3], float *sh,
	const char *const *kvol_paths, uint32_t count, uint64_t *replaced, kf_error *err);

#endif
