/* test_varres_world.c - variable against uniform resolution at the same memory budget on a
 * sample-world volume, through everything kiln does (kp_volume_bake_run: plan, bake, the
 * invalid-sample fill, seam fixup, encoding), sampled through the runtime sampler at
 * path-tracer probes (tests/oracle), printing band-0 and band-1 relative RMS of both.
 *
 * KNOWN GAP (issue #7, "variable resolution has lower error than uniform on the sample
 * world"): it does not, on any sample-world volume at any of bench_varres's budgets
 * (bench/README). A k^3 block pays (k / (k - 1))^3 texels per interval (8x at k = 2), and
 * the sample world's detail is spread over the whole floor of 10 m tall volumes, so at the
 * same budget the uniform grid is finer almost everywhere that matters. What is asserted
 * here is each side at its measured level (with headroom), so neither gets worse unnoticed
 * (without the fill of pipeline/validity.h the variable side was 2-4x worse), and the gap is
 * printed; the comparison is printed as "variable < uniform: no".
 *
 * Probes: as bench_varres, an R3 quasi-random sequence over the box (kp_box_r3_points), at
 * least 0.3 m from every triangle and not inside geometry (kp_pick_probes). Under KILN_ASAN
 * (about ten times slower) the small
 * truck_lot volume with 120 probes instead of clearing with 400. */
#include <math.h>

#include "oracle/compare.h"
#include "oracle/pathtracer.h"
#include "pipeline/bake_cpu.h"
#include "pipeline/gather.h"
#include "pipeline/volbake.h"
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
	const double measured_u = small ? 0.163 : 0.0625, measured_v = small ? 0.281 : 0.0874;
	const uint32_t max_probes = small ? 120 : 400, cand = 8192;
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
	kp_oracle_options oo = {.samples = 65536, .seed = 5};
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
		kp_bake_options bo = {.rays = 256, .surfel_spacing = vol->bake.surfel_spacing,
			.bounces = vol->bake.bounces ? vol->bake.bounces : KP_BOUNCES_NONE, .seed = vol->bake.seed};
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
	printf("variable < uniform (band 0): %s (known gap, see the header)\n",
		res[1][0] < res[0][0] ? "yes" : "no");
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
