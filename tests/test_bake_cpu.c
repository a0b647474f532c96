/* test_bake_cpu.c - the CPU reference baker against analytic answers: furnace, ground plane
 * under the sky, parallel emissive plates, a sun-lit plate, two-sided plates, determinism
 * across thread counts and link paths, cancellation. Prints the measured errors. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bake_scenes.h"
#include "pipeline/bake/bake.h"
#include "pipeline/bake/cpu/bake_cpu.h"
#include "formats/shmath.h"
#include "test.h"

#define Y0 KF_SH_Y0
#define Y1 KF_SH_Y1

static float *bake(const kp_bake_scene *s, const double *pts, uint32_t n, const kp_bake_options *o,
	const kp_bake_cpu_tuning *tune, kp_bake_stats *st)
{
	float *sh = calloc((size_t)n * 16 + 1, sizeof(float));
	kf_error err = { 0 };
	kp_bake_cpu_tuning env_tune = { 0 };
	if (!tune && getenv("KILN_TEST_TEXEL_RATIO")) { /* experiments only */
		env_tune.texel_ratio = atof(getenv("KILN_TEST_TEXEL_RATIO"));
		tune = &env_tune;
	}
	kp_bake_stats local;
	int rc = kp_bake_cpu_tuned(s, pts, n, o, tune, sh, st ? st : &local, &err);
	CHECKF(rc == 0, "bake failed: %s", err.msg);
	return sh;
}

/* ---- furnace: closed emissive box ---- */

static void furnace(double albedo, uint32_t bounces, double tol_rel)
{
	kp_bake_scene s = { 0 };
	const float le[3] = { 1.0f, 0.5f, 0.25f };
	uint32_t m = bs_material(&s, (float)albedo, (float)albedo, (float)albedo, le[0], le[1], le[2], false);
	double lo[3] = { -2, -2, -2 }, hi[3] = { 2, 2, 2 };
	bs_box_inward(&s, lo, hi, m);
	bs_region(&s, -2.05, -2.05, -2.05, 2.05, 2.05, 2.05);
	const double pts[] = { 0, 0, 0, 0.7, -0.5, 0.3, -1, 1, 0.5, 1, 1, -1, -0.9, -0.8, -1.0 };
	uint32_t np = 5;
	kp_bake_options o = { .rays = 512, .surfel_spacing = 0.1, .bounces = bounces, .threads = 2 };
	kp_bake_stats st;
	float *sh = bake(&s, pts, np, &o, NULL, &st);
	double worst = 0, worst_b1 = 0, worst_a = 0, worst_vs_finite = 0;
	uint32_t B = bounces == KP_BOUNCES_NONE ? 0 : bounces;
	for (uint32_t p = 0; p < np; p++) {
		const float *q = sh + p * 16;
		for (int ch = 0; ch < 3; ch++) {
			double want = M_PI * le[ch] / (1 - albedo);
			double want_b = M_PI * le[ch] * (1 - pow(albedo, B + 1)) / (1 - albedo);
			const double normals[6][3] = { { 1, 0, 0 }, { -1, 0, 0 }, { 0, 1, 0 }, { 0, -1, 0 }, { 0, 0, 1 }, { 0, 0, -1 } };
			for (int k = 0; k < 6; k++) {
				double e = kf_sh_irradiance_of(q, ch, normals[k]);
				worst = fmax(worst, fabs(e / want - 1));
				worst_vs_finite = fmax(worst_vs_finite, fabs(e / want_b - 1));
			}
			for (int c = 1; c < 4; c++)
				worst_b1 = fmax(worst_b1, fabs(q[c * 4 + ch]) / q[ch]);
		}
		worst_a = fmax(worst_a, fabs(q[3]) / sqrt(M_PI));
		for (int c = 1; c < 4; c++)
			worst_a = fmax(worst_a, fabs(q[c * 4 + 3]) / sqrt(M_PI));
	}
	printf("furnace a=%.2f bounces=%u: %llu surfels, %llu directions, %.2f s; worst irradiance "
		"error vs pi Le/(1-a) %.4f%% (vs %u-bounce value %.4f%%), band1/band0 %.5f, "
		"A/sqrt(pi) %.5f\n", albedo, B, (unsigned long long)st.surfels,
		(unsigned long long)st.directions, st.seconds, 100 * worst, B, 100 * worst_vs_finite,
		worst_b1, worst_a);
	CHECKF(worst <= tol_rel, "furnace a=%.2f irradiance error %.5f > %.5f", albedo, worst, tol_rel);
	CHECKF(worst_b1 <= 0.01, "furnace band 1 / band 0 %.5f", worst_b1);
	CHECKF(worst_a < 0.01, "furnace sky leak A/sqrt(pi) %.5f", worst_a);
	free(sh);
	kp_bake_scene_free(&s);
}


