/* test_oracle_vs_bake.c - the CPU baker (kp_bake_cpu, 512 ray directions, default settings)
 * against the oracle path tracer on the shared oracle scenes (tests/oracle/scenes.h).
 *
 * Metric, per scene, separately for RGB and for A, per SH band:
 *   rel RMS = sqrt(sum over points, channels and the band's coefficients of (kiln - oracle)^2)
 *             / sqrt(sum of oracle^2)
 * band 0 = coefficient 0, band 1 = coefficients 1..3. Bounds: band 0 <= 5%, band 1 <= 10%.
 * The oracle's own noise on the same metric (sqrt(sum se^2) / sqrt(sum o^2)) is printed and
 * required to be under a fifth of each bound, so a failure is the baker's and not noise.
 *
 * Then the same scenes at kiln bake --preview's settings (pipeline/bake/settings.h
 * kp_bake_preview over the same options: 64 directions, 3 bounces, surfels twice as far
 * apart), against the same oracle with the bounds the preview promises: band 0 <= 12%, band 1
 * <= 25% (the lighting's shape, for a quick look). */
#include <math.h>

#include "pipeline/bake/bake.h"
#include "pipeline/bake/settings.h"
#include "oracle/pathtracer.h"
#include "oracle/scenes.h"
#include "test.h"

typedef struct metric {
	double err2, ref2, noise2;
} metric;

static double rel(const metric *m) { return m->ref2 > 0 ? sqrt(m->err2 / m->ref2) : INFINITY; }
static double noise(const metric *m) { return m->ref2 > 0 ? sqrt(m->noise2 / m->ref2) : INFINITY; }

static void compare(kp_oracle_case *c, uint32_t oracle_samples)
{
	uint32_t n = c->point_count;
	float *kiln = calloc((size_t)n * 16, sizeof(float));
	float *ora = calloc((size_t)n * 16, sizeof(float));
	float *se = calloc((size_t)n * 16, sizeof(float));
	REQUIRE(kiln && ora && se);
	kf_error err = {0};
	kp_oracle_options oo = {.samples = oracle_samples, .seed = 2024, .std_error = se};
	int ro = kp_oracle_sh(&c->scene, c->points, n, &oo, ora, &err);
	CHECKF(ro == 0, "%s: oracle: %s", c->name, err.msg);
	for (int preview = 0; preview < 2 && ro == 0; preview++) {
	kp_bake_options bo = {.rays = 512};
	if (preview)
		kp_bake_preview(&bo);
	kp_bake_stats st = {0};
	int r = kp_bake_cpu(&c->scene, c->points, n, &bo, kiln, &st, &err);
	CHECKF(r == 0, "%s: kp_bake_cpu: %s", c->name, err.msg);
	if (r != 0)
		goto done;

	/* [0] RGB band 0, [1] RGB band 1, [2] A band 0, [3] A band 1 */
	metric m[4] = {{0}};
	for (uint32_t p = 0; p < n; p++)
		for (int coef = 0; coef < 4; coef++)
			for (int ch = 0; ch < 4; ch++) {
				size_t i = (size_t)p * 16 + coef * 4 + ch;
				metric *mm = &m[(ch == 3 ? 2 : 0) + (coef > 0)];
				double d = (double)kiln[i] - ora[i];
				mm->err2 += d * d;
				mm->ref2 += (double)ora[i] * ora[i];
				mm->noise2 += (double)se[i] * se[i];
			}
	static const char *label[4] = {"RGB band 0", "RGB band 1", "A band 0", "A band 1"};
	static const double full_bound[4] = {0.05, 0.10, 0.05, 0.10}, preview_bound[4] = {0.12, 0.25, 0.12, 0.25};
	const double *bound = preview ? preview_bound : full_bound;
	printf("%s%s: %u points, %u triangles; bake %.2f s (%llu surfels, %u directions), oracle %u "
		"samples/point\n", c->name, preview ? " (preview)" : "", n, c->scene.tri_count, st.seconds,
		(unsigned long long)st.surfels, bo.rays, oracle_samples);
	for (int k = 0; k < 4; k++) {
		printf("  %-10s rel RMS %6.2f%% (bound %4.1f%%, oracle noise %.2f%%)\n", label[k],
			100 * rel(&m[k]), 100 * bound[k], 100 * noise(&m[k]));
		CHECKF(noise(&m[k]) <= bound[k] / 5, "%s %s: oracle noise %.3f%% too large", c->name, label[k],
			100 * noise(&m[k]));
		CHECKF(rel(&m[k]) <= bound[k], "%s%s %s: kiln vs oracle rel RMS %.2f%% > %.0f%%", c->name,
			preview ? " (preview)" : "", label[k], 100 * rel(&m[k]), 100 * bound[k]);
	}
	}
done:
	free(kiln);
	free(ora);
	free(se);
}

int main(void)
{
	kp_oracle_case c;
	REQUIRE(kp_oracle_scene_emissive_room(&c) == 0);
	compare(&c, 65536); /* the panel covers ~4% of the sphere: many samples for its edge */
	kp_oracle_case_free(&c);
	REQUIRE(kp_oracle_scene_sun_court(&c) == 0);
	compare(&c, 16384);
	kp_oracle_case_free(&c);
	return test_finish();
}
