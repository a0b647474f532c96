/* test_bake_stages.c - the CPU baker's stages on their own: surfels (counts, areas, partial
 * cells, footprints that partition a tessellated surface, two-sided pairs, texture decode) and direct light
 * (inverse square, range window, spot cone, directional, shadows) against closed forms. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bake_scenes.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/bake/direct.h"
#include "pipeline/bake/lists.h"
#include "pipeline/bake/progress.h"
#include "pipeline/bake/surfel.h"
#include "test.h"

/* Cells of the grid of spacing h that the rectangle [x0, x1] x [z0, z1] overlaps (positive
 * area), counted by hand. */
static uint32_t cells_overlapped(double x0, double x1, double z0, double z1, double h)
{
	int64_t nx = (int64_t)ceil(x1 / h - 1e-9) - (int64_t)floor(x0 / h + 1e-9);
	int64_t nz = (int64_t)ceil(z1 / h - 1e-9) - (int64_t)floor(z0 / h + 1e-9);
	return (uint32_t)(nx * nz);
}

static void surfel_counts(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 1, 1, 1, 0, 0, 0, false);
	/* a 1 x 1 m quad, 3 cm off the grid: one surface (the diagonal is shared), one surfel per
	 * cell it overlaps (11 x 11), the 9 x 9 inside whole cells, the ring partial, the areas
	 * adding up to the quad's */
	double c[3] = { 0.03, 0.5, 0.03 }, ex[3] = { 1, 0, 0 }, ez[3] = { 0, 0, 1 };
	bs_quad(&s, c, ez, ex, m, 0);
	/* and one on the grid lines exactly (0.5 and 1.5 are exact floats): 10 x 10 whole cells,
	 * none partial */
	double c2[3] = { 0.5, 1.5, 0.5 };
	bs_quad(&s, c2, ez, ex, m, 0);
	/* tilted 30 degrees about x: samples on the dominant (y) plane, area still 1 */
	double c3[3] = { 0.03, 2.0, 0.03 }, et[3] = { 0, 0.5, 0.8660254 };
	bs_quad(&s, c3, et, ex, m, 0);
	/* a sliver inside one cell: one partial surfel, its footprint the triangle (a reference
	 * point and its three open edges) */
	double a[3] = { 0.11, 3, 0.11 }, b[3] = { 0.13, 3, 0.11 }, d[3] = { 0.11, 3, 0.13 }, n[3] = { 0, 1, 0 };
	bs_tri(&s, a, d, b, n, m, 0);
	bs_region(&s, -5, -5, -5, 5, 5, 5);
	kp_surfels sf;
	kf_error err;
	REQUIRE(kp_surfelize(&s, 0.1, 2, NULL, &sf, &err) == 0);
	uint32_t per[4] = { 0 }, partial[4] = { 0 };
	double area[4] = { 0 };
	for (uint32_t i = 0; i < sf.count; i++) {
		uint32_t q = sf.tri[i] / 2;
		per[q] += 1;
		area[q] += sf.area[i];
		partial[q] += (sf.flags[i] & KP_SURFEL_PARTIAL) != 0;
		CHECK(((sf.flags[i] & KP_SURFEL_PARTIAL) != 0) == (sf.fp_count[i] > 0));
		CHECK(sf.surface[i] == (sf.tri[i] & ~1u)); /* the quad's first triangle */
	}
	printf("surfels: quad off-grid %u (%u partial, area %.6f), on-grid %u (%u partial), tilted %u "
		"(area %.6f), sliver %u (area %.3g)\n", per[0], partial[0], area[0], per[1], partial[1], per[2],
		area[2], per[3], area[3]);
	CHECK(per[0] == cells_overlapped(0.03, 1.03, 0.03, 1.03, 0.1) && per[0] == 121);
	CHECK(partial[0] == 40);
	CHECK(per[1] == 100 && partial[1] == 0);
	CHECK_NEAR(area[0], 1.0, 1e-5);
	CHECK_NEAR(area[1], 1.0, 1e-5);
	/* the tilted quad projects to x 0.03..1.03, z 0.03..0.896 on y */
	CHECK(per[2] == cells_overlapped(0.03, 1.03, 0.03, 0.03 + 0.8660254, 0.1));
	CHECK_NEAR(area[2], 1.0, 1e-5);
	CHECK(per[3] == 1 && (sf.flags[sf.count - 1] & KP_SURFEL_PARTIAL) && sf.fp_count[sf.count - 1] == 4);
	CHECK_NEAR(area[3], 0.5 * 0.02 * 0.02, 1e-9);
	/* positions on the plane, normals the front (+y for the first quad), centroids inside
	 * their cells */
	for (uint32_t i = 0; i < sf.count; i++) {
		if (sf.tri[i] < 2) {
			CHECK_NEAR(sf.pos[i * 3 + 1], 0.5, 1e-6);
			CHECK(sf.normal[i * 3 + 1] == 1.0f);
		}
		for (int k = 0; k < 3; k += 2)
			CHECK(fabsf(sf.pos[i * 3 + k] - sf.cell[i * 3 + k]) <= sf.half[i * 2 + (k == 0 ? 1 : 0)] * (1 + 1e-5f));
	}
	kp_surfels_free(&sf);
	/* the region keeps the surfels whose centroid lies inside it: x centroids 0.065, 0.15 ..
	 * 0.45 of the first quad (5 columns of 11) */
	bs_region(&s, 0, 0, 0, 0.5, 1, 1.1);
	REQUIRE(kp_surfelize(&s, 0.1, 1, NULL, &sf, &err) == 0);
	CHECK(sf.count == 55);
	kp_surfels_free(&sf);
	kp_bake_scene_free(&s);
}

