/* bench_bake.c - for each sample-world volume: surfels, voxels, directions, bake seconds and
 * surfel x direction updates per second of the CPU baker; and, in the same run, the time the
 * Embree path tracer needs to reach the same error, with the ratio. With --spacing, instead,
 * the error/time curve of the surfel spacing: each volume baked at its own settings but the
 * surfel spacing, which runs over the fractions of its voxel size given (0: as authored),
 * its surfels, bake seconds and error; what the default spacing (pipeline/volume/volbake.h
 * KP_SPACING_PER_VOXEL) is chosen from. Never pass/fail.
 *
 * Error is measured at up to 120 probe voxels (at least 0.3 m from every triangle and not
 * inside geometry: kp_pick_probes)
 * against a reference path trace of 65536 samples per probe: kiln's band-0 relative RMS
 * (RGB and A together) e_k; then the path tracer with 64, 128, ... samples (another seed)
 * until its own error is <= e_k; its time per probe times the volume's voxel count is the
 * time it would need for the whole volume.
 *
 * With --dense, one more volume: a box over the middle of the clearing, 20 x 10 x 20 m at
 * 0.3125 m voxels (64 x 32 x 64 = 131,072 voxels), baked with the clearing's settings (its
 * surfel spacing as authored, not a quarter of the finer voxel): where kiln's cost (per surfel
 * and direction) and the path tracer's (per voxel) part ways.
 *
 * With --target E, every bake's final gather stops at error estimate E (bake.target_error,
 * docs/baker.md); the row says where ("dirs" then reads rays/gathered@estimate).
 *
 * usage: bench_bake [SOURCE_DIR] [--volume NAME] [--dense] [--target E] [--spacing FRACTION...] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../tests/oracle/compare.h"
#include "../tests/sample_world.h"
#include "../tests/oracle/pathtracer.h"
#include "pipeline/bake/gather.h"
#include "pipeline/world/index.h"
#include "pipeline/volume/volbake.h"
#include "pipeline/world/world.h"

static double now(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* band-0 relative RMS, RGB and A together (tests/oracle/compare.h) */
static double band0_err(const float *a, const float *ref, uint32_t n)
{
	double r[2];
	kp_compare_bands(a, ref, n, r);
	return r[0];
}

/* The --spacing rows of one volume: baked at each fraction of its voxel size (0: as
 * authored), its error at the probes against ref. */
static int spacing_rows(const kp_bake_scene *scene, const kp_volume *vol, const char *id, const double *pts,
	uint32_t total, const uint32_t *idx, uint32_t n, const float *ref, const double *fr, int nf)
{
	kf_error err = {0};
	float *sh = malloc(sizeof(float) * 16 * total), *ks = malloc(sizeof(float) * 16 * (n + 1));
	for (int f = 0; f < nf; f++) {
		kp_bake_options bo = kp_volume_bake_options(vol);
		if (fr[f] > 0)
			bo.surfel_spacing = fr[f] * vol->def.voxel_size;
		kp_bake_stats st = {0};
		double t0 = now();
		if (kp_bake_cpu(scene, pts, total, &bo, sh, &st, &err) != 0) {
			fprintf(stderr, "bake: %s\n", err.msg);
			return -1;
		}
		double tb = now() - t0;
		for (uint32_t i = 0; i < n; i++)
			memcpy(ks + 16 * i, sh + 16 * (size_t)idx[i], 16 * sizeof(float));
		char frs[32] = "authored";
		if (fr[f] > 0)
			snprintf(frs, sizeof frs, "%.2f", fr[f]);
		printf("%-18s %7.3g %9.3g %9s %9llu %8.2f %8.2f%%\n", id, vol->def.voxel_size, bo.surfel_spacing,
			frs, (unsigned long long)st.surfels, tb, 100 * band0_err(ks, ref, n));
		fflush(stdout);
	}
	free(sh);
	free(ks);
	return 0;
}

