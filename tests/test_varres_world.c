/* test_varres_world.c - variable against uniform resolution at the same memory budget on a
 * sample-world volume, through everything kiln does (kp_volume_bake_run: plan, bake, the
 * invalid-sample fill, seam fixup, encoding), sampled through the runtime sampler at
 * path-tracer probes (tests/oracle), printing band-0 and band-1 relative RMS of both.
 *
 * Issue #7's "at the same memory budget, variable resolution has lower error than uniform
 * against the ground truth on the sample world", and #20's margin of 10%: clearing at an
 * eighth and a quarter of what its authored voxel size needs uniformly, variable band 0 at
 * most 0.85 of uniform's (measured 7.92% against 10.41% and 5.43% against 6.89%; 0.89 at
 * the eighth before the cells' grid was inset: bench/README, "The cells' grid inset"), and
 * each side at its measured level (with headroom) so neither gets worse unnoticed. Variable does not win at every budget (bench/README gives the sweep:
 * at a half and the whole budget uniform is lower, and on truck_lot and the interior at
 * every budget).
 *
 * Probes: as bench_varres, an R3 quasi-random sequence over the box (kp_box_r3_points), at
 * least 0.3 m from every triangle and not inside geometry (kp_pick_probes): 1200 of them,
 * so that the comparison does not hang on a few probes (with 400 the two sides' errors moved
 * by 15% between probe sets). Under KILN_ASAN (about ten times slower) the small truck_lot
 * volume with 120 probes, each side at its measured level only (on its 3 x 2 x 2 cells
 * variable resolution loses: 17.0% against 14.1%). */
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
	/* measured (see the header): band 0 rel RMS of uniform / variable per budget, bounds
	 * 1.25x; under the sanitizers one budget */
	const double measured[2][2] = {{small ? 0.141 : 0.0689, small ? 0.170 : 0.0543},
		{0.1041, 0.0792}};
	const uint32_t budgets = small ? 1 : 2;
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
	/* the budgets: a quarter, then an eighth, of what the authored voxel size needs uniformly
	 * (uniform then coarsens; variable keeps the authored spacing as its finest) */
	uint32_t dims[3];
	kp_volume_grid(vol, dims);
	for (uint32_t bi = 0; bi < budgets; bi++) {
		uint64_t budget = (uint64_t)dims[0] * dims[1] * dims[2] * kp_volume_bytes_per_voxel(&vol->def) /
			(bi ? 8 : 4);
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
		printf("variable / uniform (band 0) at %llu bytes: %.3f\n", (unsigned long long)budget,
			res[1][0] / res[0][0]);
		if (!small)
			CHECKF(res[1][0] <= 0.85 * res[0][0], "variable band 0 %.2f%% is not 15%% below uniform's "
				"%.2f%% at %llu bytes", 100 * res[1][0], 100 * res[0][0], (unsigned long long)budget);
		for (int var = 0; var < 2; var++)
			CHECKF(res[var][0] <= 1.25 * measured[bi][var], "%s band 0 %.2f%% at %llu bytes, measured "
				"%.2f%%", var ? "variable" : "uniform", 100 * res[var][0], (unsigned long long)budget,
				100 * measured[bi][var]);
	}
	free(all); free(probes); free(ref); free(got);
	kp_bake_scene_free(&scene);
	kp_index_free(&ix);
	kp_world_free(&w);
	return test_finish();
}