/* Footprints partition a surface: random points of a tessellated, rotated, off-grid quad
 * (split k x k, each square into two triangles) are covered by exactly one surfel of its
 * surface (counting a point on a shared cell border once), points just past its open edges by
 * none; the same for a fan of slivers. Brute force over every surfel. */
static uint32_t covering(const kp_surfels *sf, const double q[3])
{
	uint32_t n = 0;
	for (uint32_t i = 0; i < sf->count; i++) {
		int dom = KP_SURFEL_AXIS(sf->flags[i]), a1 = (dom + 1) % 3, a2 = (dom + 2) % 3;
		/* the point must lie on the surfel's plane (it does: one plane here) */
		double q1 = q[a1] - sf->cell[i * 3 + a1], q2 = q[a2] - sf->cell[i * 3 + a2];
		n += (uint32_t)kp_surfel_covers(sf, i, q1, q2);
	}
	return n;
}

static void surfel_partition(void)
{
	uint64_t st = 12345;
	for (int variant = 0; variant < 3; variant++) {
		kp_bake_scene s = { 0 };
		uint32_t m = bs_material(&s, 1, 1, 1, 0, 0, 0, false);
		/* a plane tilted off the axes (dominant y), 2 x 1.5 m, 7 x 7 split or a fan */
		double o[3] = { 0.0137, 0.3, -0.021 }, e1[3] = { 2, 0.3, 0.1 }, e2[3] = { -0.2, 0.4, 1.5 };
		int k = 7;
		if (variant < 2) {
			for (int i = 0; i < k; i++)
				for (int j = 0; j < k; j++) {
					double c[3], a[3], b[3];
					for (int x = 0; x < 3; x++) {
						c[x] = o[x] + e1[x] * i / k + e2[x] * j / k;
						a[x] = e1[x] / k;
						b[x] = e2[x] / k;
					}
					bs_quad(&s, c, a, b, m, variant == 1 ? KP_TRI_TWO_SIDED : 0);
				}
		} else { /* a fan of 60 slivers from one corner to the opposite edges */
			double n[3] = { e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0] };
			double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
			for (int x = 0; x < 3; x++)
				n[x] /= l;
			double prev[3];
			for (int i = 0; i <= 60; i++) {
				double f = i / 60.0, p[3];
				for (int x = 0; x < 3; x++) /* along e1's far end, then down e2's */
					p[x] = f <= 0.5 ? o[x] + e1[x] + e2[x] * (2 * f) : o[x] + e1[x] * (2 - 2 * f) + e2[x];
				if (i > 0)
					bs_tri(&s, o, prev, p, n, m, 0);
				memcpy(prev, p, sizeof prev);
			}
		}
		bs_region(&s, -5, -5, -5, 5, 5, 5);
		kp_surfels sf;
		kf_error err;
		REQUIRE(kp_surfelize(&s, 0.1, 2, NULL, &sf, &err) == 0);
		uint32_t surfaces = 0, holes = 0, doubled = 0, outside = 0, N = 4000;
		for (uint32_t i = 0; i < sf.count; i++)
			surfaces += sf.surface[i] != sf.surface[0];
		for (uint32_t r = 0; r < N; r++) {
			st = st * 6364136223846793005ull + 1442695040888963407ull;
			double u = (double)(st >> 11) / 9007199254740992.0;
			st = st * 6364136223846793005ull + 1442695040888963407ull;
			double v = (double)(st >> 11) / 9007199254740992.0;
			double q[3];
			for (int x = 0; x < 3; x++)
				q[x] = o[x] + u * e1[x] + v * e2[x];
			uint32_t c = covering(&sf, q);
			uint32_t per = variant == 1 ? 2 : 1; /* a two-sided pair covers twice */
			holes += c == 0;
			doubled += c > per && c != 2 * per; /* 2x on a cell border, 4x at a corner */
			/* 2 mm past an open edge */
			double p[3];
			for (int x = 0; x < 3; x++)
				p[x] = o[x] + (r & 1 ? u : -0.001) * e1[x] + (r & 1 ? -0.0013 : v) * e2[x];
			outside += covering(&sf, p) != 0;
		}
		printf("partition %s: %u surfels, %u on another surface, %u of %u points uncovered, %u covered "
			"oddly, %u of %u past the edge covered\n", variant == 0 ? "7x7" : variant == 1 ? "7x7 two-sided" : "fan",
			sf.count, surfaces, holes, N, doubled, outside, N);
		CHECK(surfaces == 0 && holes == 0 && doubled == 0 && outside == 0);
		kp_surfels_free(&sf);
		kp_bake_scene_free(&s);
	}
}

