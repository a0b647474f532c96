/* bench_bake_vk.c - the same volumes baked on the CPU reference and on Vulkan in one run, with
 * the time ratio, both surfel counts (far surfels included: they must agree) and how far the
 * results are apart (relative RMS over the points of band 0 and of band 1, RGB and A, as
 * tests/test_bake_vk.c measures them). Not a test: it prints figures. Scenes: the oracle's
 * emissive room and sun court, and the sample world's volumes; settings from argv:
 * [rays] [spacing] (default 32 directions, 0.25 m: lavapipe bakes several times slower than
 * the CPU baker on the same cores). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "oracle/scenes.h"
#include "sample_world.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/vulkan/bake_vk.h"
#include "pipeline/bake/gather.h"
#include "pipeline/world/index.h"
#include "pipeline/world/world.h"

/* rel[0] band 0 RGB, [1] band 1 RGB, [2] band 0 A, [3] band 1 A (band 1 over band 0's energy) */
static void rel_rms(const float *a, const float *b, uint32_t n, double rel[4])
{
	double d0[2] = { 0, 0 }, d1[2] = { 0, 0 }, e0[2] = { 0, 0 };
	for (uint32_t p = 0; p < n; p++)
		for (int c = 0; c < 4; c++)
			for (int ch = 0; ch < 4; ch++) {
				int k = ch == 3;
				double x = a[p * 16 + c * 4 + ch], y = b[p * 16 + c * 4 + ch];
				if (c == 0) {
					d0[k] += (x - y) * (x - y);
					e0[k] += y * y;
				} else {
					d1[k] += (x - y) * (x - y);
				}
			}
	for (int k = 0; k < 2; k++) {
		rel[k * 2] = e0[k] > 0 ? sqrt(d0[k] / e0[k]) : sqrt(d0[k]);
		rel[k * 2 + 1] = e0[k] > 0 ? sqrt(d1[k] / e0[k]) : sqrt(d1[k]);
	}
}

static void run(const char *name, const kp_bake_scene *s, const double *pts, uint32_t n,
	const kp_bake_options *o)
{
	float *c = calloc((size_t)n * 16 + 1, sizeof(float)), *v = calloc((size_t)n * 16 + 1, sizeof(float));
	kp_bake_stats sc = {0}, sv = {0};
	kf_error err = {0};
	if (kp_bake_cpu(s, pts, n, o, c, &sc, &err) || kp_bake_vk(s, pts, n, o, v, &sv, &err)) {
		printf("%-28s failed: %s\n", name, err.msg);
	} else {
		double rel[4];
		rel_rms(v, c, n, rel);
		printf("%-18s surfels cpu %7llu vk %7llu %5u points %3u dirs  cpu %7.3f s  vulkan %7.3f s  "
			"vulkan/cpu %6.2fx  rel RMS RGB b0 %.4f%% b1 %.4f%%  A b0 %.4f%% b1 %.4f%%\n", name,
			(unsigned long long)sc.surfels, (unsigned long long)sv.surfels, n, o->rays, sc.seconds,
			sv.seconds, sv.seconds / fmax(sc.seconds, 1e-9), 100 * rel[0], 100 * rel[1],
			100 * rel[2], 100 * rel[3]);
	}
	fflush(stdout);
	free(c);
	free(v);
}

int main(int argc, char **argv)
{
	uint32_t rays = argc > 1 ? (uint32_t)atoi(argv[1]) : 32;
	double spacing = argc > 2 ? atof(argv[2]) : 0.25;
	char dev[256] = "";
	if (!kp_bake_vk_available(dev, sizeof dev)) {
		fprintf(stderr, "bench_bake_vk: no Vulkan device\n");
		return 1;
	}
	printf("vulkan device: %s; %u directions, %.3f m surfels, 3 bounces\n", dev, rays, spacing);
	kp_bake_options o = {.rays = rays, .surfel_spacing = spacing, .bounces = 3, .seed = 1};
	kp_oracle_case c;
	memset(&c, 0, sizeof c);
	if (kp_oracle_scene_emissive_room(&c) == 0) {
		run("emissive room", &c.scene, c.points, c.point_count, &o);
		kp_oracle_case_free(&c);
	}
	memset(&c, 0, sizeof c);
	if (kp_oracle_scene_sun_court(&c) == 0) {
		run("sun court", &c.scene, c.points, c.point_count, &o);
		kp_oracle_case_free(&c);
	}
	kp_world w;
	kp_index ix;
	kf_error err = {0};
	if (kp_load_sample_world("bench_bake_vk", getenv("KILN_SOURCE_DIR"), &w, &ix) == 0) {
		for (uint32_t v = 0; v < w.volume_count; v++) {
			kp_bake_scene scene;
			if (kp_gather_scene(&w, &ix, v, &scene, &err) != 0)
				continue;
			uint32_t dims[3];
			kp_volume_grid(&w.volumes[v], dims);
			double *pts = kp_volume_points(&w.volumes[v], dims);
			char name[128];
			snprintf(name, sizeof name, "world %s", w.volumes[v].name);
			run(name, &scene, pts, dims[0] * dims[1] * dims[2], &o);
			free(pts);
			kp_bake_scene_free(&scene);
		}
		kp_index_free(&ix);
		kp_world_free(&w);
	}
	return 0;
}
