/* test_seams.c - light does not pass between the triangles of one surface (pipeline/bake/surfel.h):
 * the CPU baker on tessellated meshes against analytic answers and the path tracer.
 *
 *  - The furnace family: closed emissive box rooms (albedo 0.5, Le 1) whose faces are split
 *    k x k (k = 1, 2, 3, 6, 7, 16, 64), triangulated by random insertions, fans and long
 *    slivers (1/20 of the surfel spacing wide), each moved by a seeded random rotation and
 *    shift, at surfel spacings 0.05, 0.1 and 0.2 m (rooms 40 spacings across): at every probe
 *    the sky light A is at most 0.1% of an open sky's and the irradiance within 0.5% of
 *    pi Le / (1 - a) for every normal.
 *  - Thin walls: two rooms sharing a 5 cm wall (a closed slab, or one-sided quads facing each
 *    room), a point light in one: the other's irradiance at most 0.5% of the lit room's.
 *  - A UV sphere (32 x 16) and a cylinder (24 sides) in a furnace room: no sky through them;
 *    and in a room lit by a point light, the probes in their shadow against the path tracer
 *    (band 0 within 3%).
 *  - The leak warning (pipeline/volume/volbake.h kp_volume_bake_leaks): a volume in a closed room baked
 *    by a baker that misses one wall is flagged, with the sky it saw; the same room baked
 *    right, and a volume in the open, are not.
 *  - The list links themselves against brute force: for rays from random points of those
 *    scenes, what kp_lists_link_points finds (a front, a back, the sky, and at what distance)
 *    against the nearest triangle of all, ray by ray (Moller-Trumbore in double).
 * Under AddressSanitizer (KILN_ASAN) the family runs at one spacing. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bake_scenes.h"
#include "oracle/compare.h"
#include "oracle/pathtracer.h"
#include "pipeline/bake/bake.h"
#include "pipeline/world/index.h"
#include "pipeline/volume/volbake.h"
#include "pipeline/world/world.h"
#include "pipeline/bake/cpu/bake_cpu.h"
#include "pipeline/bake/lists.h"
#include "formats/shmath.h"
#include "pipeline/bake/surfel.h"
#include "seam_scenes.h"
#include "test.h"
#include "world_fixture.h"

static float *bake(const kp_bake_scene *s, const double *pts, uint32_t n, const kp_bake_options *o,
	kp_bake_stats *st)
{
	float *sh = calloc((size_t)n * 16 + 1, sizeof(float));
	kf_error err = { 0 };
	kp_bake_stats local;
	int rc = kp_bake_cpu(s, pts, n, o, sh, st ? st : &local, &err);
	CHECKF(rc == 0, "bake failed: %s", err.msg);
	REQUIRE(rc == 0);
	return sh;
}

/* Irradiance normals every probe is read with: the six axes and six seeded others. */
static void normals(double n[12][3])
{
	static const double ax[6][3] = { { 1, 0, 0 }, { -1, 0, 0 }, { 0, 1, 0 }, { 0, -1, 0 }, { 0, 0, 1 }, { 0, 0, -1 } };
	memcpy(n, ax, sizeof ax);
	uint64_t st = 77;
	for (int i = 6; i < 12; i++) {
		double z = 2 * ss_unit(&st) - 1, ph = 2 * M_PI * ss_unit(&st), r = sqrt(1 - z * z);
		n[i][0] = r * cos(ph);
		n[i][1] = r * sin(ph);
		n[i][2] = z;
	}
}

typedef struct furnace_case {
	const char *name;
	ss_tess tess;
	int k; /* 0 for slivers: strips of spacing / 20 */
} furnace_case;

static const furnace_case CASES[] = {
	{ "1x1", SS_QUADS, 1 }, { "2x2", SS_QUADS, 2 }, { "3x3", SS_QUADS, 3 }, { "6x6", SS_QUADS, 6 },
	{ "7x7", SS_QUADS, 7 }, { "16x16", SS_QUADS, 16 }, { "64x64", SS_QUADS, 64 },
	{ "random", SS_RANDOM, 150 }, { "fan", SS_FAN, 40 }, { "slivers", SS_SLIVERS, 0 },
};