static void surfel_two_sided_and_material(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 1.0f, 1.0f, 0.25f, 0, 0, false);
	static uint8_t px[4 * 4] = { 188, 188, 188, 255, 188, 188, 188, 255, 188, 188, 188, 255, 188, 188, 188, 255 };
	static kf_image img = { .name = "grey", .width = 2, .height = 2, .rgba = px };
	s.materials[m].base_texture = &img;
	double c[3] = { 0.03, 0, 0.03 }, ex[3] = { 1, 0, 0 }, ez[3] = { 0, 0, 1 };
	bs_quad(&s, c, ez, ex, m, KP_TRI_TWO_SIDED);
	for (uint32_t t = 0; t < s.tri_count; t++)
		for (int v = 0; v < 3; v++) {
			s.tris[t].color[v][1] = 0.5f;
			s.tris[t].uv[v][0] = 0.3f;
		}
	bs_region(&s, -5, -5, -5, 5, 5, 5);
	kp_surfels sf;
	kf_error err;
	REQUIRE(kp_surfelize(&s, 0.1, 3, NULL, &sf, &err) == 0);
	CHECK(sf.count == 2 * 121);
	/* pairs: same place, opposite normals, front first */
	int pairs_ok = 1;
	for (uint32_t i = 0; i + 1 < sf.count; i += 2) {
		pairs_ok &= memcmp(sf.pos + i * 3, sf.pos + (i + 1) * 3, 12) == 0;
		pairs_ok &= sf.normal[i * 3 + 1] == 1.0f && sf.normal[(i + 1) * 3 + 1] == -1.0f;
		pairs_ok &= (sf.flags[i] & KP_SURFEL_BACK) == 0 && (sf.flags[i + 1] & KP_SURFEL_BACK);
	}
	CHECK(pairs_ok);
	/* sRGB 188 = linear 0.5029; albedo = base x vertex colour x texture */
	double lin = pow((188 / 255.0 + 0.055) / 1.055, 2.4);
	CHECK_NEAR(sf.albedo[0], 0.5 * lin, 1e-5);
	CHECK_NEAR(sf.albedo[1], 0.5 * lin, 1e-5);
	CHECK_NEAR(sf.albedo[2], lin, 1e-5);
	CHECK_NEAR(sf.emission[0], 0.25, 1e-7);
	kp_surfels_free(&sf);
	kp_bake_scene_free(&s);
}

/* One lit 4 x 4 m plate at y = 0 (5 cm surfels), a light, optionally a 0.98 x 0.98 m caster
 * at y = 1; compares every plate surfel's irradiance with want() averaged, as direct.h defines
 * it, over the 4 x 4 points of the surfel's footprint square that lie on its own triangle
 * (the plate's diagonal z = x splits it), a point in the caster's shadow counting 0. */