/* ---- ground plane under the unit sky ---- */

/* The bake scene's triangles are the whole world (bake.h): the plane is a square of
 * half-width 2R, the region covers only its middle (half-width R) at the surfel spacing and
 * the rest is surfelized coarser with distance (far surfels), so the exact answer at height
 * h over its centre is the sky minus the whole square: A0 = Y0 (4 pi - Omega + a Omega),
 * A_y = Y1 pi F (1 - a), where Omega and F are the square's solid angle and view factor and
 * a the (grey) albedo whose surfels, lit by the full upper sky (irradiance pi), send sky
 * radiance a. An infinite plane gives sqrt(pi) (1 + a) and Y1 pi (1 - a). Tolerance from the
 * direction count: the set puts exactly N of its 2N samples in any hemisphere, so the upper
 * sky is exact; what is left is which samples of the thin band between the horizon and the
 * square's rim (atan(h / 2R) = 2.1 degrees, narrower than the 6-degree sample spacing at
 * N = 512; the far surfels place the rim to within half a cell, 0.1 degree) escape: allow
 * K = 10 samples of weight w = 4 pi / 2N there, i.e. Y0 K w on A0, Y1 K w on A_x and A_z,
 * and Y1 K w sin(rim) on A_y (|w_y| <= sin(rim) in the band). */
static void ground_plane(double albedo)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, (float)albedo, (float)albedo, (float)albedo, 0, 0, 0, false);
	const double R = 20, h = 1.5;
	double c[3] = { -2 * R, 0, -2 * R }, ez[3] = { 0, 0, 4 * R }, ex[3] = { 4 * R, 0, 0 };
	bs_quad(&s, c, ez, ex, m, 0); /* z x x = +y */
	bs_region(&s, -R, -0.5, -R, R, 4, R);
	double pts[] = { 0, h, 0 };
	kp_bake_options o = { .rays = 512, .surfel_spacing = 0.25, .bounces = 1, .threads = 2 };
	kp_bake_stats st;
	float *sh = bake(&s, pts, 1, &o, NULL, &st);
	double om = bs_solid_angle_rect(-2 * R, 2 * R, -2 * R, 2 * R, 0, 0, h);
	double f = bs_view_factor_rect(-2 * R, 2 * R, -2 * R, 2 * R, 0, 0, h);
	double want0 = Y0 * (4 * M_PI - om + albedo * om), wanty = Y1 * M_PI * f * (1 - albedo);
	double w = 4 * M_PI / (2.0 * o.rays), K = 10, rim = atan(h / (2 * R));
	double tol0 = Y0 * K * w, tolxz = Y1 * K * w, toly = Y1 * K * w * sin(rim);
	printf("ground plane a=%.2f (%llu surfels, %.2f s): A0 %.5f want %.5f (err %.3f%%; infinite plane "
		"%.5f), A_y %.5f want %.5f (err %.3f%%), A_x %.5f A_z %.5f, RGB0 %.3g\n", albedo,
		(unsigned long long)st.surfels, st.seconds, sh[3], want0, 100 * (sh[3] / want0 - 1),
		sqrt(M_PI) * (1 + albedo), sh[4 + 3], wanty, 100 * (sh[4 + 3] / wanty - 1), sh[12 + 3],
		sh[8 + 3], sh[0]);
	CHECK_NEAR(sh[3], want0, tol0);
	CHECK_NEAR(sh[4 + 3], wanty, toly);
	CHECK_NEAR(sh[8 + 3], 0, tolxz);
	CHECK_NEAR(sh[12 + 3], 0, tolxz);
	for (int c2 = 0; c2 < 4; c2++)
		CHECK(sh[c2 * 4] == 0 && sh[c2 * 4 + 1] == 0 && sh[c2 * 4 + 2] == 0); /* sky is black in RGB */
	free(sh);
	kp_bake_scene_free(&s);
}

