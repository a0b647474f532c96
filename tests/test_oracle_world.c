/* test_oracle_world.c - the CPU baker against the oracle path tracer on the sample world's GI
 * volumes (manifests/: the house and the ground tessellated), with each volume's own settings
 * (their directions and final gather directions) and the metric of tests/oracle/compare.h:
 * band 0 within 3% and band 1 within 10% relative RMS, for RGB and A.
 *
 * Probe points: a deterministic subset of each volume's voxel centres at least 0.3 m from
 * every triangle of its bake scene and not inside geometry (kp_pick_probes; the clearing's
 * lowest layer lies in the ground slab), so the oracle compares light in open air, where the
 * runtime samples. */
#include <math.h>

#include "oracle/compare.h"
#include "oracle/pathtracer.h"
#include "pipeline/bake/gather.h"
#include "pipeline/world/index.h"
#include "pipeline/volume/volbake.h"
#include "pipeline/world/world.h"
#include "sample_world.h"
#include "test.h"

int main(void)
{
	kp_world w;
	kp_index ix;
	kf_error err = {0};
	REQUIRE(kp_load_sample_world("test_oracle_world", getenv("KILN_SOURCE_DIR"), &w, &ix) == 0);
	REQUIRE(w.volume_count == 4);
	int rc;
	/* under ASan (about ten times slower), the porch alone with 60 probes: the same code paths
	 * and the same bounds, a fifth of the work */
	bool small = getenv("KILN_ASAN") != NULL;
	const uint32_t max_probes = small ? 60 : 120;
	for (uint32_t v = 0; v < w.volume_count; v++) {
		const kp_volume *vol = &w.volumes[v];
		if (small && strcmp(w.volumes[v].name, "porch") != 0)
			continue;
		kp_bake_scene scene;
		REQUIRE(kp_gather_scene(&w, &ix, v, &scene, &err) == 0);
		uint32_t dims[3];
		kp_volume_grid(vol, dims);
		double *all = kp_volume_points(vol, dims);
		uint32_t total = dims[0] * dims[1] * dims[2];
		double *pts = malloc(sizeof(double) * 3 * max_probes);
		uint32_t n = kp_pick_probes(&scene, all, total, max_probes, 0.3, pts, NULL);
		REQUIRE(n > 0);
		free(all);
		float *kiln = calloc((size_t)n * 16, sizeof(float)), *ora = calloc((size_t)n * 16, sizeof(float));
		float *se = calloc((size_t)n * 16, sizeof(float));
		kp_bake_options bo = kp_volume_bake_options(vol);
		kp_bake_stats st = {0};
		rc = kp_bake_cpu(&scene, pts, n, &bo, kiln, &st, &err);
		CHECKF(rc == 0, "bake: %s", err.msg);
		/* the oracle's own noise stays under a fifth of the bound (checked below), with what
		 * each volume needs for that: the interior, lit mostly by a small lamp's bounce,
		 * 262144 directions (0.47% band 0 RGB; 0.68% with 131072); the porch 65536 (0.38%,
		 * band 1 1.07%); truck_lot and the open clearing 32768 (at most 0.26% and 0.44%) */
		bool interior = strcmp(vol->name, "interior") == 0, porch = strcmp(vol->name, "porch") == 0;
		kp_oracle_options oo = {.samples = interior ? 262144 : porch ? 65536 : 32768, .seed = 99,
			.std_error = se};
		int ro = kp_oracle_sh(&scene, pts, n, &oo, ora, &err);
		CHECKF(ro == 0, "oracle: %s", err.msg);
		if (rc == 0 && ro == 0) {
			kp_compare cmp;
			kp_compare_sh(kiln, ora, se, n, &cmp);
			printf("%s/%s: %u probes, %u triangles, %llu surfels, %u directions (final gather %u), "
				"bake %.2f s\n", w.wads[vol->wad].name, vol->name, n, scene.tri_count,
				(unsigned long long)st.surfels, bo.rays, bo.resolve_rays ? bo.resolve_rays : 2 * bo.rays,
				st.seconds);
			/* band 0 within 3%, band 1 within 10% (the interior at its manifest's 1536
			 * final gather directions: its small lamp's bounce light needs more than the
			 * default 2 x 512, which give 3.35%) */
			const double bound[KP_CMP_COUNT] = {0.03, 0.10, 0.03, 0.10};
			for (int k = 0; k < KP_CMP_COUNT; k++) {
				printf("  %-10s rel RMS %6.2f%% (bound %4.1f%%, oracle noise %.2f%%)\n", kp_compare_label[k],
					100 * cmp.rel[k], 100 * bound[k], 100 * cmp.noise[k]);
				CHECKF(cmp.noise[k] <= bound[k] / 5, "%s: oracle noise %.2f%%", vol->name, 100 * cmp.noise[k]);
				CHECKF(cmp.rel[k] <= bound[k], "%s/%s %s: %.2f%% > %.0f%%", w.wads[vol->wad].name, vol->name,
					kp_compare_label[k], 100 * cmp.rel[k], 100 * bound[k]);
			}
		}
		free(kiln);
		free(ora);
		free(se);
		free(pts);
		kp_bake_scene_free(&scene);
	}
	kp_index_free(&ix);
	kp_world_free(&w);
	return test_finish();
}