/* Surfels of s at 5 cm and their direct light (3 floats each, the caller frees). */
static float *surfels_lit(const kp_bake_scene *s, kp_surfels *sf)
{
	kp_bvh bvh;
	kf_error err;
	REQUIRE(kp_surfelize(s, 0.05, 2, NULL, sf, &err) == 0);
	REQUIRE(kp_bvh_build(s->tris, s->tri_count, &bvh, &err) == 0);
	float *e = malloc(sizeof(float) * 3 * sf->count);
	REQUIRE(e && kp_direct_light(s, &bvh, sf, 0.005, 2, NULL, e) == 0);
	kp_bvh_free(&bvh);
	return e;
}

typedef double (*want_fn)(const kp_bake_light *l, const float p[3]);

static double inv_square(const kp_bake_light *l, const float p[3])
{
	double d[3] = { l->position[0] - p[0], l->position[1] - p[1], l->position[2] - p[2] };
	double d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2], dl = sqrt(d2);
	double e = l->intensity * (d[1] / dl) / d2;
	if (l->range > 0) {
		double r = dl / l->range, w = fmax(0, fmin(1, 1 - r * r * r * r));
		e *= w * w;
	}
	if (l->type == KF_LIGHT_SPOT) {
		double cd = d[1] / dl; /* cosine off the spot axis (straight down) */
		double sc = 1 / fmax(0.001, l->cos_inner - l->cos_outer), a = fmax(0, fmin(1, cd * sc - l->cos_outer * sc));
		e *= a * a;
	}
	return e;
}

static double sun(const kp_bake_light *l, const float p[3])
{
	(void)p;
	return l->intensity * -l->direction[1];
}

static void direct_case(const char *name, kp_bake_light light, want_fn want, int caster)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.8f, 0.8f, 0.8f, 0, 0, 0, false);
	double c[3] = { -2, 0, -2 }, ex[3] = { 4, 0, 0 }, ez[3] = { 0, 0, 4 };
	bs_quad(&s, c, ez, ex, m, 0);
	if (caster) {
		/* its shadow's edges (+-0.98) cross surfel cells: penumbra surfels */
		double cc[3] = { -0.49, 1, -0.49 }, cx[3] = { 0.98, 0, 0 }, cz[3] = { 0, 0, 0.98 };
		bs_quad(&s, cc, cz, cx, m, 0);
	}
	s.lights = malloc(sizeof light);
	s.lights[0] = light;
	s.light_count = 1;
	bs_region(&s, -3, -3, -3, 3, 3, 3);
	kp_surfels sf;
	float *e = surfels_lit(&s, &sf);
	double worst = 0;
	uint32_t shadowed = 0, shadow_wrong = 0, lit = 0, penumbra = 0;
	for (uint32_t i = 0; i < sf.count; i++) {
		const float *p = sf.pos + i * 3;
		if (p[1] != 0.0f)
			continue; /* the caster's own surfels */
		/* the 4 x 4 points of its cell that lie on the plate (the plate spans whole cells) */
		const float *cp = sf.cell + i * 3;
		/* (dominant y: a1 = z, a2 = x) */
		double sum = 0, hz = sf.half[i * 2], hx = sf.half[i * 2 + 1];
		int kept = 0, dark = 0;
		for (int a = 0; a < 4; a++)
			for (int b = 0; b < 4; b++) {
				float q[3] = { (float)(cp[0] + (2 * a - 3) / 4.0 * hx), 0, (float)(cp[2] + (2 * b - 3) / 4.0 * hz) };
				if (fabsf(q[0]) > 2 || fabsf(q[2]) > 2)
					continue;
				kept++;
				/* the caster's shadow from a light at (0, 2, 0): [-0.98, 0.98]^2 on the floor */
				if (caster && fabs(q[0]) < 0.98 && fabs(q[2]) < 0.98) {
					dark++;
					continue;
				}
				sum += want(&light, q);
			}
		double w = sum / kept;
		if (dark == kept) {
			shadowed++;
			shadow_wrong += e[i * 3] != 0;
			continue;
		}
		penumbra += dark > 0;
		lit += w > 0;
		double err_rel = w > 1e-6 ? fabs(e[i * 3] / w - 1) : fabs(e[i * 3]);
		worst = fmax(worst, err_rel);
		worst = fmax(worst, fabs(e[i * 3 + 2] - e[i * 3]) / fmax(1e-9, w)); /* white light */
	}
	printf("direct %s: %u lit surfels (%u in penumbra), worst relative error %.2e; %u shadowed, %u of them lit\n",
		name, lit, penumbra, worst, shadowed, shadow_wrong);
	CHECKF(worst < 1e-4, "%s: error %.3g", name, worst);
	CHECK(lit > 1000);
	if (caster)
		CHECK(shadowed > 1000 && shadow_wrong == 0 && penumbra > 100);
	free(e);
	kp_surfels_free(&sf);
	kp_bake_scene_free(&s);
}