/* ---- parallel emissive plates ---- */

/* A red plate above (y = +c1, facing down) and a green one below (y = -c2, facing up), both
 * 2 x 2 m and black, the point between them off-centre. Per channel only one plate shines, so
 * the band-1 y coefficient is Y1 times the irradiance on a normal facing that plate,
 * Le pi F (F the closed-form view factor summed over four corner rectangles), and band 0 is
 * Y0 Le Omega. Tolerance 5%. The earlier centre-only lists (a ray hit when its texel held
 * any surfel of the plate) fattened the free edges by (t - h cos(theta)) / 2, measured
 * +2.2..3.6% (F) and +4.1..4.7% (Omega); with footprint lists and the exact ray-footprint
 * test it measures -0.2..+0.1%. */
static void parallel_plates(void)
{
	kp_bake_scene s = { 0 };
	uint32_t red = bs_material(&s, 0, 0, 0, 1, 0, 0, false), green = bs_material(&s, 0, 0, 0, 0, 1, 0, false);
	const double c1 = 0.5, c2 = 0.8;
	double top[3] = { -1, c1, -1 }, bot[3] = { -1, -c2, -1 }, ex[3] = { 2, 0, 0 }, ez[3] = { 0, 0, 2 };
	bs_quad(&s, top, ex, ez, red, 0);   /* x x z = -y: faces down */
	bs_quad(&s, bot, ez, ex, green, 0); /* z x x = +y: faces up */
	bs_region(&s, -1.5, -1.5, -1.5, 1.5, 1.5, 1.5);
	const double pts[] = { 0, 0, 0, 0.3, 0.1, -0.2 };
	kp_bake_options o = { .rays = 2048, .surfel_spacing = 0.05, .threads = 2 };
	float *sh = bake(&s, pts, 2, &o, NULL, NULL);
	double worst_f = 0, worst_o = 0;
	for (int p = 0; p < 2; p++) {
		const double *q = pts + p * 3;
		const float *v = sh + p * 16;
		double hr = c1 - q[1], hg = q[1] + c2;
		double fr = bs_view_factor_rect(-1, 1, -1, 1, q[0], q[2], hr);
		double fg = bs_view_factor_rect(-1, 1, -1, 1, q[0], q[2], hg);
		double orr = bs_solid_angle_rect(-1, 1, -1, 1, q[0], q[2], hr);
		double og = bs_solid_angle_rect(-1, 1, -1, 1, q[0], q[2], hg);
		double er = v[4 + 0] / Y1, eg = -v[4 + 1] / Y1; /* irradiance facing each plate */
		printf("plates point %d: E_red %.5f want pi F %.5f (%.3f%%), E_green %.5f want %.5f (%.3f%%), "
			"L0 red %.5f want %.5f (%.3f%%), green %.5f want %.5f (%.3f%%)\n", p, er, M_PI * fr,
			100 * (er / (M_PI * fr) - 1), eg, M_PI * fg, 100 * (eg / (M_PI * fg) - 1), v[0], Y0 * orr,
			100 * (v[0] / (Y0 * orr) - 1), v[1], Y0 * og, 100 * (v[1] / (Y0 * og) - 1));
		worst_f = fmax(worst_f, fmax(fabs(er / (M_PI * fr) - 1), fabs(eg / (M_PI * fg) - 1)));
		worst_o = fmax(worst_o, fmax(fabs(v[0] / (Y0 * orr) - 1), fabs(v[1] / (Y0 * og) - 1)));
		CHECK(v[2] == 0 && v[6] == 0 && v[10] == 0 && v[14] == 0); /* nothing is blue */
	}
	CHECKF(worst_f <= 0.05, "plates irradiance error %.4f", worst_f);
	CHECKF(worst_o <= 0.05, "plates solid angle error %.4f", worst_o);
	free(sh);
	kp_bake_scene_free(&s);
}

/* ---- sun on a plate: outgoing radiance albedo / pi * E through the whole chain ---- */

/* A 2 x 2 m grey plate (albedo 0.6) under a sun of 2 lux tilted 36.87 degrees (so E = 1.6
 * on the plate), direct light only: the point above sees a uniform plate of radiance
 * L = 0.6 * 1.6 / pi, so RGB L0 = Y0 L Omega and L_y = -Y1 L pi F. Tolerance 5% as for the
 * plates (free edges). */