/* One furnace room: the worst sky share and irradiance error over its probes. */
static void furnace_room(const furnace_case *fc, double spacing, uint64_t seed, double *sky, double *irr,
	uint64_t *surfels)
{
	kp_bake_scene s = { 0 };
	const double a = 0.5;
	uint32_t m = bs_material(&s, (float)a, (float)a, (float)a, 1, 1, 1, false);
	double half = 20 * spacing;
	double lo[3] = { -half, -half, -half }, hi[3] = { half, half, half };
	ss_xf x;
	ss_random(&x, seed, 1.0);
	int k = fc->k ? fc->k : 40 * 20; /* slivers: 1/20 of a spacing wide */
	ss_room(&s, &x, lo, hi, fc->tess, k, seed * 31, m);
	double r = half * sqrt(3.0) + spacing;
	bs_region(&s, x.t[0] - r, x.t[1] - r, x.t[2] - r, x.t[0] + r, x.t[1] + r, x.t[2] + r);
	/* probes: the centre, random points at least a spacing from the walls, and one at
	 * a spacing from a corner */
	enum { NP = 8 };
	double local[NP][3] = { { 0, 0, 0 } }, pts[NP * 3];
	uint64_t st = seed ^ 0xabcdef;
	for (int p = 1; p < NP - 1; p++)
		for (int c = 0; c < 3; c++)
			local[p][c] = (2 * ss_unit(&st) - 1) * (half - spacing);
	for (int c = 0; c < 3; c++)
		local[NP - 1][c] = half - spacing;
	for (int p = 0; p < NP; p++)
		ss_point(&x, local[p], pts + p * 3);
	kp_bake_options o = { .rays = 128, .surfel_spacing = spacing, .seed = seed, .threads = 2 };
	kp_bake_stats st2;
	float *sh = bake(&s, pts, NP, &o, &st2);
	double n[12][3];
	normals(n);
	*sky = *irr = 0;
	for (int p = 0; p < NP; p++)
		for (int j = 0; j < 12; j++) {
			*sky = fmax(*sky, fabs(kf_sh_irradiance_of(sh + p * 16, 3, n[j])) / M_PI);
			for (int ch = 0; ch < 3; ch++)
				*irr = fmax(*irr, fabs(kf_sh_irradiance_of(sh + p * 16, ch, n[j]) / (M_PI / (1 - a)) - 1));
		}
	*surfels = st2.surfels;
	free(sh);
	kp_bake_scene_free(&s);
}

static void furnace_family(void)
{
	const double spacings[] = { 0.05, 0.1, 0.2 };
	bool small = getenv("KILN_ASAN") != NULL;
	double worst_sky = 0, worst_irr = 0;
	for (int si = small ? 2 : 0; si < 3; si++)
		for (size_t c = 0; c < sizeof CASES / sizeof CASES[0]; c++) {
			double sky, irr;
			uint64_t surfels;
			uint64_t seed = 1000 + 17 * (uint64_t)si + c;
			furnace_room(&CASES[c], spacings[si], seed, &sky, &irr, &surfels);
			printf("furnace %-8s spacing %.2f m, rotated (seed %llu): %7llu surfels, sky %.4f%% of open, "
				"irradiance error %.3f%%\n", CASES[c].name, spacings[si], (unsigned long long)seed,
				(unsigned long long)surfels, 100 * sky, 100 * irr);
			CHECKF(sky <= 0.001, "%s at %.2f m: the closed room sees %.4f%% sky", CASES[c].name, spacings[si], 100 * sky);
			CHECKF(irr <= 0.005, "%s at %.2f m: irradiance %.3f%% off", CASES[c].name, spacings[si], 100 * irr);
			worst_sky = fmax(worst_sky, sky);
			worst_irr = fmax(worst_irr, irr);
		}
	printf("furnace family: worst sky %.4f%%, worst irradiance error %.3f%%\n", 100 * worst_sky, 100 * worst_irr);
}

/* ---- thin walls ---- */

