/* bench_bake_vk.c - the same volumes baked on the CPU reference and on Vulkan in one run, with
 * the time ratio and how far the results are apart (relative RMS of band 0 over the points).
 * Not a test: it prints figures. Scenes: the oracle's emissive room and sun court, and the
 * sample world's smallest volume; settings from argv: [rays] [spacing]. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "oracle/scenes.h"
#include "pipeline/bake.h"
#include "pipeline/bake_vk.h"
#include "pipeline/gather.h"
#include "pipeline/index.h"
#include "pipeline/world.h"

static double rel_band0(const float *a, const float *b, uint32_t n)
{
	double d = 0, e = 0;
	for (uint32_t p = 0; p < n; p++)
		for (int ch = 0; ch < 4; ch++) {
			double x = a[p * 16 + ch], y = b[p * 16 + ch];
			d += (x - y) * (x - y);
			e += y * y;
		}
	return e > 0 ? sqrt(d / e) : sqrt(d);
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
		printf("%-28s %7llu surfels %5u points %4u dirs  cpu %8.3f s  vulkan %8.3f s  "
			"vulkan/cpu %6.2fx  band0 rel RMS %.4f%%\n", name, (unsigned long long)sc.surfels, n,
			o->rays, sc.seconds, sv.seconds, sv.seconds / fmax(sc.seconds, 1e-9),
			100 * rel_band0(v, c, n));
	}
	fflush(stdout);
	free(c);
	free(v);
}

int main(int argc, char **argv)
{
	uint32_t rays = argc > 1 ? (uint32_t)atoi(argv[1]) : 64;
	double spacing = argc > 2 ? atof(argv[2]) : 0.1;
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
	const char *src = getenv("KILN_SOURCE_DIR");
	char path[4096];
	snprintf(path, sizeof path, "%s/manifests/forest/forest.wad.json", src ? src : ".");
	const char *m[1] = {path};
	kp_world w;
	kf_error err = {0};
	if (kp_world_load(m, 1, NULL, &w, &err) == 0) {
		kp_index ix;
		kp_index_build(&w, &ix);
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
	} else {
		printf("sample world: %s\n", err.msg);
	}
	kp_world_free(&w);
	return 0;
}