static void sun_plate(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.6f, 0.6f, 0.6f, 0, 0, 0, false);
	double c[3] = { -1, 0, -1 }, ex[3] = { 2, 0, 0 }, ez[3] = { 0, 0, 2 };
	bs_quad(&s, c, ez, ex, m, 0);
	bs_region(&s, -1.5, -1, -1.5, 1.5, 1.5, 1.5);
	kp_bake_light *l = bs_light(&s, KF_LIGHT_DIRECTIONAL);
	l->direction[0] = 0.6; l->direction[1] = -0.8;
	l->intensity = 2;
	const double pts[] = { 0, 0.6, 0 };
	kp_bake_options o = { .rays = 1024, .surfel_spacing = 0.05, .bounces = KP_BOUNCES_NONE, .threads = 2 };
	float *sh = bake(&s, pts, 1, &o, NULL, NULL);
	double L = 0.6 * 1.6 / M_PI;
	double om = bs_solid_angle_rect(-1, 1, -1, 1, 0, 0, 0.6), f = bs_view_factor_rect(-1, 1, -1, 1, 0, 0, 0.6);
	printf("sun plate: L0 %.5f want %.5f (%.3f%%), L_y %.5f want %.5f (%.3f%%)\n", sh[0], Y0 * L * om,
		100 * (sh[0] / (Y0 * L * om) - 1), sh[4], -Y1 * L * M_PI * f, 100 * (sh[4] / (-Y1 * L * M_PI * f) - 1));
	CHECK_NEAR(sh[0], Y0 * L * om, 0.05 * Y0 * L * om);
	CHECK_NEAR(sh[4], -Y1 * L * M_PI * f, 0.05 * Y1 * L * M_PI * f);
	free(sh);
	kp_bake_scene_free(&s);
}

/* ---- a two-sided plate in the open: each side sees its own half-space ---- */

/* Double-sided plate (albedo 0.5) lit from above by 2 lux, one bounce. Its top sends
 * RGB 0.5 * 2 / pi, its bottom nothing, so the point below must bake exactly zero RGB (if a
 * side saw its twin, light would cross the plate); each side sees the whole sky over its
 * hemisphere, so both send sky radiance A = 0.5 and both points get A0 = Y0 (4 pi - Omega +
 * 0.5 Omega). */
static void two_sided_plate(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 0, 0, 0, true);
	double c[3] = { -1, 0, -1 }, ex[3] = { 2, 0, 0 }, ez[3] = { 0, 0, 2 };
	bs_quad(&s, c, ez, ex, m, 0);
	bs_region(&s, -1.5, -1.5, -1.5, 1.5, 1.5, 1.5);
	kp_bake_light *l = bs_light(&s, KF_LIGHT_DIRECTIONAL);
	l->direction[1] = -1;
	l->intensity = 2;
	const double pts[] = { 0, 0.5, 0, 0, -0.5, 0 };
	kp_bake_options o = { .rays = 1024, .surfel_spacing = 0.05, .bounces = 1, .threads = 2 };
	kp_bake_stats st;
	float *sh = bake(&s, pts, 2, &o, NULL, &st);
	double L = 0.5 * 2 / M_PI;
	double om = bs_solid_angle_rect(-1, 1, -1, 1, 0, 0, 0.5);
	double wantA = Y0 * (4 * M_PI - om + 0.5 * om);
	const float *up = sh, *dn = sh + 16;
	double max_below = 0;
	for (int c2 = 0; c2 < 4; c2++)
		for (int ch = 0; ch < 3; ch++)
			max_below = fmax(max_below, fabs(dn[c2 * 4 + ch]));
	printf("two-sided plate (%llu surfels): above RGB0 %.5f want %.5f (%.3f%%); below max |RGB| %.3g; "
		"A0 above %.5f below %.5f want %.5f (%.3f%%, %.3f%%)\n", (unsigned long long)st.surfels, up[0],
		Y0 * L * om, 100 * (up[0] / (Y0 * L * om) - 1), max_below, up[3], dn[3], wantA,
		100 * (up[3] / wantA - 1), 100 * (dn[3] / wantA - 1));
	CHECK(st.surfels == 2 * 40 * 40);
	CHECK_NEAR(up[0], Y0 * L * om, 0.05 * Y0 * L * om);
	CHECK(max_below == 0);
	CHECK_NEAR(up[3], wantA, 0.05 * Y0 * om * 0.5);
	CHECK_NEAR(dn[3], wantA, 0.05 * Y0 * om * 0.5);
	free(sh);
	kp_bake_scene_free(&s);
}