/* A floor whose edge (x = 1.99) falls inside a surfel cell, under a wall standing on it,
 * lit straight from above: the footprint points past the edge lie inside the wall, and a
 * surfel must not count them (they are not its surface), so every floor surfel gets the full
 * illuminance. */
static void direct_clip(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.8f, 0.8f, 0.8f, 0, 0, 0, false);
	double c[3] = { -2, 0, -2 }, ex[3] = { 3.99, 0, 0 }, ez[3] = { 0, 0, 4 };
	bs_quad(&s, c, ez, ex, m, 0);
	double lo[3] = { 1.99, -0.2, -2.5 }, hi[3] = { 2.3, 1, 2.5 };
	uint32_t floor_tris = s.tri_count;
	bs_box_inward(&s, lo, hi, m);
	for (uint32_t t = floor_tris; t < s.tri_count; t++) /* outward faces: a solid wall */
		for (int v = 0; v < 3; v++)
			for (int k = 0; k < 3; k++)
				s.tris[t].n[v][k] = -s.tris[t].n[v][k];
	kp_bake_light *l = bs_light(&s, KF_LIGHT_DIRECTIONAL);
	l->direction[1] = -1;
	l->intensity = 5;
	bs_region(&s, -3, -3, -3, 3, 3, 3);
	kp_surfels sf;
	float *e = surfels_lit(&s, &sf);
	uint32_t floor = 0, edge = 0, wrong = 0;
	for (uint32_t i = 0; i < sf.count; i++) {
		if (sf.tri[i] >= floor_tris)
			continue;
		floor++;
		edge += (sf.flags[i] & KP_SURFEL_PARTIAL) != 0;
		wrong += fabs(e[i * 3] - 5.0) > 5e-6;
	}
	printf("direct clip: %u floor surfels, %u cut by its edge (partial), %u not at 5 lux\n", floor, edge, wrong);
	CHECK(floor > 6000 && edge >= 80 && wrong == 0);
	free(e);
	kp_surfels_free(&sf);
	kp_bake_scene_free(&s);
}

static void direct_light(void)
{
	kp_bake_light pt = { .type = KF_LIGHT_POINT, .position = { 0, 2, 0 }, .color = { 1, 1, 1 }, .intensity = 100 };
	direct_case("point", pt, inv_square, 0);
	kp_bake_light rg = pt;
	rg.range = 3; /* the window reaches zero at 3 m: the plate's corners (3.46 m) get none */
	direct_case("point with range", rg, inv_square, 0);
	kp_bake_light sp = pt;
	sp.type = KF_LIGHT_SPOT;
	sp.direction[1] = -1;
	sp.cos_inner = (float)cos(20 * M_PI / 180);
	sp.cos_outer = (float)cos(40 * M_PI / 180);
	direct_case("spot", sp, inv_square, 0);
	kp_bake_light dir = { .type = KF_LIGHT_DIRECTIONAL, .direction = { 0.6, -0.8, 0 }, .color = { 1, 1, 1 }, .intensity = 3 };
	direct_case("directional", dir, sun, 0);
	direct_case("point, caster", pt, inv_square, 1);
	/* the arrival function on its own: a spot's axis gets full intensity, outside the cone 0 */
	double to[3], dist;
	double p0[3] = { 0, 0, 0 }, p1[3] = { 3, 0, 0 };
	CHECK_NEAR(kp_light_arrival(&sp, p0, to, &dist), 100.0 / 4, 1e-9);
	CHECK_NEAR(to[1], 1, 1e-12);
	CHECK_NEAR(dist, 2, 1e-12);
	CHECK(kp_light_arrival(&sp, p1, to, &dist) == 0);
}

/* The up-front surfel estimate: a 4 m room's inside is 96 m^2 (a part of it clipped by the
 * region: exact areas), so 0.1 m gives about 9,600 surfels, as many as kp_surfelize cuts;
 * surfel_spacing 0.0001 m (about 9.6e9) is refused before any work, naming a spacing that
 * fits, and a cancelled pass returns 1 with nothing. */
