/* test_fog.c - fog in the bake (pipeline/bake/fog.h) against closed forms and the path
 * tracer's media (tests/oracle, no code shared with the baker):
 *  - optical depth of homogeneous, height-falloff and boxed media (a turned, scaled box) against
 *    a 200,000-step midpoint quadrature, to the sky included;
 *  - a segment through fog of uniform S: T L_end + albedo (1 - T) S exactly;
 *  - the furnace filled with conservative fog (albedo 1, a height falloff): the bake's answer
 *    is the fog-free one, Le / (1 - a); the same room tessellated by random insertions, turned
 *    and moved, with a box of fog across it too; a grey fog against the path tracer;
 *  - a sun beam through a roof opening into a dark room of fog, against the path tracer (32,768
 *    paths a point): band 0 RGB within 5% at every one of 27 points, A within 7%;
 *  - determinism: the same bytes at 1 and 2 threads;
 *  - a reflection probe beside the beam: its cube's band 0 against the path tracer's SH at the
 *    capture point, within 5% (and far off shaded as if there were no fog).
 * Under the sanitizers the bakes take fewer rays and the sun beam runs for its bytes alone. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/sampler.h"
#include "formats/shmath.h"
#include "oracle/pathtracer.h"
#include "oracle/scenes.h"
#include "bake_scenes.h"
#include "seam_scenes.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/bake/fog.h"
#include "pipeline/bake/probe.h"
#include "pipeline/bake/surfel.h"
#include "test.h"

#define PI 3.14159265358979323846
#define Y0 0.28209479177387814

static double quad_depth(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double t0, double t1)
{
	const int steps = 200000;
	double tau = 0, dt = (t1 - t0) / steps;
	for (int i = 0; i < steps; i++) {
		double t = t0 + (i + 0.5) * dt, p[3] = { o[0] + t * w[0], o[1] + t * w[1], o[2] + t * w[2] };
		for (uint32_t m = 0; m < n; m++) {
			if (f[m].bounded) {
				int in = 1;
				for (int k = 0; k < 3; k++) {
					const double *r = f[m].to_box + 4 * k;
					double l = r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + r[3];
					in &= l >= -1 && l <= 1;
				}
				if (!in)
					continue;
			}
			double s = f[m].sigma_t;
			if (f[m].height > 0)
				s *= exp(-(p[1] - f[m].y0) / f[m].height);
			tau += s * dt;
		}
	}
	return tau;
}

static void unit(double w[3])
{
	double l = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
	for (int k = 0; k < 3; k++)
		w[k] /= l;
}

/* A box fog: world -> local of a box turned by angle about y, half extents h, centre c. */
static kp_bake_fog box_fog(double sigma, double angle, const double h[3], const double c[3])
{
	kp_bake_fog f = { .sigma_t = sigma, .albedo = { 1, 1, 1 }, .bounded = true };
	double cs = cos(angle), sn = sin(angle);
	/* local = R^T (p - c) / h, R about y */
	double rt[3][3] = { { cs, 0, -sn }, { 0, 1, 0 }, { sn, 0, cs } };
	for (int k = 0; k < 3; k++) {
		double off = 0;
		for (int j = 0; j < 3; j++) {
			f.to_box[4 * k + j] = rt[k][j] / h[k];
			off += rt[k][j] * c[j];
		}
		f.to_box[4 * k + 3] = -off / h[k];
	}
	return f;
}