int main(int argc, char **argv)
{
	const char *src = argc > 1 ? argv[1] : ".";
	const char *only = NULL;
	double fr[16];
	int nf = 0, sweep = 0, dense = 0;
	double target = 0;
	for (int i = 2; i < argc; i++) {
		if (strcmp(argv[i], "--volume") == 0 && i + 1 < argc)
			only = argv[++i];
		else if (strcmp(argv[i], "--spacing") == 0)
			sweep = 1;
		else if (strcmp(argv[i], "--dense") == 0)
			dense = 1;
		else if (strcmp(argv[i], "--target") == 0 && i + 1 < argc)
			target = atof(argv[++i]);
		else if (sweep && nf < 16)
			fr[nf++] = atof(argv[i]);
		else {
			fprintf(stderr, "usage: bench_bake [SOURCE_DIR] [--volume NAME] [--dense] [--target E] [--spacing FRACTION...]\n");
			return 2;
		}
	}
	if (sweep && nf == 0) {
		const double def[] = {0, 0.1, 0.2, 0.3, 0.45, 0.7};
		for (nf = 0; nf < 6; nf++)
			fr[nf] = def[nf];
	}
	kp_world w;
	kp_index ix;
	kf_error err = {0};
	if (kp_load_sample_world("bench_bake", src, &w, &ix) != 0)
		return 1;
	if (sweep)
		printf("%-18s %7s %9s %9s %9s %8s %9s\n", "volume", "voxel m", "spacing m", "fraction", "surfels",
			"bake s", "b0 err");
	else
		printf("%-18s %8s %8s %9s %9s %12s %9s %10s %12s %8s\n", "volume", "surfels", "voxels", "dirs",
			"bake s", "upd/s", "kiln err", "pt spp", "pt s (vol)", "ratio");
	for (uint32_t v = 0; v < w.volume_count + (uint32_t)dense; v++) {
		bool is_dense = v == w.volume_count;
		uint32_t vi = v;
		double dense_spacing = 0;
		if (is_dense) {
			/* the clearing, narrowed to 20 x 10 x 20 m about its centre at 0.3125 m voxels */
			for (vi = 0; vi < w.volume_count && strcmp(w.volumes[vi].name, "clearing") != 0; vi++)
				;
			if (vi == w.volume_count) {
				fprintf(stderr, "bench_bake: --dense: no volume 'clearing' in the sample world\n");
				return 1;
			}
			kp_volume *cv = &w.volumes[vi];
			dense_spacing = kp_volume_bake_options(cv).surfel_spacing;
			double half[3] = {10, 5, 10};
			for (int c = 0; c < 3; c++) {
				double l = sqrt(cv->def.transform.m[4 * c] * cv->def.transform.m[4 * c] +
					cv->def.transform.m[4 * c + 1] * cv->def.transform.m[4 * c + 1] +
					cv->def.transform.m[4 * c + 2] * cv->def.transform.m[4 * c + 2]);
				for (int r = 0; r < 3; r++)
					cv->def.transform.m[4 * c + r] *= half[c] / l;
			}
			cv->def.voxel_size = 0.3125;
			cv->def.memory_budget = 64u << 20;
		}
		const kp_volume *vol = &w.volumes[vi];
		if (only && !is_dense && strcmp(only, vol->name) != 0)
			continue;
		kp_bake_scene scene;
		if (kp_gather_scene(&w, &ix, vi, &scene, &err) != 0)
			return 1;
		uint32_t dims[3];
		kp_volume_grid(vol, dims);
		double *pts = kp_volume_points(vol, dims);
		uint32_t total = dims[0] * dims[1] * dims[2];
		/* probes, and the reference there */
		uint32_t cap = 120;
		double *pp = malloc(sizeof(double) * 3 * cap);
		uint32_t *idx = malloc(sizeof(uint32_t) * cap);
		uint32_t n = kp_pick_probes(&scene, pts, total, cap, 0.3, pp, idx);
		float *ks = malloc(sizeof(float) * 16 * (n + 1)), *ref = malloc(sizeof(float) * 16 * (n + 1));
		float *pt = malloc(sizeof(float) * 16 * (n + 1));
		kp_oracle_options ro = {.samples = 65536, .seed = 7};
		if (kp_oracle_sh(&scene, pp, n, &ro, ref, &err) != 0)
			return 1;
		char id[256];
		snprintf(id, sizeof id, "%s/%s%s", w.wads[vol->wad].name, vol->name, is_dense ? "-dense" : "");
		if (sweep) {
			if (spacing_rows(&scene, vol, id, pts, total, idx, n, ref, fr, nf) != 0)
				return 1;
		} else {
			float *sh = malloc(sizeof(float) * 16 * total);
			kp_bake_options bo = kp_volume_bake_options(vol);
			if (is_dense)
				bo.surfel_spacing = dense_spacing;
			bo.target_error = target;
			kp_bake_stats st = {0};
			double t0 = now();
			if (kp_bake_cpu(&scene, pts, total, &bo, sh, &st, &err) != 0) {
				fprintf(stderr, "bake: %s\n", err.msg);
				return 1;
			}
			double tb = now() - t0;
			for (uint32_t i = 0; i < n; i++)
				memcpy(ks + 16 * i, sh + 16 * (size_t)idx[i], 16 * sizeof(float));
			double ek = band0_err(ks, ref, n);
			uint32_t spp = 64;
			double tpt = 0, ept = INFINITY;
			for (; spp <= 65536; spp *= 2) {
				kp_oracle_options oo = {.samples = spp, .seed = 1234};
				double t1 = now();
				kp_oracle_sh(&scene, pp, n, &oo, pt, &err);
				tpt = (now() - t1) / n * total;
				ept = band0_err(pt, ref, n);
				if (ept <= ek)
					break;
			}
			char dirs[32];
			if (target > 0)
				snprintf(dirs, sizeof dirs, "%u/%llu@%.2f%%", bo.rays, (unsigned long long)st.gather_directions, 100 * st.gather_error);
			else
				snprintf(dirs, sizeof dirs, "%u", bo.rays);
			printf("%-18s %8llu %8u %9s %9.2f %12.3g %8.2f%% %10u %12.2f %7.1fx\n", id,
				(unsigned long long)st.surfels, total, dirs, tb, (double)st.surfel_direction_updates / tb,
				100 * ek, spp, tpt, tpt / tb);
			fflush(stdout);
			free(sh);
		}
		free(idx);
		free(pp);
		free(ks);
		free(ref);
		free(pt);
		free(pts);
		kp_bake_scene_free(&scene);
	}
	if (!sweep)
		printf("ratio = path tracer time to the same band-0 error (whole volume) / kiln bake time\n");
	kp_index_free(&ix);
	kp_world_free(&w);
	return 0;
}
