/* bench_varres.c - variable against uniform resolution at the same memory budget on the sample
 * world's volumes: each baked both ways (priority blending off; the invalid-sample fill of
 * pipeline/volume/validity.h on, as kiln bakes), sampled through the runtime sampler
 * (formats/sampler.h: trilinear, through the indirection) at up to 1200 probe points,
 * compared with the Embree path tracer's L1 SH there (16384 samples: with 400 probes the
 * two sides' errors moved by 15% between probe sets, the oracle's own noise is far below
 * that). Budgets: a 16th, an 8th, a quarter, a half and all of what the authored voxel
 * size needs uniformly. Prints band-0 and
 * band-1 relative RMS (tests/oracle/compare.h, RGB and A together) per budget. Never
 * pass/fail.
 *
 * Probes: an R3 quasi-random sequence over the box (no grid: probes on the authored voxel
 * centres would sit exactly on the full-budget uniform grid's samples and measure its bake,
 * not its interpolation), kept where the light is sampled at runtime: at least 0.3 m from
 * every triangle and not inside geometry (kp_validity_mark; a point inside the ground slab
 * is dark in the path tracer and in no engine's view).
 *
 * usage: bench_varres [SOURCE_DIR] [RAYS] [VOLUME] [CELL]   (RAYS default 256; VOLUME: that
 * one only, by name, or "all"; CELL: the variable side's indirection_cell in metres instead
 * of the authored one) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../tests/oracle/compare.h"
#include "../tests/sample_world.h"
#include "../tests/oracle/pathtracer.h"
#include "pipeline/bake/gather.h"
#include "pipeline/volume/volbake.h"

int main(int argc, char **argv)
{
	const char *src = argc > 1 ? argv[1] : ".";
	uint32_t rays = argc > 2 ? (uint32_t)atoi(argv[2]) : 256;
	const char *only = argc > 3 && strcmp(argv[3], "all") != 0 ? argv[3] : NULL;
	double cell = argc > 4 ? atof(argv[4]) : 0;
	kp_world w;
	kp_index ix;
	kf_error err = {0};
	if (kp_load_sample_world("bench_varres", src, &w, &ix) != 0)
		return 1;
	printf("%-18s %10s  %-44s %8s %8s   %-44s %8s %8s\n", "volume", "budget", "uniform", "b0", "b1",
		"variable", "b0", "b1");
	const char *names[] = {"truck_lot", "clearing", "interior", "porch"};
	for (size_t ni = 0; ni < sizeof names / sizeof names[0]; ni++) {
		if (only && strcmp(only, names[ni]) != 0)
			continue;
		uint32_t v = 0;
		while (v < w.volume_count && strcmp(w.volumes[v].name, names[ni]) != 0)
			v++;
		if (v == w.volume_count)
			continue;
		kp_volume *vol = &w.volumes[v];
		if (cell > 0)
			vol->def.indirection_cell = cell;
		kp_bake_scene scene;
		if (kp_gather_scene(&w, &ix, v, &scene, &err) != 0)
			return 1;
		uint32_t dims[3];
		kp_volume_grid(vol, dims);
		uint32_t total = dims[0] * dims[1] * dims[2];
		enum { CAND = 16384, PROBES = 1200 };
		double *all = malloc(sizeof(double) * 3 * CAND);
		kp_box_r3_points(&vol->def.transform, CAND, all);
		double *probes = malloc(sizeof(double) * 3 * PROBES);
		uint32_t n = kp_pick_probes(&scene, all, CAND, PROBES, 0.3, probes, NULL);
		float *ref = malloc(sizeof(float) * 16 * (n + 1)), *got = malloc(sizeof(float) * 16 * (n + 1));
		kp_oracle_options oo = {.samples = 16384, .seed = 5};
		if (kp_oracle_sh(&scene, probes, n, &oo, ref, &err) != 0)
			return 1;
		uint64_t authored = vol->def.memory_budget;
		uint64_t bpv = kp_volume_bytes_per_voxel(&vol->def);
		uint64_t full = (uint64_t)total * bpv;
		uint64_t budgets[5] = {full / 16, full / 8, full / 4, full / 2, full};
		for (int bi = 0; bi < 5; bi++) {
			double res[2][2];
			char desc[2][256];
			for (int var = 0; var < 2; var++) {
				vol->def.memory_budget = budgets[bi];
				vol->def.variable_resolution = var;
				kp_bake_options bo = kp_volume_bake_options(vol);
				bo.rays = rays;
				bo.resolve_rays = 0; /* 2 x the rays chosen here */
				kp_hash key = {{0}};
				kp_volume_bake vb;
				if (kp_volume_bake_run(&w, &ix, v, kp_bake_cpu, &bo, NULL, 0, &key, &vb, &err) != 0) {
					fprintf(stderr, "bake: %s\n", err.msg);
					return 1;
				}
				kp_volume_bake_describe(&vb, desc[var], sizeof desc[var]);
				if (kp_sample_runtime(&vb.vol, probes, n, got, &err) != 0) {
					fprintf(stderr, "sampler: %s\n", err.msg);
					return 1;
				}
				kp_compare_bands(got, ref, n, res[var]);
				kp_volume_bake_free(&vb);
			}
			char id[128];
			snprintf(id, sizeof id, "%s/%s", w.wads[vol->wad].name, vol->name);
			printf("%-18s %10llu  %-44s %7.2f%% %7.2f%%   %-44s %7.2f%% %7.2f%%\n", id,
				(unsigned long long)budgets[bi], desc[0], 100 * res[0][0], 100 * res[0][1], desc[1],
				100 * res[1][0], 100 * res[1][1]);
			fflush(stdout);
		}
		vol->def.memory_budget = authored;
		free(all);
		free(probes);
		free(ref);
		free(got);
		kp_bake_scene_free(&scene);
	}
	printf("budgets: a 16th, an 8th, a quarter, a half and all of what the authored voxel size "
		"needs uniformly\n");
	kp_index_free(&ix);
	kp_world_free(&w);
	return 0;
}