static void thin_wall(bool slab)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	const double w = 0.05;
	double alo[3] = { 0, 0, 0 }, ahi[3] = { 4, 3, 4 }, blo[3] = { 4 + w, 0, 0 }, bhi[3] = { 8 + w, 3, 4 };
	ss_xf id;
	ss_identity(&id);
	double X[3] = { 4, 0, 0 }, Y[3] = { 0, 3, 0 }, Z[3] = { 0, 0, 4 };
	for (int r = 0; r < 2; r++) {
		const double *lo = r ? blo : alo, *hi = r ? bhi : ahi;
		double cx[3] = { hi[0], lo[1], lo[2] }, cy[3] = { lo[0], hi[1], lo[2] }, cz[3] = { lo[0], lo[1], hi[2] };
		/* the five faces away from the shared wall; the shared one only without the slab.
		 * Tessellated 8 x 8, so the seams run along the wall too */
		if (!slab || r == 0) /* x = lo: room A's outer wall, room B's shared one */
			ss_face(&s, &id, lo, Y, Z, SS_QUADS, 8, 0, m, 0);
		if (!slab || r == 1) /* x = hi: room A's shared wall, room B's outer one */
			ss_face(&s, &id, cx, Z, Y, SS_QUADS, 8, 0, m, 0);
		ss_face(&s, &id, lo, Z, X, SS_QUADS, 8, 0, m, 0);
		ss_face(&s, &id, cy, X, Z, SS_QUADS, 8, 0, m, 0);
		ss_face(&s, &id, lo, X, Y, SS_QUADS, 8, 0, m, 0);
		ss_face(&s, &id, cz, Y, X, SS_QUADS, 8, 0, m, 0);
	}
	if (slab) {
		double slo[3] = { 4, 0, 0 }, shi[3] = { 4 + w, 3, 4 };
		ss_solid_box(&s, slo, shi, m);
	}
	kp_bake_light *l = bs_light(&s, KF_LIGHT_POINT);
	l->position[0] = 2;
	l->position[1] = 2;
	l->position[2] = 2;
	l->intensity = 10;
	bs_region(&s, -0.1, -0.1, -0.1, 8.2, 3.1, 4.1);
	/* probes in each room, mirrored, some 10 cm from the shared wall and the floor */
	enum { NP = 6 };
	const double pa[NP][3] = { { 2, 1.5, 2 }, { 3.9, 1.5, 2 }, { 3.9, 0.1, 0.1 }, { 1, 0.5, 3 }, { 3.5, 2.8, 3.9 }, { 3.95, 1, 1 } };
	double pts[2 * NP * 3];
	for (int p = 0; p < NP; p++) {
		memcpy(pts + p * 3, pa[p], sizeof pa[p]);
		pts[(NP + p) * 3] = 8 + w - pa[p][0];
		pts[(NP + p) * 3 + 1] = pa[p][1];
		pts[(NP + p) * 3 + 2] = pa[p][2];
	}
	kp_bake_options o = { .rays = 256, .surfel_spacing = 0.1, .threads = 2 };
	float *sh = bake(&s, pts, 2 * NP, &o, NULL);
	double n[12][3], lit = 0, dark = 0, sky = 0;
	normals(n);
	for (int p = 0; p < 2 * NP; p++)
		for (int j = 0; j < 12; j++) {
			double e = kf_sh_irradiance_of(sh + p * 16, 0, n[j]);
			if (p < NP)
				lit += e / (NP * 12);
			else
				dark = fmax(dark, fabs(e));
			sky = fmax(sky, fabs(kf_sh_irradiance_of(sh + p * 16, 3, n[j])) / M_PI);
		}
	printf("thin wall (%s): lit room mean irradiance %.5g, dark room worst %.3g (%.4f%% of lit), sky %.4f%%\n",
		slab ? "closed 5 cm slab" : "one-sided quads 5 cm apart", lit, dark, 100 * dark / lit, 100 * sky);
	CHECK(lit > 0.1);
	CHECKF(dark <= 0.005 * lit, "thin wall: the dark room gets %.4f%% of the lit room's light", 100 * dark / lit);
	CHECKF(sky <= 0.001, "thin wall: the closed rooms see %.4f%% sky", 100 * sky);
	free(sh);
	kp_bake_scene_free(&s);
}

/* ---- a sphere and a cylinder ---- */

/* The sphere, and the cylinder standing on the floor (base at y0) or floating. */
static void add_solids(kp_bake_scene *s, uint32_t m, double y0)
{
	double c[3] = { -0.8, 0.1, -0.3 }, b[3] = { 0.9, y0, 0.6 };
	ss_sphere(s, c, 0.6, 32, 16, m);
	ss_cylinder(s, b, 0.45, 1.6, 24, m);
}

/* The 4 m room (faces split k x k) with the solids, all of one grey material emitting le. */
static void solids_room(kp_bake_scene *s, float albedo, float le, int k, double y0)
{
	uint32_t m = bs_material(s, albedo, albedo, albedo, le, le, le, false);
	double lo[3] = { -2, -2, -2 }, hi[3] = { 2, 2, 2 };
	ss_xf x;
	ss_identity(&x);
	ss_room(s, &x, lo, hi, SS_QUADS, k, 0, m);
	add_solids(s, m, y0);
}