/* ---- determinism ---- */

static void determinism(void)
{
	kp_bake_scene s;
	bs_busy_scene(&s);
	double pts[27 * 3];
	for (int i = 0; i < 27; i++) {
		pts[i * 3] = -0.6 + 0.6 * (i % 3);
		pts[i * 3 + 1] = -0.6 + 0.6 * (i / 3 % 3);
		pts[i * 3 + 2] = -0.6 + 0.6 * (i / 9);
	}
	kp_bake_options o = { .rays = 96, .surfel_spacing = 0.08, .bounces = 3, .seed = 7, .threads = 1 };
	kp_bake_stats st;
	float *ref = bake(&s, pts, 27, &o, NULL, &st);
	CHECK(st.links_kept == 2);
	int differ = 0;
	for (uint32_t t = 2; t <= 3; t++) {
		o.threads = t;
		float *b = bake(&s, pts, 27, &o, NULL, NULL);
		CHECKF(memcmp(ref, b, 27 * 16 * sizeof(float)) == 0, "threads=%u differs from threads=1", t);
		free(b);
	}
	/* the memory-bounded path (lists rebuilt per pass, 5 directions at a time) */
	kp_bake_cpu_tuning tight = { .link_budget = 5 * 4 * 6000 };
	o.threads = 3;
	float *b = bake(&s, pts, 27, &o, &tight, &st);
	CHECK(st.links_kept == 0);
	CHECKF(memcmp(ref, b, 27 * 16 * sizeof(float)) == 0, "rebuilt-lists path differs");
	free(b);
	/* the surfels' links kept, the points' made in the resolve 5 directions at a time */
	kp_bake_cpu_tuning half = { .link_budget = 4 * st.surfels * 96 + 8 * 27 * 5 };
	b = bake(&s, pts, 27, &o, &half, &st);
	CHECK(st.links_kept == 1);
	CHECKF(memcmp(ref, b, 27 * 16 * sizeof(float)) == 0, "kept-surfel-links path differs");
	free(b);
	/* a different seed gives a different (but close) answer: the seed is used */
	o.seed = 8;
	b = bake(&s, pts, 27, &o, NULL, NULL);
	for (int i = 0; i < 27 * 16; i++)
		differ |= ref[i] != b[i];
	CHECK(differ);
	double e0 = 0, e1 = 0;
	for (int i = 0; i < 27; i++) {
		e0 += ref[i * 16];
		e1 += b[i * 16];
	}
	printf("determinism: threads 1/2/3, rebuilt lists and kept surfel links identical; seed 7 vs 8 band-0 red sum %.4f vs %.4f\n", e0, e1);
	CHECK(fabs(e0 / e1 - 1) < 0.05);
	free(b);
	free(ref);
	kp_bake_scene_free(&s);
}

/* ---- cancellation ---- */

static volatile sig_atomic_t cancel_flag;

static void cancel_in_bounce(void *user, const char *stage, uint64_t done, uint64_t total)
{
	(void)total;
	int *seen = user;
	if (strcmp(stage, "bounce 1") == 0 && done >= 32)
		cancel_flag = 1;
	if (strcmp(stage, "resolve") == 0)
		*seen = 1;
}

static void cancellation(void)
{
	kp_bake_scene s;
	bs_busy_scene(&s);
	double pts[3] = { 0, 0, 0 };
	float sh[16];
	int reached_resolve = 0;
	kp_bake_options o = { .rays = 128, .surfel_spacing = 0.1, .bounces = 2, .threads = 2,
		.progress = cancel_in_bounce, .progress_user = &reached_resolve, .cancel = &cancel_flag };
	kf_error err = { 0 };
	cancel_flag = 0;
	CHECK(kp_bake_cpu(&s, pts, 1, &o, sh, NULL, &err) == -1);
	CHECK(err.id == KF_ERR_CANCELLED);
	CHECK(!reached_resolve);
	cancel_flag = 1; /* raised before the bake starts */
	memset(&err, 0, sizeof err);
	o.progress = NULL;
	CHECK(kp_bake_cpu(&s, pts, 1, &o, sh, NULL, &err) == -1);
	CHECK(err.id == KF_ERR_CANCELLED);
	cancel_flag = 0;
	kp_bake_scene_free(&s);
}