static void surfel_limits(void)
{
	kp_bake_scene s = {0};
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	const double lo[3] = {0, 0, 0}, hi[3] = {4, 4, 4};
	bs_box_inward(&s, lo, hi, m);
	bs_region(&s, -1, -1, -1, 5, 5, 5);
	double area;
	double est = kp_surfel_estimate(&s, 0.1, &area);
	CHECK_NEAR(area, 96.0, 1e-9);
	kp_surfels sf;
	kf_error err = {0};
	REQUIRE(kp_surfelize(&s, 0.1, 1, NULL, &sf, &err) == 0);
	printf("surfel estimate: %.0f for %u cut\n", est, sf.count);
	CHECK(fabs(est - sf.count) <= 0.05 * sf.count);
	kp_surfels_free(&sf);
	/* half the room in the region: the clipped area, x in [0, 2] */
	bs_region(&s, -1, -1, -1, 2, 5, 5);
	kp_surfel_estimate(&s, 0.1, &area);
	CHECK_NEAR(area, 16.0 + 4 * 8.0, 1e-9); /* the x = 0 wall and half of four others */
	bs_region(&s, -1, -1, -1, 5, 5, 5);
	CHECK(kp_surfelize(&s, 0.0001, 1, NULL, &sf, &err) == -1);
	CHECK(err.id == KF_ERR_LIMIT);
	CHECK_CONTAINS(err.msg, "over the 134217728 allowed: set surfel_spacing to ");
	const char *fit = strstr(err.msg, "set surfel_spacing to ");
	REQUIRE(fit);
	double x = atof(fit + strlen("set surfel_spacing to "));
	CHECK(kp_surfel_estimate(&s, x, NULL) <= KP_MAX_SURFELS);
	CHECK(kp_surfel_estimate(&s, x * 0.97, NULL) > KP_MAX_SURFELS);
	volatile sig_atomic_t cancel = 1;
	CHECK(kp_surfelize(&s, 0.1, 1, &cancel, &sf, &err) == 1);
	CHECK(sf.count == 0);
	kp_surfels_free(&sf);
	kp_bake_scene_free(&s);
}

/* The base texture's sampler wrap modes and KHR_texture_transform reach the surfels' albedo.
 * A 4 x 1 image of linear values 0 0 1 1 (sRGB bytes 0 and 255 decode exactly): sampled by
 * hand at chosen u under each wrap mode, then the mean albedo over a 1 x 1 m quad whose uvs
 * run 0..1 along x, against the integral of the bilinear profile (worked in the comments). */