static void optical_depth(void)
{
	double o[3] = { 0.3, -0.4, 0.2 }, w[3] = { 0.6, 0.35, -0.7 };
	unit(w);
	kp_bake_fog homo = { .sigma_t = 0.7, .albedo = { 1, 1, 1 } };
	kp_bake_fog fall = { .sigma_t = 0.9, .albedo = { 1, 1, 1 }, .height = 0.8, .y0 = 0.5 };
	double h[3] = { 1.5, 0.7, 0.9 }, c[3] = { 1.2, 0.1, -0.6 };
	kp_bake_fog box = box_fog(1.3, 0.5, h, c);
	kp_bake_fog boxfall = box;
	boxfall.height = 0.4;
	boxfall.y0 = -0.2;
	kp_bake_fog all[4] = { homo, fall, box, boxfall };
	const kp_bake_fog *cases[] = { &homo, &fall, &box, &boxfall, all };
	const uint32_t counts[] = { 1, 1, 1, 1, 4 };
	const char *names[] = { "homogeneous", "height falloff", "turned box", "box with falloff", "all four" };
	for (int i = 0; i < 5; i++) {
		double got = kp_fog_optical_depth(cases[i], counts[i], o, w, 0.2, 3.7);
		double want = quad_depth(cases[i], counts[i], o, w, 0.2, 3.7);
		printf("optical depth, %s: %.9f (quadrature %.9f)\n", names[i], got, want);
		CHECKF(fabs(got - want) < 2e-6 * fmax(1, want) && want > 0.05, "%s", names[i]);
	}
	/* a horizontal ray through the falloff (w.y = 0): the linear limit */
	double wh[3] = { 1, 0, 0 };
	CHECK_NEAR(kp_fog_optical_depth(&fall, 1, o, wh, 0, 2), 0.9 * exp(-(-0.4 - 0.5) / 0.8) * 2, 1e-12);
	/* to the sky: upward through the falloff in closed form, infinite when homogeneous or
	 * downward; a box ends it */
	double up[3] = { 0.2, 0.8, 0.1 };
	unit(up);
	double want = 0.9 * 0.8 / up[1] * exp(-(o[1] - 0.5) / 0.8);
	CHECK_NEAR(kp_fog_optical_depth(&fall, 1, o, up, 0, INFINITY), want, 1e-12 * want);
	CHECK(kp_fog_optical_depth(&fall, 1, o, wh, 0, INFINITY) == INFINITY);
	CHECK(kp_fog_optical_depth(&homo, 1, o, up, 0, INFINITY) == INFINITY);
	CHECK(kp_fog_transmittance(&homo, 1, o, up, 0, INFINITY) == 0);
	double bsky = kp_fog_optical_depth(&box, 1, o, w, 0, INFINITY);
	CHECK_NEAR(bsky, quad_depth(&box, 1, o, w, 0, 20), 2e-5);
	/* no medium, a box missed: nothing */
	double away[3] = { -1, 0, 0 };
	CHECK(kp_fog_optical_depth(&box, 1, (double[]){ -3, 0, 0 }, away, 0, INFINITY) == 0);
}

/* Uniform S (every node c, all valid): what a segment brings is T end + albedo (1 - T) c for
 * the total transmittance T, whatever the taps, falloffs and boxes; A scatters with the
 * albedo's luminance. */
static void segment_uniform(void)
{
	kf_aabb b = { { -2, -2, -2 }, { 2, 2, 2 } };
	kp_fog_grid g;
	kp_fog_grid_init(&g, &b, 0.05);
	CHECK(g.n[0] == KP_FOG_GRID_CELLS + 1 && fabs(g.h - 0.1) < 1e-12);
	float *src = malloc(sizeof(float) * 4 * g.count);
	REQUIRE(src);
	const float cval[4] = { 0.7f, 1.3f, 0.2f, 0.9f };
	for (uint64_t j = 0; j < g.count; j++)
		memcpy(src + 4 * j, cval, sizeof cval);
	kp_bake_fog f[2] = { { .sigma_t = 0.6, .albedo = { 0.9f, 0.5f, 0.3f }, .height = 1.1, .y0 = 0.3 } };
	double h[3] = { 0.8, 0.8, 0.8 }, c[3] = { 0.5, 0, 0 };
	f[1] = box_fog(1.0, 0.3, h, c);
	memcpy(f[1].albedo, f[0].albedo, sizeof f[0].albedo); /* one albedo: the mix is it too */
	double o[3] = { -0.3, 0.2, 0.1 }, w[3] = { 0.7, -0.2, 0.4 };
	unit(w);
	const float end[4] = { 2.0f, 0.5f, 1.0f, 0.25f };
	double worst = 0;
	for (int seg = 0; seg < 3; seg++) {
		double len = seg == 0 ? 0.05 : seg == 1 ? 1.7 : 30; /* under a cell, a few, past the grid */
		float out[4];
		kp_fog_segment(f, 2, &g, src, NULL, o, w, len, 0.37, end, out);
		double T = kp_fog_transmittance(f, 2, o, w, 0, len);
		float lum = kp_luminance(f[0].albedo);
		for (int ch = 0; ch < 4; ch++) {
			double a = ch < 3 ? f[0].albedo[ch] : lum;
			double want = T * end[ch] + a * (1 - T) * cval[ch];
			worst = fmax(worst, fabs(out[ch] - want) / want);
		}
		CHECK(T < 0.99);
	}
	printf("segment through uniform S: worst relative error %.2g\n", worst);
	CHECK(worst < 1e-6);
	/* nothing in the way: the end's own bytes */
	kp_bake_fog none = { .sigma_t = 0.5, .albedo = { 1, 1, 1 }, .bounded = true };
	none.to_box[0] = none.to_box[5] = none.to_box[10] = 1;
	none.to_box[3] = 10; /* the box [-11, -9] along x */
	float out[4];
	kp_fog_segment(&none, 1, &g, src, NULL, o, w, INFINITY, 0.5, end, out);
	CHECK(memcmp(out, end, sizeof out) == 0);
	free(src);
}