static void solids_furnace(void)
{
	kp_bake_scene s = { 0 };
	solids_room(&s, 0.5f, 1, 6, -1.7);
	bs_region(&s, -3.6, -3.6, -3.6, 3.6, 3.6, 3.6);
	/* probes around and between the solids, in the air */
	const double pts[] = { -0.8, 0.1, 0.5, -0.8, 0.85, -0.3, 0.0, 0.1, -0.3, 0.9, 0.05, 0.6, 1.5, -1.2, 0.6,
		-0.8, -1.5, -0.3, 0.3, -1.0, 0.0, -1.6, 0.1, -0.3 };
	uint32_t np = sizeof pts / sizeof pts[0] / 3;
	kp_bake_options o = { .rays = 256, .surfel_spacing = 0.1, .threads = 2 };
	float *sh = bake(&s, pts, np, &o, NULL);
	double n[12][3], sky = 0, irr = 0;
	normals(n);
	for (uint32_t p = 0; p < np; p++)
		for (int j = 0; j < 12; j++) {
			sky = fmax(sky, fabs(kf_sh_irradiance_of(sh + p * 16, 3, n[j])) / M_PI);
			irr = fmax(irr, fabs(kf_sh_irradiance_of(sh + p * 16, 0, n[j]) / (2 * M_PI) - 1));
		}
	printf("sphere and cylinder furnace: %u probes, sky %.4f%%, irradiance error %.3f%%\n", np, 100 * sky, 100 * irr);
	CHECKF(sky <= 0.001, "solids furnace: %.4f%% sky", 100 * sky);
	CHECKF(irr <= 0.005, "solids furnace: irradiance %.3f%% off", 100 * irr);
	free(sh);
	kp_bake_scene_free(&s);
}

static void solids_shadow(void)
{
	kp_bake_scene s = { 0 };
	solids_room(&s, 0.6f, 0, 4, -2);
	kp_bake_light *l = bs_light(&s, KF_LIGHT_POINT);
	l->position[0] = -0.2;
	l->position[1] = 1.8;
	l->position[2] = 0.1;
	l->intensity = 8;
	bs_region(&s, -2.1, -2.1, -2.1, 2.1, 2.1, 2.1);
	/* probes under and behind the solids (in their shadow from the light), and a few in the
	 * open for scale */
	const double pts[] = { -0.8, -0.9, -0.3, -0.9, -1.6, -0.2, -1.1, -1.2, -0.5, -0.5, -1.4, -0.1, 1.2, -1.7, 1.0,
		1.4, -1.0, 1.1, 0.9, -1.7, 1.3, 1.6, -0.4, 0.9, 0.0, 0.0, 1.5, -1.5, 1.0, 1.5 };
	uint32_t np = sizeof pts / sizeof pts[0] / 3;
	kp_bake_options o = { .rays = 512, .surfel_spacing = 0.1, .threads = 2 };
	float *sh = bake(&s, pts, np, &o, NULL);
	float *ora = calloc((size_t)np * 16, sizeof(float)), *se = calloc((size_t)np * 16, sizeof(float));
	kf_error err = { 0 };
	kp_oracle_options oo = { .samples = 262144, .seed = 5, .std_error = se };
	REQUIRE(kp_oracle_sh(&s, pts, np, &oo, ora, &err) == 0);
	kp_compare cmp;
	kp_compare_sh(sh, ora, se, np, &cmp);
	for (uint32_t p = 0; p < np; p++)
		printf("  probe (%5.2f %5.2f %5.2f): kiln L0 %.5f oracle %.5f (%+.2f%%)\n", pts[p * 3], pts[p * 3 + 1],
			pts[p * 3 + 2], sh[p * 16], ora[p * 16], 100 * (sh[p * 16] / ora[p * 16] - 1));
	printf("sphere and cylinder shadow: band 0 RGB rel RMS %.2f%% (oracle noise %.2f%%)\n",
		100 * cmp.rel[KP_CMP_RGB0], 100 * cmp.noise[KP_CMP_RGB0]);
	CHECKF(cmp.noise[KP_CMP_RGB0] <= 0.006, "oracle noise %.2f%%", 100 * cmp.noise[KP_CMP_RGB0]);
	CHECKF(cmp.rel[KP_CMP_RGB0] <= 0.03, "sphere and cylinder shadow: band 0 %.2f%% off the path tracer",
		100 * cmp.rel[KP_CMP_RGB0]);
	free(sh);
	free(ora);
	free(se);
	kp_bake_scene_free(&s);
}

/* ---- the links against brute force ---- */

/* The nearest triangle along o + t d, t > tmin: its distance (INFINITY if none) and whether
 * its front faces the ray (the side its vertex normals point to). */