/* ---- timing figure for the report (not asserted) ---- */

/* The furnace at the default bounces with 512 points on a 0.5 m lattice and 5 cm surfels
 * (10 cm under the sanitizers): every point's irradiance for the six axis normals within 0.5%
 * of pi Le/(1-a) and no sky; prints the time (not under the sanitizers). */
static void furnace_lattice(void)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0.5f, 0.5f, 0.5f, 1, 1, 1, false);
	double lo[3] = { -2, -2, -2 }, hi[3] = { 2, 2, 2 };
	bs_box_inward(&s, lo, hi, m);
	bs_region(&s, -2.05, -2.05, -2.05, 2.05, 2.05, 2.05);
	double pts[8 * 8 * 8 * 3];
	for (int i = 0; i < 512; i++) {
		pts[i * 3] = -1.75 + 0.5 * (i % 8);
		pts[i * 3 + 1] = -1.75 + 0.5 * (i / 8 % 8);
		pts[i * 3 + 2] = -1.75 + 0.5 * (i / 64);
	}
	kp_bake_options o = { .rays = 512, .surfel_spacing = bs_sanitized() ? 0.1 : 0.05, .threads = 2 };
	kp_bake_stats st;
	float *sh = bake(&s, pts, 512, &o, NULL, &st);
	const double normals[6][3] = { { 1, 0, 0 }, { -1, 0, 0 }, { 0, 1, 0 }, { 0, -1, 0 }, { 0, 0, 1 }, { 0, 0, -1 } };
	double worst = 0, worst_a = 0;
	for (uint32_t p = 0; p < 512; p++) {
		for (int ch = 0; ch < 3; ch++)
			for (int k = 0; k < 6; k++)
				worst = fmax(worst, fabs(kf_sh_irradiance_of(sh + p * 16, ch, normals[k]) / (2 * M_PI) - 1));
		worst_a = fmax(worst_a, fabs(sh[p * 16 + 3]) / sqrt(M_PI));
	}
	/* the passes the baker ran: updates = surfels x directions x passes */
	uint64_t passes = st.surfels && st.directions ? st.surfel_direction_updates / (st.surfels * st.directions) : 0;
	printf("furnace lattice: 4 m box, %.0f cm surfels, %llu surfels, %llu directions, %llu bounce passes, "
		"%llu points, 2 threads: worst irradiance error %.4f%%, A/sqrt(pi) %.5f",
		100 * o.surfel_spacing, (unsigned long long)st.surfels, (unsigned long long)st.directions, (unsigned long long)passes,
		(unsigned long long)st.points, 100 * worst, worst_a);
	if (!bs_sanitized())
		printf(", %.2f s (%.1f M surfel-direction updates/s)", st.seconds,
			st.surfel_direction_updates / st.seconds * 1e-6);
	printf("\n");
	CHECK(passes == 8); /* the manifest's default, kf_bake_settings_defaults */
	CHECKF(worst <= 0.005, "furnace lattice: irradiance error %.4f%% > 0.5%%", 100 * worst);
	CHECKF(worst_a <= 0.001, "furnace lattice: sky %.5f", worst_a);
	free(sh);
	kp_bake_scene_free(&s);
}

/* A closed room off the surfel grid (its walls 3.7 cm or 7.1 cm from cell borders), every
 * face emitting 1 with albedo 0, no bounce: from any point inside, every direction sees a
 * wall, so band 0 is exactly 4 pi Y0 = 3.5449 and nothing reaches the sky (A = 0). Grid
 * cells whose centre falls just outside a face used to leave strips along the edges that
 * rays leaked through (now each cell a face overlaps is a surfel: pipeline/bake/surfel.h). */
