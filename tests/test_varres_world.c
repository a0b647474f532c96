/* test_varres_world.c - variable against uniform resolution at the same memory budget on a
 * sample-world volume, through everything kiln does (kp_volume_bake_run: plan, bake, the
 * invalid-sample fill, seam fixup, encoding), sampled through the runtime sampler at
 * path-tracer probes (tests/oracle), printing band-0 and band-1 relative RMS of both.
 *
 * Issue #7's "at the same memory budget, variable resolution has lower error than uniform
 * against the ground truth on the sample world": clearing at a quarter of what its authored
 * voxel size needs uniformly, variable band 0 below uniform's (measured 5.6% against 6.8%,
 * bench/README "Variable vs uniform"), and each side at its measured level (with headroom)
 * so neither gets worse unnoticed. Variable does not win at every budget (bench/README gives
 * the sweep: lower at a sixteenth too, a tie at an eighth; at a half and the whole budget the
 * corner lattice at the authored spacing needs one sample more per axis than the budget
 * holds, and small volumes of 2 x 1 x 1 cells of 4 m lose at every budget).
 *
 * Probes: as bench_varres, an R3 quasi-random sequence over the box (kp_box_r3_points), at
 * least 0.3 m from every triangle and not inside geometry (kp_pick_probes): 1200 of them,
 * so that the comparison does not hang on a few probes (with 400 the two sides' errors moved
 * by 15% between probe sets). Under KILN_ASAN (about ten times slower) the small truck_lot
 * volume with 120 probes, each side at its measured level only (on a 2 x 1 x 1 grid of 4 m
 * cells variable resolution has nothing to gain). */
#include <math.h>

#include "oracle/compare.h"
#include "oracle/pathtracer.h"
#include "pipeline/bake/cpu/bake_cpu.h"
#include "pipeline/bake/gather.h"
#include "pipeline/volume/volbake.h"
#include "sample_world.h"
#include "test.h"

int main(void)
{
	kp_world w;
	kp_index ix;
	kf_error err = {0};
	REQUIRE(kp_load_sample_world("test_varres_world", getenv("KILN_SOURCE_DIR"), &w, &ix) == 0);
	int rc;
	bool small = getenv("KILN_ASAN") != NULL;
	const char *name = small ? "truck_lot" : "clearing";
	/* measured (see the header): band 0 rel RMS of uniform / variable, bounds 1.25x */
	const double measured_u = small ? 0.170 : 0.0675, measured_v = small ? 0.252 : 0.0562;
	const uint32_t max_probes = small ? 120 : 1200, cand = 16384;
	uint32_t v = 0;
	while (v < w.volume_count && strcmp(w.volumes[v].name, name) != 0)
		v++;
	REQUIRE(v < w.volume_count);
	kp_volume *vol = &w.volumes[v];
	kp_bake_scene scene;
	REQUIRE(kp_gather_scene(&w, &ix, v, &scene, &err) == 0);
	double *all = malloc(sizeof(double) * 3 * cand);
	kp_box_r3_points(&vol->def.transform, cand, all);
	double *probes = malloc(sizeof(double) * 3 * max_probes);
	uint32_t n = kp_pick_probes(&scene, all, cand, max_probes, 0.3, probes, NULL);
	REQUIRE(n == max_probes);
	float *ref = malloc(sizeof(float) * 16 * n), *got = malloc(sizeof(float) * 16 * n);
	kp_oracle_options oo = {.samples = small ? 65536 : 16384, .seed = 5};
	REQUIRE(kp_oracle_sh(&scene, probes, n, &oo, ref, &err) == 0);
	/* the budget: a quarter of what the authored voxel size needs uniformly (uniform then
	 * coarsens; variable keeps the authored spacing as its finest) */
	uint32_t dims[3];
	kp_volume_grid(vol, dims);
	uint64_t budget = (uint64_t)dims[0] * dims[1] * dims[2] * kp_volume_bytes_per_voxel(&vol->def) / 4;
	double res[2][2];
	for (int var = 0; var < 2; var++) {
		vol->def.memory_budget = budget;
		vol->def.variable_resolution = var;
		kp_bake_options bo = kp_volume_bake_options(vol);
		bo.rays = 256;
		bo.resolve_rays = 0; /* 2 x the rays chosen here */
		kp_hash key = {{0}};
		kp_volume_bake vb;
		rc = kp_volume_bake_run(&w, &ix, v, kp_bake_cpu, &bo, NULL, 0, &key, &vb, &err);
		CHECKF(rc == 0, "bake: %s", err.msg);
		REQUIRE(rc == 0);
		CHECK(vb.vol.layout == (uint32_t)var);
		CHECK(vb.filled > 0 && vb.filled <= vb.invalid);
		char desc[256];
		kp_volume_bake_describe(&vb, desc, sizeof desc); /* before the sampler takes vb.vol */
		REQUIRE(kp_sample_runtime(&vb.vol, probes, n, got, &err) == 0);
		kp_compare_bands(got, ref, n, res[var]);
		printf("%s at %llu bytes, %s: %s, %llu samples (%llu invalid, %llu filled): band 0 %.2f%%, "
			"band 1 %.2f%%\n", name, (unsigned long long)budget, var ? "variable" : "uniform", desc,
			(unsigned long long)vb.points, (unsigned long long)vb.invalid,
			(unsigned long long)vb.filled, 100 * res[var][0], 100 * res[var][1]);
		kp_volume_bake_free(&vb);
	}
	printf("variable < uniform (band 0): %s, variable / uniform %.3f\n",
		res[1][0] < res[0][0] ? "yes" : "no", res[1][0] / res[0][0]);
	if (!small)
		CHECKF(res[1][0] < res[0][0], "variable band 0 %.2f%% is not below uniform's %.2f%%",
			100 * res[1][0], 100 * res[0][0]);
	CHECKF(res[0][0] <= 1.25 * measured_u, "uniform band 0 %.2f%%, measured %.2f%%", 100 * res[0][0],
		100 * measured_u);
	CHECKF(res[1][0] <= 1.25 * measured_v, "variable band 0 %.2f%%, measured %.2f%%", 100 * res[1][0],
		100 * measured_v);
	free(all); free(probes); free(ref); free(got);
	kp_bake_scene_free(&scene);
	kp_index_free(&ix);
	kp_world_free(&w);
	return test_finish();
}