static double brute_hit(const kp_bake_scene *s, const double o[3], const double d[3], double tmin, bool *front)
{
	double best = INFINITY;
	for (uint32_t i = 0; i < s->tri_count; i++) {
		const kp_bake_tri *t = &s->tris[i];
		double e1[3], e2[3], sv[3], p[3], q[3];
		for (int k = 0; k < 3; k++) {
			e1[k] = (double)t->p[1][k] - t->p[0][k];
			e2[k] = (double)t->p[2][k] - t->p[0][k];
			sv[k] = o[k] - t->p[0][k];
		}
		p[0] = d[1] * e2[2] - d[2] * e2[1];
		p[1] = d[2] * e2[0] - d[0] * e2[2];
		p[2] = d[0] * e2[1] - d[1] * e2[0];
		double a = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
		if (fabs(a) < 1e-18)
			continue;
		double f = 1 / a, u = f * (sv[0] * p[0] + sv[1] * p[1] + sv[2] * p[2]);
		if (u < 0 || u > 1)
			continue;
		q[0] = sv[1] * e1[2] - sv[2] * e1[1];
		q[1] = sv[2] * e1[0] - sv[0] * e1[2];
		q[2] = sv[0] * e1[1] - sv[1] * e1[0];
		double v = f * (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]);
		if (v < 0 || u + v > 1)
			continue;
		double tt = f * (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]);
		if (!(tt > tmin) || tt >= best)
			continue;
		double n[3] = { e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0] };
		double side = n[0] * (t->n[0][0] + t->n[1][0] + t->n[2][0]) + n[1] * (t->n[0][1] + t->n[1][1] + t->n[2][1]) +
			n[2] * (t->n[0][2] + t->n[1][2] + t->n[2][2]);
		best = tt;
		*front = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) * (side < 0 ? -1 : 1) < 0;
	}
	return best;
}

/* Links of np points (3 doubles each) along 48 directions against brute force; returns the
 * rays that disagree (a miss, a hit where there is none, the wrong side, or a hit more than a
 * hair from the nearest triangle). */
static uint32_t links_vs_brute(const char *name, const kp_bake_scene *s, double spacing, const double *pts,
	uint32_t np)
{
	kp_surfels sf;
	kf_error err;
	REQUIRE(kp_surfelize(s, spacing, 2, NULL, &sf, &err) == 0);
	kf_aabb b = s->region;
	for (uint32_t p = 0; p < np; p++)
		kf_aabb_add(&b, kf_v3(pts[p * 3], pts[p * 3 + 1], pts[p * 3 + 2]));
	kp_lists l;
	REQUIRE(kp_lists_alloc(&l, kp_list_grid_max_texels(&b, spacing), sf.count, &err) == 0);
	enum { ND = 48 };
	double dirs[ND * 3];
	kp_directions(ND, 9, dirs);
	int32_t *out = malloc(sizeof *out * 2 * np);
	double near = spacing * KP_BAKE_NEAR_EPS;
	uint32_t bad = 0, rays = 0, hits = 0;
	for (uint32_t d = 0; d < ND; d++) {
		kp_list_grid g;
		kp_list_grid_init(&g, dirs + d * 3, &b, spacing, 9, d);
		REQUIRE(kp_lists_build(&l, &g, &sf) == 0);
		kp_lists_link_points(&l, &g, &sf, pts, np, near, out);
		for (uint32_t p = 0; p < np; p++)
			for (int side = 0; side < 2; side++) {
				const double *o = pts + p * 3;
				double w[3];
				for (int k = 0; k < 3; k++)
					w[k] = (side ? -1 : 1) * dirs[d * 3 + k];
				bool front = false;
				double t = brute_hit(s, o, w, near, &front);
				int32_t got = out[2 * p + side];
				bool ok;
				if (!isfinite(t))
					ok = got == KP_LINK_SKY;
				else if (!front)
					ok = got == KP_LINK_BLACK;
				else if (got < 0)
					ok = false;
				else {
					/* the hit surfel's plane lies at the brute-force distance */
					const float *c = sf.cell + (size_t)got * 3, *n = sf.normal + (size_t)got * 3;
					double num = (c[0] - o[0]) * n[0] + (c[1] - o[1]) * n[1] + (c[2] - o[2]) * n[2];
					double den = n[0] * w[0] + n[1] * w[1] + n[2] * w[2];
					ok = fabs(num / den - t) <= 1e-4 * (1 + t);
				}
				rays++;
				hits += isfinite(t);
				if (!ok && bad++ < 3)
					printf("  %s: direction %u point %u side %d: nearest triangle at %.5f (%s), link %d\n", name, d, p,
						side, t, front ? "front" : "back", got);
			}
	}
	printf("links vs brute force, %s: %u surfels, %u rays (%u hit geometry), %u disagree\n", name, sf.count, rays,
		hits, bad);
	free(out);
	kp_lists_free(&l);
	kp_surfels_free(&sf);
	return bad;
}