static void closed_room_off_grid(double off)
{
	kp_bake_scene s = { 0 };
	uint32_t m = bs_material(&s, 0, 0, 0, 1, 1, 1, false);
	double lo[3] = { off, off, off }, hi[3] = { 4 + off, 3.2 + off, 3 + off };
	bs_box_inward(&s, lo, hi, m);
	bs_region(&s, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]);
	double pts[3 * 48];
	uint32_t n = 0;
	for (int i = 0; i < 4; i++)
		for (int j = 0; j < 3; j++)
			for (int k = 0; k < 4; k++, n++) {
				pts[n * 3] = off + 4 * (i + 0.5) / 4;
				pts[n * 3 + 1] = off + 3.2 * (j + 0.5) / 3;
				pts[n * 3 + 2] = off + 3 * (k + 0.5) / 4;
			}
	float sh[48 * 16];
	kp_bake_options o = { .rays = 128, .surfel_spacing = 0.1, .bounces = KP_BOUNCES_NONE, .threads = 2 };
	kf_error err;
	REQUIRE(kp_bake_cpu(&s, pts, n, &o, sh, NULL, &err) == 0);
	double want = 4 * M_PI * 0.28209479177387814, worst = 0, worst_a = 0, mean_a = 0;
	for (uint32_t p = 0; p < n; p++) {
		worst = fmax(worst, fabs(sh[p * 16] / want - 1));
		worst_a = fmax(worst_a, fabs(sh[p * 16 + 3]));
		mean_a += sh[p * 16 + 3] / n;
	}
	printf("closed room %.3f m off the grid: %u points, worst band 0 error %.2e, sky worst %.2e mean %.2e\n",
		off, n, worst, worst_a, mean_a);
	/* the strips leaked 3.5% / 12.5% at worst before edge surfels, a grazing ray between two
	 * faces 0.0138 of sky at one point before surfaces; now nothing gets through */
	CHECKF(worst < 1e-5 && worst_a == 0 && mean_a == 0, "room off the grid by %g: band 0 off by %.3g, sky %.3g",
		off, worst, worst_a);
	kp_bake_scene_free(&s);
}

/* band-0 relative RMS of a against ref, RGB and A together (tests/oracle/compare.h's metric) */
static double band0_rel(const float *a, const float *ref, uint32_t n)
{
	double num = 0, den = 0;
	for (uint32_t p = 0; p < n; p++)
		for (int c = 0; c < 4; c++) {
			double d = (double)a[p * 16 + c] - ref[p * 16 + c];
			num += d * d;
			den += (double)ref[p * 16 + c] * ref[p * 16 + c];
		}
	return sqrt(num / den);
}

/* bake.target_error: the final gather stops where its estimate reaches the target, the same
 * bytes for any thread count and link path; the estimate against the gather's real error (an
 * 8,192-direction gather of the same surfel light; 4,096 under the sanitizers, which also check
 * the same bytes at the one early stop, not again at the full gather) */
