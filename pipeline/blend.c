/* blend.c - replace the overlap with the higher-priority volume's samples. */
#include "blend.h"

#include <stdlib.h>
#include <string.h>

#include "../formats/sampler.h"
#include "gather.h"

int kp_blend_volume(const kp_world *w, uint32_t vi, const uint32_t dims[3], float *sh,
	const char *const *kvol_paths, uint32_t count, uint64_t *replaced, kf_error *err)
{
	if (replaced)
		*replaced = 0;
	if (count == 0)
		return 0;
	kf_sampler s;
	if (kf_sampler_load(&s, kvol_paths, count, err) != 0) {
		kf_sampler_free(&s);
		return -1;
	}
	double *pts = kp_volume_points(&w->volumes[vi], dims);
	size_t n = (size_t)dims[0] * dims[1] * dims[2];
	uint64_t r = 0;
	for (size_t i = 0; i < n; i++) {
		kf_vec3 q = kf_v3(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
		if (kf_sampler_pick(&s, q) == KF_SAMPLE_NONE)
			continue;
		kf_gi_sample g;
		kf_sampler_sample(&s, q, kf_v3(0, 0, 0), 0, NULL, &g);
		memcpy(sh + i * 16, g.sh, sizeof g.sh);
		r++;
	}
	free(pts);
	kf_sampler_free(&s);
	if (replaced)
		*replaced = r;
	return 0;
}