static void links_brute(void)
{
	uint64_t st = 4242;
	enum { NP = 120 };
	double pts[NP * 3];
	/* the solids in their room (points around them, some 2 cm off their surfaces) */
	kp_bake_scene s = { 0 };
	solids_room(&s, 0.5f, 0, 5, -2);
	bs_region(&s, -2.1, -2.1, -2.1, 2.1, 2.1, 2.1);
	double lo[3] = { -2, -2, -2 }, hi[3] = { 2, 2, 2 };
	for (int p = 0; p < NP; p++) {
		double z = 2 * ss_unit(&st) - 1, ph = 2 * M_PI * ss_unit(&st), r = sqrt(1 - z * z);
		double R = 0.62 + 0.5 * ss_unit(&st);
		pts[p * 3] = -0.8 + R * r * cos(ph);
		pts[p * 3 + 1] = 0.1 + R * r * sin(ph);
		pts[p * 3 + 2] = -0.3 + R * z;
	}
	CHECK(links_vs_brute("sphere and cylinder", &s, 0.1, pts, NP) == 0);
	kp_bake_scene_free(&s);
	/* rotated, shifted rooms: 16 x 16 quads, slivers, random insertions */
	const ss_tess tess[3] = { SS_QUADS, SS_SLIVERS, SS_RANDOM };
	const int ks[3] = { 16, 800, 150 };
	const char *names[3] = { "room 16x16", "room of slivers", "room random" };
	for (int c = 0; c < 3; c++) {
		kp_bake_scene r = { 0 };
		uint32_t mr = bs_material(&r, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
		ss_xf x;
		ss_random(&x, 300 + (uint64_t)c, 1.0);
		ss_room(&r, &x, lo, hi, tess[c], ks[c], 7, mr);
		double rr = 3.6;
		bs_region(&r, x.t[0] - rr, x.t[1] - rr, x.t[2] - rr, x.t[0] + rr, x.t[1] + rr, x.t[2] + rr);
		for (int p = 0; p < NP; p++) {
			double q[3];
			for (int k = 0; k < 3; k++)
				q[k] = (2 * ss_unit(&st) - 1) * 1.98;
			ss_point(&x, q, pts + p * 3);
		}
		CHECK(links_vs_brute(names[c], &r, 0.1, pts, NP) == 0);
		kp_bake_scene_free(&r);
	}
}

/* Every surfel's ray in a closed room meets a wall's front: none sees the sky or a back face,
 * along 64 directions, both ways. Rooms as artists make them, turned off the axes and off the
 * grid: faces split 5 x 5 (where the grid cuts a crease it leaves slivers a hundredth of a
 * millimetre wide, whose rays once started on the neighbouring wall's plane and left
 * through the seam: surfel.h KP_SURFEL_SLIVER), strips of a twentieth of a spacing, random
 * insertions. Also checks the slivers' origins: each on a non-sliver surfel of its surface and
 * side, within KP_SURFEL_SLIVER_REACH spacings of its own footprint. Rays from points inside
 * (the final gather's), some a spacing from an edge, see no sky either. */
static void surfel_links_closed(void)
{
	const ss_tess tess[3] = { SS_QUADS, SS_SLIVERS, SS_RANDOM };
	const int ks[3] = { 5, 800, 150 };
	const char *names[3] = { "5x5", "slivers", "random" };
	const double spacing = 0.05;
	bool small = getenv("KILN_ASAN") != NULL;
	for (int c = 0; c < 3; c++) {
		kp_bake_scene r = { 0 };
		uint32_t mr = bs_material(&r, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
		ss_xf x;
		ss_random(&x, 500 + (uint64_t)c, 1.0);
		double lo[3] = { -1, -1, -1 }, hi[3] = { 1, 1, 1 };
		ss_room(&r, &x, lo, hi, tess[c], ks[c], 11, mr);
		double rr = 1.8;
		bs_region(&r, x.t[0] - rr, x.t[1] - rr, x.t[2] - rr, x.t[0] + rr, x.t[1] + rr, x.t[2] + rr);
		kp_surfels sf;
		kf_error err;
		REQUIRE(kp_surfelize(&r, spacing, 2, NULL, &sf, &err) == 0);
		/* the slivers' origins */
		uint32_t slivers = 0, relocated = 0, bad_origin = 0;
		for (uint32_t i = 0; i < sf.count; i++) {
			if (!(sf.area[i] < KP_SURFEL_SLIVER * spacing * spacing))
				continue;
			slivers++;
			/* on a neighbour (near its own footprint: its box is a hair wide), or, with none
			 * within reach of its own centroid, there */
			bool on = false, near = false;
			for (uint32_t j = 0; j < sf.count; j++) {
				if (j == i || sf.surface[j] != sf.surface[i] ||
					(sf.flags[j] & KP_SURFEL_BACK) != (sf.flags[i] & KP_SURFEL_BACK) ||
					sf.area[j] < KP_SURFEL_SLIVER * spacing * spacing)
					continue;
				on = on || memcmp(sf.pos + (size_t)j * 3, sf.pos + (size_t)i * 3, 3 * sizeof(float)) == 0;
				double d2 = 0;
				for (int k = 0; k < 3; k++)
					d2 += pow(sf.pos[(size_t)j * 3 + k] - sf.pos[(size_t)i * 3 + k], 2);
				near = near || (j != i && sqrt(d2) < 0.99 * KP_SURFEL_SLIVER_REACH * spacing);
			}
			double d2 = 0;
			for (int k = 0; k < 3; k++)
				d2 += pow(sf.pos[(size_t)i * 3 + k] - sf.cell[(size_t)i * 3 + k], 2);
			int dom = KP_SURFEL_AXIS(sf.flags[i]);
			bool own = true; /* its own centroid lies in its footprint's box */
			for (int h = 0; h < 2; h++) {
				int a = (dom + 1 + h) % 3;
				own = own && fabs(sf.pos[(size_t)i * 3 + a] - sf.cell[(size_t)i * 3 + a]) <=
					sf.half[(size_t)i * 2 + h] * 1.0001 + 1e-6;
			}
			relocated += on;
			if (on ? sqrt(d2) > (KP_SURFEL_SLIVER_REACH + 0.1) * spacing : !(own && !near))
				bad_origin++;
		}
		kp_lists l;
		REQUIRE(kp_lists_alloc(&l, kp_list_grid_max_texels(&r.region, spacing), sf.count, &err) == 0);
		uint32_t nd = small ? 16 : 64;
		double dirs[64 * 3];
		kp_directions(nd, 21, dirs);
		int32_t *out = malloc(sizeof *out * sf.count);
		uint64_t rays = 0, sky = 0, black = 0;
		for (uint32_t d = 0; d < nd; d++)
			for (int side = 0; side < 2; side++) {
				double dd[3];
				for (int k = 0; k < 3; k++)
					dd[k] = (side ? -1 : 1) * dirs[d * 3 + k];
				kp_list_grid g;
				kp_list_grid_init(&g, dd, &r.region, spacing, 21, d);
				REQUIRE(kp_lists_build(&l, &g, &sf) == 0);
				kp_lists_link_surfels(&l, &g, &sf, spacing * KP_BAKE_NEAR_EPS, spacing * KP_BAKE_PLANE_EPS, out);
				for (uint32_t i = 0; i < sf.count; i++) {
					double nd2 = 0;
					for (int k = 0; k < 3; k++)
						nd2 += sf.normal[(size_t)i * 3 + k] * dd[k];
					if (nd2 <= 0)
						continue; /* the ray of the other hemisphere's direction */
					rays++;
					sky += out[i] == KP_LINK_SKY;
					black += out[i] == KP_LINK_BLACK;
				}
			}
		/* and rays from points inside it (the final gather's), a spacing or more from the
		 * walls, some a spacing from an edge or a corner */
		enum { NPT = 200 };
		double pts[NPT * 3];
		uint64_t pst = 900 + (uint64_t)c;
		for (int p = 0; p < NPT; p++) {
			double q[3];
			for (int k = 0; k < 3; k++)
				q[k] = (2 * ss_unit(&pst) - 1) * (1 - spacing);
			if (p % 4 == 0) /* by an edge: two coordinates a spacing from the walls */
				q[p % 3] = (p % 8 ? 1 : -1) * (1 - spacing), q[(p + 1) % 3] = (1 - spacing);
			ss_point(&x, q, pts + p * 3);
		}
		int32_t *pout = malloc(sizeof *pout * 2 * NPT);
		uint64_t prays = 0, psky = 0, pblack = 0;
		for (uint32_t d = 0; d < nd; d++) {
			kp_list_grid g;
			kp_list_grid_init(&g, dirs + d * 3, &r.region, spacing, 21, d);
			REQUIRE(kp_lists_build(&l, &g, &sf) == 0);
			kp_lists_link_points(&l, &g, &sf, pts, NPT, spacing * KP_BAKE_NEAR_EPS, pout);
			for (int k = 0; k < 2 * NPT; k++) {
				prays++;
				psky += pout[k] == KP_LINK_SKY;
				pblack += pout[k] == KP_LINK_BLACK;
			}
		}
		free(pout);
		printf("closed room %s: %llu point rays: %llu see the sky, %llu a back face\n", names[c],
			(unsigned long long)prays, (unsigned long long)psky, (unsigned long long)pblack);
		CHECKF(psky == 0 && pblack == 0, "closed room %s: %llu point rays see the sky, %llu a back face",
			names[c], (unsigned long long)psky, (unsigned long long)pblack);
		printf("closed room %s (turned, %g m): %u surfels, %u slivers (%u start on a neighbour), %llu surfel "
			"rays: %llu see the sky, %llu a back face\n", names[c], spacing, sf.count, slivers, relocated,
			(unsigned long long)rays,
			(unsigned long long)sky, (unsigned long long)black);
		CHECKF(sky == 0 && black == 0, "closed room %s: %llu rays see the sky, %llu a back face", names[c],
			(unsigned long long)sky, (unsigned long long)black);
		CHECKF(bad_origin == 0, "closed room %s: %u slivers start their rays off a neighbour", names[c],
			bad_origin);
		free(out);
		kp_lists_free(&l);
		kp_surfels_free(&sf);
		kp_bake_scene_free(&r);
	}
}

/* ---- the leak warning ---- */

/* A baker that loses the room's +x wall (what a baker with a hole in its surfels would see),
 * while the world and the validity pass still hold it. */
static int leaky_baker(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, float *sh_out, kp_bake_stats *stats, kf_error *err)
{
	kp_bake_scene s = *scene;
	s.tris = malloc(sizeof *s.tris * (scene->tri_count ? scene->tri_count : 1));
	s.tri_count = 0;
	for (uint32_t t = 0; t < scene->tri_count; t++) {
		const kp_bake_tri *tr = &scene->tris[t];
		if (!(tr->p[0][0] > 1.9f && tr->p[1][0] > 1.9f && tr->p[2][0] > 1.9f))
			s.tris[s.tri_count++] = *tr;
	}
	int rc = kp_bake_cpu(&s, points, point_count, opt, sh_out, stats, err);
	free(s.tris);
	return rc;
}

static void leak_warning(void)
{
	const char *d = fx_tmpdir();
	fx_room_gltf(d, "room.gltf", 2.0f);
	fx_gltf(d, "ground.gltf", "[{\"name\": \"g\", \"mesh\": 0, \"scale\": [40, 40, 1], \"translation\": [-20, -20, 0]}]", "[0]");
	fx_write(d, "r.wad.json",
		"{\"name\": \"r\", \"layers\": [\"room.gltf\"],\n"
		" \"bake\": {\"rays\": 64, \"surfel_spacing\": 0.2, \"bounces\": 2},\n"
		" \"gi_volumes\": [{\"name\": \"v\", \"scale\": [1.5, 1.5, 1.5], \"voxel_size\": 1}]}\n");
	fx_write(d, "o.wad.json",
		"{\"name\": \"o\", \"layers\": [\"ground.gltf\"],\n"
		" \"bake\": {\"rays\": 64, \"surfel_spacing\": 0.2, \"bounces\": 2},\n"
		" \"gi_volumes\": [{\"name\": \"v\", \"translation\": [0, 0, 2], \"scale\": [1.5, 1.5, 1.5], \"voxel_size\": 1}]}\n");
	for (int c = 0; c < 3; c++) {
		char path[4096];
		snprintf(path, sizeof path, "%s/%s", d, c < 2 ? "r.wad.json" : "o.wad.json");
		const char *m[1] = { path };
		kp_world w;
		kp_index ix;
		kf_error err = { 0 };
		REQUIRE(kp_world_load(m, 1, NULL, &w, &err) == 0);
		REQUIRE(kp_index_build(&w, &ix, &err) == 0);
		kp_bake_options bo = { .rays = 64, .surfel_spacing = 0.2, .bounces = 2, .threads = 2 };
		kp_hash key = { { 0 } };
		kp_volume_bake vb;
		int rc = kp_volume_bake_run(&w, &ix, 0, c == 0 ? leaky_baker : kp_bake_cpu, &bo, NULL, 0, &key, &vb, &err);
		REQUIRE(rc == 0);
		char msg[256] = "";
		bool leaks = kp_volume_bake_leaks(&vb, msg, sizeof msg);
		const char *what[3] = { "closed room, a wall missing in the bake", "closed room", "open ground" };
		printf("leak warning, %s: %llu samples, %llu enclosed, sky %.3f%% (max %.3f%%): %s\n", what[c],
			(unsigned long long)vb.points, (unsigned long long)vb.enclosed, 100 * vb.enclosed_sky,
			100 * vb.enclosed_sky_max, leaks ? msg : "no warning");
		if (c == 0) {
			CHECK(leaks && vb.enclosed == vb.points - vb.invalid && vb.enclosed_sky > 0.01);
			CHECK_CONTAINS(msg, "every sample is enclosed by geometry, yet it sees");
		} else if (c == 1) {
			CHECK(!leaks && vb.enclosed == vb.points - vb.invalid && vb.enclosed_sky == 0);
		} else {
			CHECK(!leaks && vb.enclosed == 0);
		}
		kp_volume_bake_free(&vb);
		kp_index_free(&ix);
		kp_world_free(&w);
	}
}

int main(void)
{
	furnace_family();
	thin_wall(true);
	thin_wall(false);
	solids_furnace();
	solids_shadow();
	links_brute();
	surfel_links_closed();
	leak_warning();
	return test_finish();
}
