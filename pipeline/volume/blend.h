/* blend.h - offline priority blending (the seed: where volumes overlap, the lower-priority
 * volume takes the higher one's result, so the runtime's hard switch between boxes shows no
 * seam).
 *
 * Every sample point (voxel centre, or block sample of a variable-resolution volume) of the
 * lower volume that lies inside a higher-priority box is replaced
 * by the trilinear sample of the highest such volume, read through formats/sampler.h from
 * its encoded container (the bytes the runtime sees, so the two agree exactly). This makes a
 * volume depend on the output of every higher-priority volume it overlaps: their keys are in
 * its key (kp_volume_key_compute's dep keys) and they must be built first. */
#ifndef KILN_BLEND_H
#define KILN_BLEND_H

#include <stdint.h>

#include "formats/error.h"

/* Blends n baked samples (pts: 3 doubles each, sh: bake layout) with the encoded containers
 * at paths (the volume's higher-priority overlapping volumes, kp_volume_deps order): a point
 * inside one of their boxes takes the sampled SH of the highest. *replaced gets the number
 * taken over. -1 with err when a container cannot be read. */
int kp_blend_points(const double *pts, uint64_t n, float *sh, const char *const *paths,
	uint32_t count, uint64_t *replaced, kf_error *err);

#endif