/* Only the nodes fog.h marks read are ever read: with the unread ones' S NaN, segments in every
 * direction from in and around a closed room and a turned one-sided card, out past the grid
 * too (the clamp onto its faces, edges and corners), all come out as through a uniform S. */
static void read_nodes(void)
{
	kp_oracle_case c = { 0 };
	uint32_t m = kp_oracle_add_material(&c, 0.5f, 0.5f, 0.5f, 0, 0, 0, false);
	kp_oracle_add_box(&c, (double[]){ -1.03, -0.97, -1.01 }, (double[]){ 0.98, 1.02, 1.04 }, m, true);
	const double cs = cos(0.4), sn = sin(0.4);
	for (int a = 0; a < 3; a++)
		for (int b = 0; b < 3; b++) /* a 3 x 3 tessellated card, turned about y, off the grid */
			kp_oracle_add_quad(&c, (double[]){ 2.03 + 0.5 * a * sn, -0.71 + 0.5 * b, 0.07 + 0.5 * a * cs },
				(double[]){ 0, 0.5, 0 }, (double[]){ 0.5 * sn, 0, 0.5 * cs }, m, 0);
	kp_oracle_set_region(&c, 0.6);
	REQUIRE(!c.failed);
	kp_fog_grid g;
	kp_fog_grid_init(&g, &c.scene.region, 0.1);
	kp_bvh bvh;
	kf_error err = { 0 };
	REQUIRE(kp_bvh_build(c.scene.tris, c.scene.tri_count, &bvh, &err) == 0);
	kp_fog_nodes nd;
	REQUIRE(kp_fog_nodes_make(&c.scene, &bvh, &g, 2, NULL, &nd, &err) == 0);
	const float cval[4] = { 0.7f, 1.3f, 0.2f, 0.9f };
	float *src = malloc(sizeof(float) * 4 * nd.count);
	REQUIRE(src);
	uint32_t unread = 0, backed_read = 0;
	for (uint32_t j = 0; j < nd.count; j++) {
		unread += !nd.read[j];
		backed_read += nd.read[j] && nd.backs[j] > 0;
		for (int ch = 0; ch < 4; ch++)
			src[4 * j + ch] = nd.read[j] ? cval[ch] : NAN;
	}
	CHECK(unread > nd.count / 10); /* the room's walls and the card leave many out */
	CHECK(backed_read > 0);        /* and some cells read only backed nodes */
	kp_bake_fog f = { .sigma_t = 0.4, .albedo = { 0.9f, 0.5f, 0.3f } };
	const float end[4] = { 2.0f, 0.5f, 1.0f, 0.25f };
	uint64_t st = 77;
	double worst = 0;
	uint32_t bad = 0;
	const kf_aabb *r = &c.scene.region;
	const double rlo[3] = { r->lo.x, r->lo.y, r->lo.z }, rhi[3] = { r->hi.x, r->hi.y, r->hi.z };
	for (int i = 0; i < 4000; i++) {
		double o[3], w[3];
		for (int k = 0; k < 3; k++) {
			double lo = rlo[k] - 0.5, hi = rhi[k] + 0.5;
			o[k] = lo + (hi - lo) * ss_unit(&st);
			w[k] = 2 * ss_unit(&st) - 1;
		}
		unit(w);
		double len = i % 4 == 0 ? INFINITY : 6 * ss_unit(&st);
		float out[4];
		kp_fog_segment(&f, 1, &g, src, nd.backs, o, w, len, ss_unit(&st), end, out);
		double T = kp_fog_transmittance(&f, 1, o, w, 0, len);
		float lum = kp_luminance(f.albedo);
		for (int ch = 0; ch < 4; ch++) {
			double a = ch < 3 ? f.albedo[ch] : lum;
			double want = T * end[ch] + a * (1 - T) * cval[ch];
			double e = fabs(out[ch] - want) / fmax(want, 1e-3);
			if (!(e <= 1e-5))
				bad++;
			worst = fmax(worst, isfinite(e) ? e : INFINITY);
		}
	}
	printf("read nodes: %u of %u unread (%u read ones meet a back face); 4000 segments through NaN "
		"at the unread: worst %.2g, %u off\n", unread, nd.count, backed_read, worst, bad);
	CHECK(bad == 0);
	free(src);
	kp_fog_nodes_free(&nd);
	kp_bvh_free(&bvh);
	kp_oracle_case_free(&c);
}

