/* blend.c - replace the overlap with the higher-priority volume's samples. */
#include "pipeline/volume/blend.h"

#include <stdlib.h>
#include <string.h>

#include "formats/sampler.h"

int kp_blend_points(const double *pts, uint64_t n, float *sh, const char *const *paths,
	uint32_t count, uint64_t *replaced, kf_error *err)
{
	*replaced = 0;
	if (count == 0)
		return 0;
	kf_sampler s;
	if (kf_sampler_load(&s, paths, count, err) != 0) {
		kf_sampler_free(&s);
		return -1;
	}
	for (uint64_t i = 0; i < n; i++) {
		kf_vec3 q = kf_v3(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
		if (kf_sampler_pick(&s, q) == KF_SAMPLE_NONE)
			continue;
		kf_gi_sample g;
		kf_sampler_sample(&s, q, kf_v3(0, 0, 0), 0, NULL, &g);
		memcpy(sh + i * 16, g.sh, sizeof g.sh);
		(*replaced)++;
	}
	kf_sampler_free(&s);
	return 0;
}