static void gather_stops(void)
{
	kp_bake_scene s;
	bs_busy_scene(&s);
	double pts[27 * 3];
	bs_busy_points(pts);
	const bool slow = bs_sanitized();
	kp_bake_options o = { .rays = 64, .resolve_rays = slow ? 4096 : 8192, .surfel_spacing = 0.08,
		.bounces = 3, .seed = 7, .threads = 2 };
	float *truth = bake(&s, pts, 27, &o, NULL, NULL);
	o.resolve_rays = 1024; /* 64 + 60 rounds of 16 */
	const double targets[] = { 0.5, 0.03, 0.015, 1e-9 };
	uint64_t last_dirs = 0;
	float *full = NULL;
	double st_full_error = 0;
	for (int t = 0; t < 4; t++) {
		o.target_error = targets[t];
		o.threads = 2;
		kp_bake_stats st;
		float *sh = bake(&s, pts, 27, &o, NULL, &st);
		double real = band0_rel(sh, truth, 27);
		printf("target %g: stopped at %llu directions, estimate %.4f, error against %u %.4f\n",
			targets[t], (unsigned long long)st.gather_directions, st.gather_error,
			slow ? 4096u : 8192u, real);
		/* the earliest stop is round 0 and two rounds; the last, every round */
		if (t == 0)
			CHECK(st.gather_directions == 64 + 2 * 16);
		else if (t == 3) {
			CHECK(st.gather_directions == 1024 && st.gather_error > 1e-9);
			st_full_error = st.gather_error;
		}
		else
			CHECKF(st.gather_directions > 96 && st.gather_directions < 1024 && st.gather_error <= targets[t],
				"target %g: %llu directions, estimate %g", targets[t],
				(unsigned long long)st.gather_directions, st.gather_error);
		CHECKF(st.gather_directions >= last_dirs, "a tighter target stopped sooner");
		last_dirs = st.gather_directions;
		/* the estimate is the error's size: the real error is within 2x of it either way
		 * (Fibonacci sets are stratified, so it is usually lower) */
		if (t == 1 || t == 2)
			CHECKF(real <= 2 * st.gather_error && real >= st.gather_error / 20,
				"target %g: real error %g, estimate %g", targets[t], real, st.gather_error);
		/* the same bytes: checked at an early stop and at the full gather */
		if (t == 0 || t == 2 || (slow && t == 3)) {
			if (t == 3)
				full = sh;
			else
				free(sh);
			continue;
		}
		for (uint32_t th = 1; th <= 3; th += 2) {
			o.threads = th;
			float *b = bake(&s, pts, 27, &o, NULL, NULL);
			CHECKF(memcmp(sh, b, 27 * 16 * sizeof(float)) == 0, "target %g: threads=%u differs", targets[t], th);
			free(b);
		}
		kp_bake_cpu_tuning tight = { .link_budget = 5 * 4 * 6000 };
		kp_bake_stats sb;
		float *b = bake(&s, pts, 27, &o, &tight, &sb);
		CHECK(sb.links_kept == 0);
		CHECKF(memcmp(sh, b, 27 * 16 * sizeof(float)) == 0, "target %g: rebuilt-lists path differs", targets[t]);
		free(b);
		kp_bake_cpu_tuning half = { .link_budget = 4 * st.surfels * 64 + 8 * 27 * 5 };
		b = bake(&s, pts, 27, &o, &half, &sb);
		CHECK(sb.links_kept == 1);
		CHECKF(memcmp(sh, b, 27 * 16 * sizeof(float)) == 0, "target %g: kept-surfel-links path differs", targets[t]);
		free(b);
		if (t == 3)
			full = sh;
		else
			free(sh);
	}
	/* unset, the gather is every resolve_rays direction, as it always was; a gather that runs
	 * every round is that gather, its sums taken in another order */
	o.target_error = 0;
	o.threads = 2;
	kp_bake_stats st;
	float *plain = bake(&s, pts, 27, &o, NULL, &st);
	CHECK(st.gather_directions == 1024 && st.gather_error == 0);
	double worst = 0;
	for (uint32_t i = 0; i < 27 * 16; i++)
		worst = fmax(worst, fabs((double)full[i] - plain[i]) / (fabs((double)plain[i]) + 1e-3));
	CHECKF(worst < 1e-5, "every round against no target: %g", worst);
	/* estimate_skip: the estimate over the points not skipped is the estimate of a bake of
	 * those points alone (a point's gather does not depend on the others) */
	uint8_t skip[27];
	double even[14 * 3];
	for (uint32_t i = 0; i < 27; i++) {
		skip[i] = i % 2;
		if (i % 2 == 0)
			memcpy(even + 3 * (i / 2), pts + 3 * i, 3 * sizeof *pts);
	}
	o.target_error = 1e-9;
	o.estimate_skip = skip;
	kp_bake_stats s_skip, s_even;
	float *a = bake(&s, pts, 27, &o, NULL, &s_skip);
	o.estimate_skip = NULL;
	float *b = bake(&s, even, 14, &o, NULL, &s_even);
	printf("estimate over the even points: %.6f (skipping the odd), %.6f (baked alone), %.6f (all)\n",
		s_skip.gather_error, s_even.gather_error, st_full_error);
	CHECKF(fabs(s_skip.gather_error - s_even.gather_error) <= 1e-9 * s_even.gather_error &&
		s_skip.gather_error != st_full_error, "skip %g, alone %g, all %g", s_skip.gather_error,
		s_even.gather_error, st_full_error);
	free(a);
	free(b);
	free(plain);
	free(full);
	free(truth);
	kp_bake_scene_free(&s);
}

int main(void)
{
	furnace(0.0, KP_BOUNCES_NONE, 1e-5);
	furnace(0.0, 2, 1e-5);
	furnace(0.5, 8, 0.01);
	ground_plane(0.0);
	ground_plane(0.5);
	parallel_plates();
	sun_plate();
	two_sided_plate();
	closed_room_off_grid(0.0);
	closed_room_off_grid(0.037);
	closed_room_off_grid(0.071);
	determinism();
	gather_stops();
	cancellation();
	furnace_lattice();
	return test_finish();
}