/* ---- bakes against the path tracer ---- */

static float *bake(const kp_oracle_case *c, uint32_t rays, double spacing, uint32_t threads,
	kp_bake_stats *st)
{
	float *sh = malloc(sizeof(float) * 16 * c->point_count);
	if (!sh)
		return NULL;
	kp_bake_options o = { .rays = rays, .surfel_spacing = spacing, .threads = threads, .seed = 3 };
	kf_error err = { 0 };
	if (kp_bake_cpu(&c->scene, c->points, c->point_count, &o, sh, st, &err) != 0) {
		fprintf(stderr, "bake: %s\n", err.msg);
		free(sh);
		return NULL;
	}
	return sh;
}

static float *trace(const kp_oracle_case *c, const kp_oracle_medium *m, uint32_t samples, float **se)
{
	float *sh = malloc(sizeof(float) * 16 * c->point_count);
	*se = malloc(sizeof(float) * 16 * c->point_count);
	if (!sh || !*se)
		return NULL;
	kp_oracle_options o = { .samples = samples, .seed = 11, .medium = m, .std_error = *se };
	kf_error err = { 0 };
	if (kp_oracle_sh(&c->scene, c->points, c->point_count, &o, sh, &err) != 0) {
		fprintf(stderr, "oracle: %s\n", err.msg);
		return NULL;
	}
	return sh;
}

static void furnace(void)
{
	kp_oracle_case c = { 0 };
	float a[3] = { 0.2f, 0.5f, 0.8f };
	uint32_t m = kp_oracle_add_material(&c, a[0], a[1], a[2], 1, 1, 1, false);
	kp_oracle_add_box(&c, (double[]){ -1, -1, -1 }, (double[]){ 1, 1, 1 }, m, true);
	kp_oracle_add_point(&c, 0, 0, 0);
	kp_oracle_add_point(&c, 0.5, -0.3, 0.7);
	kp_oracle_set_region(&c, 0.5);
	REQUIRE(!c.failed);
	kp_bake_stats st;
	const uint32_t rays = bs_sanitized() ? 64 : 256;
	float *plain = bake(&c, rays, 0.1, 0, &st);
	/* a wad's fog (all of space) with a height falloff, conservative */
	kp_bake_fog fog = { .sigma_t = 0.6, .albedo = { 1, 1, 1 }, .height = 0.9, .y0 = -0.5 };
	c.scene.fogs = &fog;
	c.scene.fog_count = 1;
	float *fogged = bake(&c, rays, 0.1, 0, &st);
	REQUIRE(plain && fogged);
	double worst = 0, worst_plain = 0, worst_l1 = 0;
	for (uint32_t p = 0; p < 2; p++)
		for (int ch = 0; ch < 3; ch++) {
			double want = 4 * PI * Y0 / (1 - a[ch]);
			worst = fmax(worst, fabs(fogged[p * 16 + ch] - want) / want);
			worst_plain = fmax(worst_plain, fabs(plain[p * 16 + ch] - want) / want);
			for (int k = 1; k < 4; k++)
				worst_l1 = fmax(worst_l1, fabs(fogged[p * 16 + 4 * k + ch]) / want);
		}
	for (uint32_t p = 0; p < 2; p++)
		printf("  point %u: fogged %.4f %.4f %.4f, plain %.4f %.4f %.4f\n", p, fogged[p * 16], fogged[p * 16 + 1],
			fogged[p * 16 + 2], plain[p * 16], plain[p * 16 + 1], plain[p * 16 + 2]);
	printf("fog-filled furnace: band 0 within %.2f%% of Le / (1 - a) (fog-free bake %.2f%%), band 1 "
		"%.2f%% of band 0\n", 100 * worst, 100 * worst_plain, 100 * worst_l1);
	CHECK(worst < 0.015 + worst_plain); /* the fog adds at most 1.5% to the baker's own error */
	CHECK(worst_l1 < 0.01);
	/* what a runtime fog reads from the baked SH (formats/sampler.h kf_fog_inscatter): the
	 * fluence over 4 pi, here the room's uniform radiance Le / (1 - a) */
	double worst_fog = 0;
	for (uint32_t p = 0; p < 2; p++) {
		double fi[3];
		kf_fog_inscatter(fogged + p * 16, NULL, fi);
		for (int ch = 0; ch < 3; ch++)
			worst_fog = fmax(worst_fog, fabs(fi[ch] * (1 - a[ch]) - 1));
	}
	printf("runtime fog's in-scatter from the baked SH: within %.2f%% of Le / (1 - a)\n", 100 * worst_fog);
	CHECK(worst_fog < 0.015 + worst_plain);
	/* a grey fog that absorbs half of what it meets: against the path tracer */
	kp_bake_fog grey = { .sigma_t = 1.5, .albedo = { 0.5f, 0.5f, 0.5f } };
	c.scene.fogs = &grey;
	float *gb = bake(&c, rays, 0.1, 0, &st);
	const kp_oracle_medium gm = { .sigma_t = 1.5, .albedo = { 0.5, 0.5, 0.5 }, .lo = { -2, -2, -2 },
		.hi = { 2, 2, 2 } };
	float *se = NULL, *gt = trace(&c, &gm, bs_sanitized() ? 16384 : 65536, &se);
	REQUIRE(gb && gt);
	double gworst = 0;
	for (uint32_t p = 0; p < 2; p++)
		for (int ch = 0; ch < 3; ch++) {
			double e = fabs(gb[p * 16 + ch] - gt[p * 16 + ch]) / gt[p * 16 + ch];
			gworst = fmax(gworst, e);
			CHECK(gt[p * 16 + ch] < 0.9 * 4 * PI * Y0 / (1 - a[ch])); /* the fog matters */
		}
	printf("grey fog furnace: band 0 within %.2f%% of the path tracer (its se %.2f%%)\n", 100 * gworst,
		100 * se[0] / gt[0]);
	CHECK(gworst < 0.03);
	c.scene.fogs = NULL;
	c.scene.fog_count = 0;
	free(plain);
	free(fogged);
	free(gb);
	free(gt);
	free(se);
	kp_oracle_case_free(&c);
}

