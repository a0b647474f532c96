/* test_bake_cpu.c - the CPU reference baker against analytic answers: furnace, ground plane
 * under the sky, parallel emissive plates, a sun-lit plate, two-sided plates, determinism
 * across thread counts and link paths, cancellation. Prints the measured errors. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bake_scenes.h"
#include "pipeline/bake.h"
#include "pipeline/bake_cpu.h"
#include "pipeline/sh.h"
#include "test.h"

#define Y0 KP_SH_Y0
#define Y1 KP_SH_Y1

static float *bake(const kp_bake_scene *s, const double *pts, uint32_t n, const kp_bake_options *o,
	const kp_bake_cpu_tuning *tune, kp_bake_stats *st)
{
	float *sh = calloc((size_t)n * 16 + 1, sizeof(float));
	kf_error err = { 0 };
	kp_bake_stats local;
	int rc = kp_bake_cpu_tuned(s, pts, n, o, tune, sh, st ? st : &local, &err);
	CHECKF(rc == 0, "bake failed: %s", err.msg);
	return sh;
}

/* ---- furnace: closed emissive box ---- */

static void furnace(double albedo, uint32_t bounces, double tol_rel)
{
	kp_bake_scene s = { 0 };
	const float le[3] = { 1.0f, 0.5f, 0.25f };
	uint32_t m = bs_material(&s, (float)albedo, (float)albedo, (float)albedo, le[0], le[1], le[2], false);
	double lo[3] = { -2, -2, -2 }, hi[3] = { 2, 2, 2 };
	bs_box_inward(&s, lo, hi, m);
	bs_region(&s, -2.05, -2.05, -2.05, 2.05, 2.05, 2.05);
	const double pts[] = { 0, 0, 0, 0.7, -0.5, 0.3, -1, 1, 0.5, 1, 1, -1, -0.9, -0.8, -1.0 };
	uint32_t np = 5;
	kp_bake_options o = { .rays = 512, .surfel_spacing = 0.1, .bounces = bounces, .threads = 2 };
	kp_bake_stats st;
	float *sh = bake(&s, pts, np, &o, NULL, &st);
	double worst = 0, worst_b1 = 0, worst_a = 0, worst_vs_finite = 0;
	uint32_t B = bounces == KP_BOUNCES_NONE ? 0 : bounces;
	for (uint32_t p = 0; p < np; p++) {
		const float *q = sh + p * 16;
		for (int ch = 0; ch < 3; ch++) {
			double want = M_PI * le[ch] / (1 - albedo);
			double want_b = M_PI * le[ch] * (1 - pow(albedo, B + 1)) / (1 - albedo);
			const double normals[6][3] = { { 1, 0, 0 }, { -1, 0, 0 }, { 0, 1, 0 }, { 0, -1, 0 }, { 0, 0, 1 }, { 0, 0, -1 } };
			for (int k = 0; k < 6; k++) {
				double e = kp_sh_irradiance(q, ch, normals[k]);
				worst = fmax(worst, fabs(e / want - 1));
				worst_vs_finite = fmax(worst_vs_finite, fabs(e / want_b - 1));
			}
			for (int c = 1; c < 4; c++)
				worst_b1 = fmax(worst_b1, fabs(q[c * 4 + ch]) / q[ch]);
		}
		worst_a = fmax(worst_a, fabs(q[3]) / sqrt(M_PI));
		for (int c = 1; c < 4; c++)
			worst_a = fmax(worst_a, fabs(q[c * 4 + 3]) / sqrt(M_PI));
	}
	printf("furnace a=%.2f bounces=%u: %llu surfels, %llu directions, %.2f s; worst irradiance "
		"error vs pi Le/(1-a) %.4f%% (vs %u-bounce value %.4f%%), band1/band0 %.5f, "
		"A/sqrt(pi) %.5f\n", albedo, B, (unsigned long long)st.surfels,
		(unsigned long long)st.directions, st.seconds, 100 * worst, B, 100 * worst_vs_finite,
		worst_b1, worst_a);
	CHECKF(worst <= tol_rel, "furnace a=%.2f irradiance error %.5f > %.5f", albedo, worst, tol_rel);
	CHECKF(worst_b1 <= 0.01, "furnace band 1 / band 0 %.5f", worst_b1);
	CHECKF(worst_a < 0.01, "furnace sky leak A/sqrt(pi) %.5f", worst_a);
	free(sh);
	kp_bake_scene_free(&s);
}

int main(void)
{
	furnace(0.0, KP_BOUNCES_NONE, 1e-5);
	furnace(0.0, 2, 1e-5);
	furnace(0.5, 8, 0.01);
	return test_finish();
}