static void texture_wrap_and_transform(void)
{
	uint8_t px[16] = { 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255, 255, 255, 255, 255, 255 };
	kf_image img = { .rgba = px, .width = 4, .height = 1 };
	struct { double u; int32_t mode; double want; } cases[] = {
		/* x = 4u - 0.5: texel centres at 0.5, 1.5, ...; the pair floor(x), floor(x) + 1 */
		{ -0.1, 10497, 0.9 },  /* repeat: u 0.9, x 3.1: texel 3 x 0.9 + texel 0 x 0.1 */
		{ -0.1, 33071, 0.0 },  /* clamp: texels -1 and 0 are texel 0 */
		{ -0.1, 33648, 0.0 },  /* mirror: texel -1 is texel 0 */
		{ 1.1, 10497, 0.1 },   /* repeat: u 0.1, x -0.1: texel 3 x 0.1 + texel 0 x 0.9 */
		{ 1.1, 33071, 1.0 },   /* clamp: x 3.9, texels 3 and 3 */
		{ 1.1, 33648, 1.0 },   /* mirror: texel 4 is texel 3 */
		{ 1.6, 10497, 0.9 },   /* repeat: u 0.6, x 1.9: texel 1 x 0.1 + texel 2 x 0.9 */
		{ 1.6, 33071, 1.0 },
		{ 1.6, 33648, 0.1 },   /* mirror: x 5.9, texels 5 -> 2 (1) x 0.1 and 6 -> 1 (0) x 0.9 */
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		float out[4];
		kp_image_sample_wrap(&img, cases[i].u, 0.5, cases[i].mode, cases[i].mode, out);
		CHECKF(fabs(out[0] - cases[i].want) < 1e-5 && fabs(out[3] - 1) < 1e-6,
			"u %g wrap %d: %g, want %g", cases[i].u, cases[i].mode, out[0], cases[i].want);
	}
	for (int pass = 0; pass < 2; pass++) {
		kp_bake_scene s = { 0 };
		uint32_t m = bs_material(&s, 1, 1, 1, 0, 0, 0, false);
		kp_bake_material *bm = &s.materials[m];
		bm->base_texture = &img;
		bm->base_wrap[0] = bm->base_wrap[1] = 33071;
		if (pass == 1) { /* scale 0.5, offset 0.5 (rotation 0): u' = 0.5 u + 0.5 */
			float x[6] = { 0.5f, 0, 0.5f, 0, 1, 0 };
			memcpy(bm->base_uv, x, sizeof x);
			bm->has_base_uv = true;
		}
		double c[3] = { 0, 0, 0 }, ex[3] = { 1, 0, 0 }, ez[3] = { 0, 0, 1 };
		bs_quad(&s, c, ez, ex, m, 0); /* corners c, c+ez, c+ez+ex, c+ex: u = x, v = z */
		for (uint32_t t = 0; t < 2; t++)
			for (int k = 0; k < 3; k++) {
				s.tris[t].uv[k][0] = s.tris[t].p[k][0];
				s.tris[t].uv[k][1] = s.tris[t].p[k][2];
			}
		bs_region(&s, -1, -1, -1, 2, 2, 2);
		kp_surfels sf;
		kf_error err;
		REQUIRE(kp_surfelize(&s, 0.02, 2, NULL, &sf, &err) == 0);
		double sum = 0, area = 0;
		for (uint32_t i = 0; i < sf.count; i++) {
			sum += sf.albedo[i * 3] * sf.area[i];
			area += sf.area[i];
		}
		/* untransformed, x = 4u - 0.5: 0 below u 0.375, 4u - 1.5 up to 0.625, then 1: mean
		 * 0.125 + 0.375 = 0.5. Transformed, x = 2u + 1.5: 2u + 0.5 below u 0.25, then 1:
		 * mean 0.1875 + 0.75 = 0.9375 */
		double want = pass ? 0.9375 : 0.5, got = sum / area;
		printf("texture %s: mean albedo %.4f (integral %.4f), %u surfels\n",
			pass ? "transformed" : "untransformed", got, want, sf.count);
		CHECKF(fabs(got - want) < 0.01, "mean albedo %.4f, want %.4f", got, want);
		kp_surfels_free(&sf);
		kp_bake_scene_free(&s);
	}
}

/* The estimate kiln had before kp_bake_eta: every pass alike, the fraction of passes done. */
static double passes_alike_fraction(uint32_t pass, uint64_t done, uint64_t total, uint32_t bounces)
{
	return ((double)(pass - 1) + (double)done / (double)total) / ((double)bounces + 1);
}

/* One synthetic bake through kp_bake_eta: stage costs per direction c1 (bounce 1: lists and
 * links), cr (later bounces), cg (resolve), with `rays` and `grays` directions; reports at each
 * direction. Returns the largest ratio (either way) of estimated to actual time left over the
 * reports from `from` of the bake's time on, and checks the estimate is unknown (-1) before
 * the first bounce pass's first direction. */
static double eta_run(double c1, double cr, double cg, uint32_t rays, uint32_t grays, uint32_t bounces,
	double from)
{
	double pre = 0.6, total = pre + rays * c1 + (bounces - 1) * rays * cr + grays * cg;
	kp_bake_eta e;
	kp_bake_eta_init(&e, bounces, rays, grays, 0);
	double f;
	CHECK(kp_bake_eta_update(&e, "surfels", 1, 1, 0.3, &f) < 0 && f == 0);
	CHECK(kp_bake_eta_update(&e, "direct", 1, 1, pre, &f) < 0);
	CHECK(kp_bake_eta_update(&e, "bounce 1", 0, rays, pre, &f) < 0);
	double t = pre, worst = 1;
	for (uint32_t b = 1; b <= bounces + 1; b++) {
		char st[32];
		uint32_t n = b <= bounces ? rays : grays;
		double c = b == 1 ? c1 : b <= bounces ? cr : cg;
		if (b <= bounces)
			snprintf(st, sizeof st, "bounce %u", b);
		else
			snprintf(st, sizeof st, "resolve");
		kp_bake_eta_update(&e, st, 0, n, t, NULL);
		for (uint32_t d = 1; d <= n; d++) {
			t += c;
			double left = kp_bake_eta_update(&e, st, d, n, t, &f), actual = total - t;
			CHECK(left >= 0);
			if (t >= from * total && actual > 1e-3 * total) {
				double r = left > actual ? left / actual : actual / left;
				worst = r > worst ? r : worst;
			}
		}
	}
	return worst;
}