/* The fog-filled furnace as artists' meshes come: every face split by 60 random insertions
 * (slivers and fans of all shapes), the room turned and moved off the grid, filled by a height
 * fog of all space and a box of fog across part of it, both conservative: the answer is still
 * Le / (1 - a), and no sky comes in through the seams or the fog. */
static void furnace_tessellated(void)
{
	kp_bake_scene s = { 0 };
	const float a[3] = { 0.3f, 0.6f, 0.8f };
	uint32_t m = bs_material(&s, a[0], a[1], a[2], 1, 1, 1, false);
	const double lo[3] = { -1, -1, -1 }, hi[3] = { 1, 1, 1 };
	ss_xf x;
	ss_random(&x, 5, 3.0);
	ss_room(&s, &x, lo, hi, SS_RANDOM, 60, 77, m);
	double r = sqrt(3.0) + 0.1;
	bs_region(&s, x.t[0] - r, x.t[1] - r, x.t[2] - r, x.t[0] + r, x.t[1] + r, x.t[2] + r);
	const double local[4][3] = { { 0, 0, 0 }, { 0.5, -0.4, 0.3 }, { -0.6, 0.2, -0.5 }, { 0.1, 0.6, 0.55 } };
	double pts[12];
	for (int p = 0; p < 4; p++)
		ss_point(&x, local[p], pts + 3 * p);
	const uint32_t rays = bs_sanitized() ? 64 : 256;
	kp_bake_options o = { .rays = rays, .surfel_spacing = 0.1, .seed = 9 };
	float plain[64], fogged[64];
	kf_error err = { 0 };
	REQUIRE(kp_bake_cpu(&s, pts, 4, &o, plain, NULL, &err) == 0);
	kp_bake_fog fog[2] = {
		{ .sigma_t = 0.6, .albedo = { 1, 1, 1 }, .height = 0.9, .y0 = x.t[1] - 0.5 },
		{ .sigma_t = 0.8, .albedo = { 1, 1, 1 }, .bounded = true },
	};
	/* the box: half extents 0.6, centred 0.3 m off the room's centre along x, world axes */
	for (int k = 0; k < 3; k++) {
		double c = x.t[k] + (k == 0 ? 0.3 : 0);
		fog[1].to_box[4 * k + k] = 1 / 0.6;
		fog[1].to_box[4 * k + 3] = -c / 0.6;
	}
	s.fogs = fog;
	s.fog_count = 2;
	REQUIRE(kp_bake_cpu(&s, pts, 4, &o, fogged, NULL, &err) == 0);
	double worst = 0, worst_plain = 0, sky = 0;
	for (int p = 0; p < 4; p++) {
		for (int ch = 0; ch < 3; ch++) {
			double want = 4 * PI * Y0 / (1 - a[ch]);
			worst = fmax(worst, fabs(fogged[p * 16 + ch] - want) / want);
			worst_plain = fmax(worst_plain, fabs(plain[p * 16 + ch] - want) / want);
		}
		sky = fmax(sky, fabs(fogged[p * 16 + 3]) / (4 * PI * Y0));
	}
	printf("fog-filled furnace of %u triangles, turned and moved: band 0 within %.2f%% of Le / (1 - a) "
		"(fog-free %.2f%%), sky %.2g of an open sky's\n", s.tri_count, 100 * worst, 100 * worst_plain, sky);
	CHECK(s.tri_count > 600);
	CHECK(worst < 0.015 + worst_plain);
	CHECK(sky < 1e-3);
	s.fogs = NULL;
	s.fog_count = 0;
	kp_bake_scene_free(&s);
}

