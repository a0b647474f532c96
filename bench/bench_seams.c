/* bench_seams.c - the furnace family as a table: closed emissive box rooms (albedo 0.5, Le 1,
 * 40 spacings across) whose faces are tessellated k x k, by random insertions, fans or long
 * slivers, unrotated, rotated 30/20 degrees, or rotated and shifted at random, at surfel
 * spacings 0.05, 0.1 and 0.2 m; for each, the CPU baker's worst sky light at 8 probes (as a
 * share of an open sky's; the peer, the analytic answer, is 0) and worst irradiance error
 * against pi Le / (1 - a), over 12 normals. Never pass/fail (tests/test_seams.c asserts).
 *
 * usage: bench_seams [RAYS]   (default 128) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "../tests/seam_scenes.h"
#include "pipeline/bake/bake.h"
#include "formats/shmath.h"

int main(int argc, char **argv)
{
	uint32_t rays = argc > 1 ? (uint32_t)atoi(argv[1]) : 128;
	const struct { const char *name; ss_tess tess; int k; } cases[] = {
		{ "1x1", SS_QUADS, 1 }, { "2x2", SS_QUADS, 2 }, { "6x6", SS_QUADS, 6 }, { "16x16", SS_QUADS, 16 },
		{ "64x64", SS_QUADS, 64 }, { "random", SS_RANDOM, 150 }, { "fan", SS_FAN, 40 }, { "slivers", SS_SLIVERS, 800 },
	};
	const double spacings[] = { 0.05, 0.1, 0.2 };
	const char *rot[] = { "none", "30/20", "random" };
	printf("%-8s %-7s %7s %9s %12s %11s %8s\n", "faces", "rotated", "spacing", "surfels", "sky (of open)",
		"irradiance", "bake s");
	for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++)
		for (int r = 0; r < 3; r++)
			for (int si = 0; si < 3; si++) {
				double sp = spacings[si], half = 20 * sp;
				kp_bake_scene s = { 0 };
				uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 1, 1, 1, false);
				ss_xf x;
				uint64_t seed = 500 + 31 * c + 7 * (uint64_t)si;
				if (r == 0)
					ss_identity(&x);
				else if (r == 1)
					ss_euler(&x, 30 * M_PI / 180, 20 * M_PI / 180);
				else
					ss_random(&x, seed, 1.0);
				double lo[3] = { -half, -half, -half }, hi[3] = { half, half, half };
				ss_room(&s, &x, lo, hi, cases[c].tess, cases[c].k, seed, m);
				double rr = half * sqrt(3.0) + sp;
				bs_region(&s, x.t[0] - rr, x.t[1] - rr, x.t[2] - rr, x.t[0] + rr, x.t[1] + rr, x.t[2] + rr);
				double local[8][3] = { { 0, 0, 0 } }, pts[24];
				uint64_t st = seed ^ 0xabcdef;
				for (int p = 1; p < 7; p++)
					for (int k = 0; k < 3; k++)
						local[p][k] = (2 * ss_unit(&st) - 1) * (half - sp);
				for (int k = 0; k < 3; k++)
					local[7][k] = half - sp;
				for (int p = 0; p < 8; p++)
					ss_point(&x, local[p], pts + p * 3);
				kp_bake_options o = { .rays = rays, .surfel_spacing = sp, .seed = seed };
				float sh[8 * 16];
				kp_bake_stats bst;
				kf_error err;
				if (kp_bake_cpu(&s, pts, 8, &o, sh, &bst, &err) != 0) {
					fprintf(stderr, "bench_seams: %s\n", err.msg);
					return 1;
				}
				double sky = 0, irr = 0;
				uint64_t nst = 77;
				for (int j = 0; j < 12; j++) {
					double n[3] = { 0, 0, 0 };
					if (j < 6)
						n[j / 2] = j & 1 ? -1 : 1;
					else {
						double z = 2 * ss_unit(&nst) - 1, ph = 2 * M_PI * ss_unit(&nst), rz = sqrt(1 - z * z);
						n[0] = rz * cos(ph);
						n[1] = rz * sin(ph);
						n[2] = z;
					}
					for (int p = 0; p < 8; p++) {
						sky = fmax(sky, fabs(kf_sh_irradiance_of(sh + p * 16, 3, n)) / M_PI);
						double e = kf_sh_irradiance_of(sh + p * 16, 0, n) / (2 * M_PI) - 1;
						if (fabs(e) > fabs(irr))
							irr = e;
					}
				}
				printf("%-8s %-7s %5.2f m %9llu %11.4f%% %+10.3f%% %8.2f\n", cases[c].name, rot[r], sp,
					(unsigned long long)bst.surfels, 100 * sky, 100 * irr, bst.seconds);
				fflush(stdout);
				kp_bake_scene_free(&s);
			}
	return 0;
}