/* The stage-aware estimate of the time left (progress.h): on the sample interior's measured
 * profile (128 rays: bounce 1 0.036 s a direction, later bounces 0.0003, resolve of 1536
 * directions 0.0072) it is within 1.5x of the truth from 10% of the bake on, where the old
 * passes-alike fraction was 8-13x off at the first pass; on a profile whose resolve costs 5x
 * what the prior assumes it corrects itself once the resolve has run: within 1.5x from 75% on
 * (the resolve then dominates), and the estimate is never unknown after calibration. */
static void eta_estimate(void)
{
	double w = eta_run(0.036, 0.0003, 0.0072, 128, 1536, 8, 0.10);
	printf("eta: sample-like profile, worst ratio from 10%%: %.3f\n", w);
	CHECKF(w <= 1.5, "estimate off by %.2fx", w);
	double w2 = eta_run(0.036, 0.0003, 0.036, 128, 1536, 8, 0.75);
	printf("eta: resolve 5x the prior, worst ratio from 75%%: %.3f\n", w2);
	CHECKF(w2 <= 1.5, "estimate off by %.2fx", w2);
	/* the old model (every pass alike) on the first profile at 25% of bounce 1 */
	double t = 0.6 + 32 * 0.036, frac = passes_alike_fraction(1, 32, 128, 8);
	double old_left = t / frac * (1 - frac), actual = 0.6 + 128 * 0.036 + 7 * 128 * 0.0003 + 1536 * 0.0072 - t;
	printf("eta: the passes-alike fraction at 25%% of bounce 1: %.1f s left, actually %.1f s\n", old_left, actual);
	CHECK(old_left / actual > 3); /* what the new estimate is for */
}

/* kp_directions' order: every point of the Fibonacci hemisphere exactly once (z = (i + 0.5) / n
 * in the unrotated frame), and every run of the first directions spread over the hemisphere:
 * the mean height of the first L is within 0.02 of the whole set's 1/2, and the share below
 * a third of the height within 0.04 of 1/3 (in index order the first quarter would be all
 * below 0.25: mean 0.125). The bake's first directions are then a fair sample of its cost. */
static void direction_order(void)
{
	const uint32_t ns[] = {7, 64, 512, 1000, 1536};
	for (size_t t = 0; t < sizeof ns / sizeof ns[0]; t++) {
		uint32_t n = ns[t];
		double *d = malloc((size_t)n * 3 * sizeof *d), r[9];
		uint8_t *seen = calloc(n, 1);
		kp_directions(n, 42, d);
		kp_random_rotation(42, r);
		double worst_mean = 0, worst_share = 0, sum = 0;
		uint32_t below = 0, missing = 0;
		for (uint32_t j = 0; j < n; j++) {
			/* back to the hemisphere's frame: z = R^T d, its third component */
			double z = r[2] * d[j * 3] + r[5] * d[j * 3 + 1] + r[8] * d[j * 3 + 2];
			double fi = z * n - 0.5;
			long i = lround(fi);
			CHECKF(fabs(fi - (double)i) < 1e-6 && i >= 0 && i < (long)n && !seen[i],
				"n %u: direction %u is not a point of the set (z %.9f) or repeats one", n, j, z);
			if (i >= 0 && i < (long)n)
				seen[i] = 1;
			sum += z;
			below += z < 1.0 / 3;
			uint32_t L = j + 1;
			if (L >= 64) {
				worst_mean = fmax(worst_mean, fabs(sum / L - 0.5));
				worst_share = fmax(worst_share, fabs((double)below / L - 1.0 / 3));
			}
		}
		for (uint32_t i = 0; i < n; i++)
			missing += !seen[i];
		printf("directions: n %u, runs from 64: mean height off by at most %.4f, share below 1/3 by %.4f\n",
			n, worst_mean, worst_share);
		CHECKF(missing == 0, "n %u: %u points of the set never taken", n, missing);
		CHECKF(worst_mean <= 0.02, "n %u: a run of the first directions has mean height %.3f off", n, worst_mean);
		CHECKF(worst_share <= 0.04, "n %u: a run's share below 1/3 is %.3f off", n, worst_share);
		free(d);
		free(seen);
	}
}

int main(void)
{
	direction_order();
	surfel_limits();
	surfel_counts();
	surfel_partition();
	surfel_two_sided_and_material();
	direct_light();
	direct_clip();
	texture_wrap_and_transform();
	eta_estimate();
	return test_finish();
}