static void sun_beam(void)
{
	kp_oracle_case c = { 0 };
	kp_bake_fog fog;
	double lo[3], hi[3];
	REQUIRE(kp_oracle_scene_fog_room(&c, &fog, lo, hi) == 0);
	/* the path tracer's own medium: the same box and values */
	const kp_oracle_medium om = { .sigma_t = fog.sigma_t, .albedo = { fog.albedo[0], fog.albedo[1],
		fog.albedo[2] }, .lo = { lo[0], lo[1], lo[2] }, .hi = { hi[0], hi[1], hi[2] } };
	kp_bake_stats st;
	c.scene.fogs = &fog;
	c.scene.fog_count = 1;
	/* the same bytes at 1 and 2 threads (few rays: twice) */
	float *d1 = bake(&c, 48, 0.1, 1, &st), *d2 = bake(&c, 48, 0.1, 2, &st);
	REQUIRE(d1 && d2);
	CHECK(memcmp(d1, d2, sizeof(float) * 16 * c.point_count) == 0);
	free(d1);
	free(d2);
	if (bs_sanitized()) { /* a 512-ray bake and the path tracer there take minutes */
		printf("sun beam against the path tracer: not under the sanitizers\n");
		kp_oracle_case_free(&c);
		return;
	}
	float *b1 = bake(&c, 512, 0.1, 0, &st);
	printf("beam room: %llu surfels, %.1f s\n", (unsigned long long)st.surfels, st.seconds);
	c.scene.fogs = NULL;
	c.scene.fog_count = 0;
	float *dark = bake(&c, 512, 0.1, 0, &st); /* no fog: how much the fog changes */
	float *se = NULL, *pt = trace(&c, &om, 32768, &se);
	REQUIRE(dark && b1 && pt);
	double worst = 0, sum = 0, worst_se = 0, worst_a = 0, worst_ase = 0, changed = 0;
	for (uint32_t p = 0; p < c.point_count; p++)
		for (int ch = 0; ch < 4; ch++) {
			double want = pt[p * 16 + ch], got = b1[p * 16 + ch];
			double e = fabs(got - want) / want;
			if (ch == 3) {
				worst_a = fmax(worst_a, e);
				worst_ase = fmax(worst_ase, se[p * 16 + ch] / want);
				continue;
			}
			worst = fmax(worst, e);
			sum += e;
			worst_se = fmax(worst_se, se[p * 16 + ch] / want);
			changed = fmax(changed, fabs(dark[p * 16 + ch] - want) / want);
			if (e > 0.05)
				printf("  point %u (%.2f %.2f %.2f) ch %d: bake %.4f, path tracer %.4f (se %.4f)\n", p,
					c.points[p * 3], c.points[p * 3 + 1], c.points[p * 3 + 2], ch, got, want,
					se[p * 16 + ch]);
		}
	printf("sun beam through fog: band 0 RGB within %.2f%% of the path tracer (mean %.2f%%, its se "
		"at most %.2f%%), A within %.2f%% (se at most %.2f%%); without the fog %.0f%% off\n",
		100 * worst, 100 * sum / (3 * c.point_count), 100 * worst_se, 100 * worst_a,
		100 * worst_ase, 100 * changed);
	CHECK(worst < 0.05);
	CHECK(worst_a < 0.07);
	CHECK(changed > 0.3); /* the fog is most of the light in the room */
	free(dark);
	free(b1);
	free(pt);
	free(se);
	kp_oracle_case_free(&c);
}

/* A reflection probe in the fog room (pipeline/bake/probe.h): its cube's band 0 against the
 * path tracer's SH at the capture point, where the fog is most of what it sees; and the same
 * cube shaded as if there were no fog, which is far off. */
static void probe_in_fog(void)
{
	kp_oracle_case c = { 0 };
	kp_bake_fog fog;
	double lo[3], hi[3];
	REQUIRE(kp_oracle_scene_fog_room(&c, &fog, lo, hi) == 0);
	c.scene.fogs = &fog;
	c.scene.fog_count = 1;
	const double pos[3] = { -0.4, 1.4, 0.3 };
	const uint32_t e = 16;
	kp_bvh bvh;
	kf_error err = { 0 };
	REQUIRE(kp_bvh_build(c.scene.tris, c.scene.tri_count, &bvh, &err) == 0);
	kp_probe_view v;
	REQUIRE(kp_probe_view_make(&c.scene, &bvh, pos, e, 0.1, NULL, &v, &err) == 0);
	CHECK(v.capture == (int32_t)v.point_count - 1);
	const uint32_t rays = bs_sanitized() ? 64 : 512;
	float *sh = malloc(sizeof(float) * 16 * v.point_count), *rgba = malloc(sizeof(float) * 4 * 6 * e * e);
	REQUIRE(sh && rgba);
	kp_bake_options o = { .rays = rays, .surfel_spacing = 0.1, .seed = 3 };
	REQUIRE(kp_bake_cpu(&c.scene, v.points, v.point_count, &o, sh, NULL, &err) == 0);
	kp_probe_shade(&v, sh, NULL, rgba);
	float cube[4][3], clear[4][3];
	kp_probe_project(rgba, e, cube);
	kp_probe_view plain = v; /* the texels as if the fog were not there */
	plain.capture = -1;
	kp_probe_shade(&plain, sh, NULL, rgba);
	kp_probe_project(rgba, e, clear);
	const kp_oracle_medium om = { .sigma_t = fog.sigma_t, .albedo = { fog.albedo[0], fog.albedo[1],
		fog.albedo[2] }, .lo = { lo[0], lo[1], lo[2] }, .hi = { hi[0], hi[1], hi[2] } };
	kp_oracle_case one = c;
	one.points = (double *)pos;
	one.point_count = 1;
	float *se = NULL, *pt = trace(&one, &om, bs_sanitized() ? 16384 : 131072, &se);
	REQUIRE(pt);
	double worst = 0, off = 0;
	for (int ch = 0; ch < 3; ch++) {
		worst = fmax(worst, fabs(cube[0][ch] - pt[ch]) / pt[ch]);
		off = fmax(off, fabs(clear[0][ch] - pt[ch]) / pt[ch]);
	}
	printf("probe in fog: cube band 0 %.4f %.4f %.4f, path tracer %.4f %.4f %.4f (se %.2f%%): within "
		"%.2f%%; the cube without the fog %.0f%% off\n", cube[0][0], cube[0][1], cube[0][2], pt[0], pt[1],
		pt[2], 100 * se[0] / pt[0], 100 * worst, 100 * off);
	const float *cap = sh + 16 * (size_t)v.capture;
	printf("  the bake's own SH at the capture point: %.4f %.4f %.4f\n", cap[0], cap[1], cap[2]);
	if (!bs_sanitized())
		CHECK(worst < 0.05);
	CHECK(off > 0.2);
	free(sh);
	free(rgba);
	free(pt);
	free(se);
	kp_probe_view_free(&v);
	kp_bvh_free(&bvh);
	c.scene.fogs = NULL;
	c.scene.fog_count = 0;
	kp_oracle_case_free(&c);
}

/* Open-air fog beside a one-sided card seen from behind (a sign, a leaf card: glTF's default is
 * one-sided): nearly every fog node behind it meets the card's back within its 32 rays. Where
 * a whole cell's nodes do, S comes from the least-backed of them (fog.h); when they were left
 * out, S there was 0 and the fog behind the card black: 76% dark in RGB, 39% in A. Against the
 * path tracer, band 0 behind, beside, below and in front of the card: RGB within 10% (7.5%
 * measured on the turned, tessellated card; 8.0% on one of two triangles in a grid plane; what
 * remains: a segment that ends on a back face brings no in-scatter, and a cell across the card
 * reads its front's nodes for taps behind it), A within 5% (4.2%). */
static void card(void)
{
	kp_oracle_case c = { 0 };
	uint32_t m = kp_oracle_add_material(&c, 0.6f, 0.6f, 0.6f, 0, 0, 0, false);
	/* 2 x 2 m as artists' cards come: 4 x 4 quads, turned 0.35 rad about y and off the fog
	 * grid; its front faces n. Everything below is placed in the card's frame (n, up, t). */
	const double th = 0.35, ctr[3] = { 0.07, 2.03, -0.05 };
	const double n[3] = { cos(th), 0, -sin(th) }, up[3] = { 0, 1, 0 }, t[3] = { sin(th), 0, cos(th) };
#define CARD_AT(a, b, e, out) \
	for (int k_ = 0; k_ < 3; k_++) (out)[k_] = ctr[k_] + (a) * n[k_] + (b) * up[k_] + (e) * t[k_]
	for (int i = 0; i < 4; i++)
		for (int j = 0; j < 4; j++) {
			double q[3];
			CARD_AT(0, -1 + 0.5 * i, -1 + 0.5 * j, q);
			kp_oracle_add_quad(&c, q, (double[]){ 0, 0.5, 0 }, (double[]){ 0.5 * t[0], 0, 0.5 * t[2] }, m, 0);
		}
	kp_bake_light sun = { .type = KF_LIGHT_DIRECTIONAL, .color = { 1, 1, 1 }, .intensity = 10 };
	for (int k = 0; k < 3; k++)
		sun.direction[k] = (float)(-0.5 * n[k] - 0.866 * up[k]);
	kp_oracle_add_light(&c, &sun);
	/* behind (n < 0), beside, in front, below */
	const double pts[][3] = { { -0.5, 0, 0 }, { -1.0, -0.5, 0.4 }, { -1.4, 0.5, -0.3 },
		{ -0.7, 0.2, 0.8 }, { 0.8, 0, 0 }, { -0.8, -1.7, 0 }, { -0.6, 0, 1.6 } };
	for (size_t i = 0; i < sizeof pts / sizeof pts[0]; i++) {
		double q[3];
		CARD_AT(pts[i][0], pts[i][1], pts[i][2], q);
		kp_oracle_add_point(&c, q[0], q[1], q[2]);
	}
#undef CARD_AT
	kp_oracle_set_region(&c, 2);
	REQUIRE(!c.failed);
	const kf_aabb *r = &c.scene.region; /* the fog box: the region */
	const double lo[3] = { r->lo.x, r->lo.y, r->lo.z }, hi[3] = { r->hi.x, r->hi.y, r->hi.z };
	kp_bake_fog fog = { .sigma_t = 0.3, .albedo = { 0.9f, 0.9f, 0.9f }, .bounded = true };
	for (int k = 0; k < 3; k++) {
		double half = 0.5 * (hi[k] - lo[k]), mid = 0.5 * (hi[k] + lo[k]);
		fog.to_box[4 * k + k] = 1 / half;
		fog.to_box[4 * k + 3] = -mid / half;
	}
	fog.bounds = (kf_aabb){ { lo[0], lo[1], lo[2] }, { hi[0], hi[1], hi[2] } };
	const kp_oracle_medium om = { .sigma_t = fog.sigma_t, .albedo = { 0.9, 0.9, 0.9 },
		.lo = { lo[0], lo[1], lo[2] }, .hi = { hi[0], hi[1], hi[2] } };
	c.scene.fogs = &fog;
	c.scene.fog_count = 1;
	kp_bake_stats st;
	float *b = bake(&c, bs_sanitized() ? 32 : 512, 0.1, 0, &st);
	REQUIRE(b);
	if (bs_sanitized()) { /* the same code paths; the path tracer and the bound need 512 rays */
		printf("fog beside a one-sided card: baked at 32 rays, not compared under the sanitizers\n");
		free(b);
		kp_oracle_case_free(&c);
		return;
	}
	float *se = NULL, *pt = trace(&c, &om, 32768, &se);
	REQUIRE(pt);
	double worst = 0, worst_a = 0, worst_se = 0;
	for (uint32_t p = 0; p < c.point_count; p++)
		for (int ch = 0; ch < 4; ch++) {
			double want = pt[p * 16 + ch], got = b[p * 16 + ch];
			double e = fabs(got - want) / want;
			if (ch == 3)
				worst_a = fmax(worst_a, e);
			else
				worst = fmax(worst, e);
			worst_se = fmax(worst_se, se[p * 16 + ch] / want);
			if (e > 0.05)
				printf("  point %u (%.2f %.2f %.2f) ch %d: bake %.4f, path tracer %.4f (se %.4f)\n", p,
					c.points[p * 3], c.points[p * 3 + 1], c.points[p * 3 + 2], ch, got, want,
					se[p * 16 + ch]);
		}
	printf("fog beside a one-sided card: band 0 RGB within %.2f%% of the path tracer, A within "
		"%.2f%% (its se at most %.2f%%)\n", 100 * worst, 100 * worst_a, 100 * worst_se);
	CHECK(worst < 0.10);
	CHECK(worst_a < 0.05);
	free(b);
	free(pt);
	free(se);
	kp_oracle_case_free(&c);
}

int main(void)
{
	optical_depth();
	segment_uniform();
	read_nodes();
	furnace();
	furnace_tessellated();
	sun_beam();
	probe_in_fog();
	card();
	return test_finish();
}
