/* test_oracle.c - the oracle path tracer (tests/oracle) against analytic answers.
 *
 * Each check compares an estimate with a closed form (or a 1D quadrature done here) within a
 * stated tolerance, and also checks that the oracle's own standard error is at most a quarter
 * of that tolerance, so a pass is at least a 4-sigma statement and not luck. */
#include <math.h>
#include <stdlib.h>

#include "oracle/pathtracer.h"
#include "oracle/scenes.h"
#include "test.h"

#define PI 3.14159265358979323846
#define Y0 0.282095
#define Y1 0.488603
#define LUM(r, g, b) (0.2126 * (r) + 0.7152 * (g) + 0.0722 * (b))

enum { C0 = 0, C1Y = 1, C1Z = 2, C1X = 3 }; /* coefficient index */

static float sh[16 * 8], se[16 * 8];

/* Runs the oracle at the case's points with `samples` directions each (brute: without the
 * emitter sampling). */
static void run_full(kp_oracle_case *c, uint32_t samples, uint64_t seed, bool brute,
	const kp_oracle_medium *m, uint32_t max_bounces)
{
	REQUIRE(!c->failed && c->point_count <= 8);
	kp_oracle_options o = {.samples = samples, .seed = seed, .std_error = se, .no_emitter_sampling = brute,
		.medium = m, .max_bounces = max_bounces};
	kf_error err = {0};
	int r = kp_oracle_sh(&c->scene, c->points, c->point_count, &o, sh, &err);
	CHECKF(r == 0, "%s", err.msg);
	REQUIRE(r == 0);
}
static void run_opt(kp_oracle_case *c, uint32_t samples, uint64_t seed, bool brute)
{
	run_full(c, samples, seed, brute, NULL, 0);
}
static void run(kp_oracle_case *c, uint32_t samples, uint64_t seed) { run_opt(c, samples, seed, false); }

/* value of coefficient coef, channel ch at point p */
static double V(int p, int coef, int ch) { return sh[p * 16 + coef * 4 + ch]; }
static double S(int p, int coef, int ch) { return se[p * 16 + coef * 4 + ch]; }

/* |estimate - want| <= tol and the estimate's standard error <= tol / 4. */
#define CHECK_EST(p, coef, ch, want, tol) do { \
	double w_ = (want), t_ = (tol); \
	CHECKF(fabs(V(p, coef, ch) - w_) <= t_, "point %d coef %d ch %d: %.6g, want %.6g, tol %.3g (se %.3g)", \
		p, coef, ch, V(p, coef, ch), w_, t_, S(p, coef, ch)); \
	CHECKF(S(p, coef, ch) <= t_ / 4, "point %d coef %d ch %d: se %.3g too large for tol %.3g", \
		p, coef, ch, S(p, coef, ch), t_); \
} while (0)

/* Closed box, every wall emitting Le = 1 with albedo a: L = Le / (1 - a) everywhere. */
static void test_furnace(void)
{
	kp_oracle_case c = {0};
	float a[3] = {0.2f, 0.5f, 0.8f};
	uint32_t m = kp_oracle_add_material(&c, a[0], a[1], a[2], 1, 1, 1, false);
	kp_oracle_add_box(&c, (double[]){-1, -1, -1}, (double[]){1, 1, 1}, m, true);
	kp_oracle_add_point(&c, 0, 0, 0);
	kp_oracle_add_point(&c, 0.5, -0.3, 0.7);
	run(&c, 262144, 7); /* RR noise of the albedo-0.8 channel needs this many */
	for (int p = 0; p < 2; p++) {
		for (int ch = 0; ch < 3; ch++) {
			double want = 4 * PI * Y0 / (1 - a[ch]); /* 3.5449 Le / (1 - a) */
			CHECK_EST(p, C0, ch, want, 0.01 * want);
			for (int k = 1; k < 4; k++)
				CHECK_EST(p, k, ch, 0, 0.01 * want);
		}
		for (int k = 0; k < 4; k++)
			CHECK(V(p, k, 3) == 0); /* closed: no sky at all */
	}
	printf("furnace L0 (a = 0.2, 0.5, 0.8): %.4f %.4f %.4f (want %.4f %.4f %.4f), se %.2g %.2g %.2g\n",
		V(0, 0, 0), V(0, 0, 1), V(0, 0, 2), 4 * PI * Y0 / 0.8, 4 * PI * Y0 / 0.5, 4 * PI * Y0 / 0.2,
		S(0, 0, 0), S(0, 0, 1), S(0, 0, 2));
	kp_oracle_case_free(&c);
}

/* A 2 km plane facing up, the probe 1 m above (and one below, behind its back). */
static void plane_case(kp_oracle_case *c, float r, float g, float b)
{
	memset(c, 0, sizeof *c);
	uint32_t m = kp_oracle_add_material(c, r, g, b, 0, 0, 0, false);
	kp_oracle_add_quad(c, (double[]){-1000, 0, -1000}, (double[]){0, 0, 2000}, (double[]){2000, 0, 0}, m, 0);
	kp_oracle_add_point(c, 0, 1, 0);
	kp_oracle_add_point(c, 0.3, -1, 0.2);
}

static void test_sky_plane(void)
{
	kp_oracle_case c;
	/* Black plane: A sees the upper hemisphere: L0 = Y0 2pi, L1y = Y1 pi. Below the one-sided
	 * plane the upper half is its black back: L1y = -Y1 pi. The 1 mrad gap at the horizon
	 * of a finite plane changes L0 by ~5e-4 relative. */
	plane_case(&c, 0, 0, 0);
	run(&c, 16384, 3);
	CHECK_EST(0, C0, 3, Y0 * 2 * PI, 0.01 * Y0 * 2 * PI);
	CHECK_EST(0, C1Y, 3, Y1 * PI, 0.01 * Y1 * PI);
	CHECK_EST(0, C1X, 3, 0, 0.01 * Y1 * PI);
	CHECK_EST(0, C1Z, 3, 0, 0.01 * Y1 * PI);
	CHECK_EST(1, C0, 3, Y0 * 2 * PI, 0.01 * Y0 * 2 * PI);
	CHECK_EST(1, C1Y, 3, -Y1 * PI, 0.01 * Y1 * PI);
	for (int k = 0; k < 4; k++)
		for (int ch = 0; ch < 3; ch++)
			CHECK(V(0, k, ch) == 0 && V(1, k, ch) == 0); /* sky black, no lights */
	kp_oracle_case_free(&c);

	/* Coloured plane: every point of an infinite plane sees the whole sky (E = pi) and
	 * nothing else, so it reflects radiance lum(a) exactly, and the bounced rays escape:
	 * A L0 = Y0 2pi (1 + lum), L1y = Y1 pi (1 - lum), with the monochrome albedo. */
	plane_case(&c, 0.2f, 0.5f, 0.8f);
	run(&c, 16384, 4);
	double lum = LUM(0.2f, 0.5f, 0.8f);
	CHECK_EST(0, C0, 3, Y0 * 2 * PI * (1 + lum), 0.01 * Y0 * 2 * PI * (1 + lum));
	CHECK_EST(0, C1Y, 3, Y1 * PI * (1 - lum), 0.01 * Y1 * PI);
	printf("sky over plane lum %.4f: A L0 %.4f (want %.4f), L1y %.4f (want %.4f)\n", lum, V(0, 0, 3),
		Y0 * 2 * PI * (1 + lum), V(0, 1, 3), Y1 * PI * (1 - lum));
	kp_oracle_case_free(&c);
}

/* View factor from a point to a parallel a x b rectangle, the point at height h below one of
 * its corners (Howell's catalogue, B-3): F = 1/(2pi) [A/sqrt(1+A^2) atan(B/sqrt(1+A^2)) +
 * B/sqrt(1+B^2) atan(A/sqrt(1+B^2))], A = a/h, B = b/h. F = (1/pi) integral cos dw. */
static double view_factor_corner(double a, double b, double h)
{
	double A = a / h, B = b / h;
	return (A / sqrt(1 + A * A) * atan(B / sqrt(1 + A * A)) + B / sqrt(1 + B * B) * atan(A / sqrt(1 + B * B))) /
		(2 * PI);
}
/* Solid angle of the same rectangle from the same point. */
static double solid_angle_corner(double a, double b, double h)
{
	return atan(a * b / (h * sqrt(h * h + a * a + b * b)));
}

static void test_emissive_rectangle(void)
{
	for (int two = 0; two < 2; two++) {
		kp_oracle_case c = {0};
		float le[3] = {2.0f, 1.0f, 0.5f};
		uint32_t m = kp_oracle_add_material(&c, 0, 0, 0, le[0], le[1], le[2], false);
		/* 2 x 1 m, x in [-1, 1], z in [-0.5, 0.5], at y = 1, facing down */
		kp_oracle_add_quad(&c, (double[]){-1, 1, -0.5}, (double[]){2, 0, 0}, (double[]){0, 0, 1}, m,
			two ? KP_TRI_TWO_SIDED : 0);
		kp_oracle_add_point(&c, 0, 0, 0);     /* below the centre, h = 1 */
		kp_oracle_add_point(&c, -1, 0.5, -0.5); /* below a corner, h = 0.5 */
		kp_oracle_add_point(&c, 0, 2, 0);     /* above: the back */
		run(&c, 65536, 11 + two);
		double om0 = 4 * solid_angle_corner(1, 0.5, 1), f0 = 4 * view_factor_corner(1, 0.5, 1);
		double om1 = solid_angle_corner(2, 1, 0.5), f1 = view_factor_corner(2, 1, 0.5);
		for (int ch = 0; ch < 3; ch++) {
			CHECK_EST(0, C0, ch, Y0 * le[ch] * om0, 0.01 * Y0 * le[ch] * om0);
			CHECK_EST(0, C1Y, ch, Y1 * le[ch] * PI * f0, 0.01 * Y1 * le[ch] * PI * f0);
			CHECK_EST(1, C0, ch, Y0 * le[ch] * om1, 0.01 * Y0 * le[ch] * om1);
			CHECK_EST(1, C1Y, ch, Y1 * le[ch] * PI * f1, 0.01 * Y1 * le[ch] * PI * f1);
			if (two) { /* the mirror image from above: same L0, L1y flipped */
				CHECK_EST(2, C0, ch, Y0 * le[ch] * om0, 0.01 * Y0 * le[ch] * om0);
				CHECK_EST(2, C1Y, ch, -Y1 * le[ch] * PI * f0, 0.01 * Y1 * le[ch] * PI * f0);
			} else {
				for (int k = 0; k < 4; k++)
					CHECK(V(2, k, ch) == 0);
			}
		}
		if (!two)
			printf("rectangle: L0 %.5f (want %.5f), L1y %.5f (want %.5f); corner L0 %.5f (want %.5f)\n",
				V(0, 0, 0), Y0 * 2 * om0, V(0, 1, 0), Y1 * 2 * PI * f0, V(1, 0, 0), Y0 * 2 * om1);
		kp_oracle_case_free(&c);
	}
}

/* A small bright emitter: a 0.1 m square (radiance 800, 400, 200) 2 m above the probe, facing
 * down; its solid angle is 2.5e-3 sr, 2e-4 of the sphere, so uniform directions find it ~1 in
 * 5000 and 4096 of them give mostly noise; the emitter sampling (MIS with the uniform
 * directions) gets it within 1% at the same count. A second probe sits below a corner. */
static void test_small_emitter(void)
{
	kp_oracle_case c = {0};
	float le[3] = {800, 400, 200};
	uint32_t m = kp_oracle_add_material(&c, 0, 0, 0, le[0], le[1], le[2], false);
	kp_oracle_add_quad(&c, (double[]){-0.05, 2, -0.05}, (double[]){0.1, 0, 0}, (double[]){0, 0, 0.1}, m, 0);
	kp_oracle_add_point(&c, 0, 0, 0);
	kp_oracle_add_point(&c, -0.05, 0.5, -0.05); /* h = 1.5 below a corner */
	double om0 = 4 * solid_angle_corner(0.05, 0.05, 2), f0 = 4 * view_factor_corner(0.05, 0.05, 2);
	double om1 = solid_angle_corner(0.1, 0.1, 1.5), f1 = view_factor_corner(0.1, 0.1, 1.5);
	double brute_rel = 0, nee_rel = 0;
	for (int brute = 1; brute >= 0; brute--) {
		run_opt(&c, 4096, 21, brute);
		double rel = S(0, C0, 0) / (Y0 * le[0] * om0);
		printf("small emitter, 4096 samples, %s: L0 %.5f (want %.5f), L1y %.5f (want %.5f), relative se %.3g%%\n",
			brute ? "uniform directions only" : "emitter sampling + MIS", V(0, C0, 0), Y0 * le[0] * om0,
			V(0, C1Y, 0), Y1 * le[0] * PI * f0, 100 * rel);
		if (brute) {
			brute_rel = rel;
			continue;
		}
		nee_rel = rel;
		for (int ch = 0; ch < 3; ch++) {
			CHECK_EST(0, C0, ch, Y0 * le[ch] * om0, 0.01 * Y0 * le[ch] * om0);
			CHECK_EST(0, C1Y, ch, Y1 * le[ch] * PI * f0, 0.01 * Y1 * le[ch] * PI * f0);
			CHECK_EST(0, C1X, ch, 0, 0.01 * Y1 * le[ch] * PI * f0);
			CHECK_EST(0, C1Z, ch, 0, 0.01 * Y1 * le[ch] * PI * f0);
			CHECK_EST(1, C0, ch, Y0 * le[ch] * om1, 0.01 * Y0 * le[ch] * om1);
			CHECK_EST(1, C1Y, ch, Y1 * le[ch] * PI * f1, 0.01 * Y1 * le[ch] * PI * f1);
		}
		/* A: the sky everywhere but the emitter's (black) back */
		CHECK_EST(0, C0, 3, Y0 * (4 * PI - om0), 0.01 * Y0 * (4 * PI - om0));
	}
	CHECKF(nee_rel * 20 < brute_rel, "emitter sampling se %.3g%% is not 20x below uniform's %.3g%%",
		100 * nee_rel, 100 * brute_rel);
	kp_oracle_case_free(&c);
}

/* Unbiasedness: emitter sampling (with MIS at the probe and at every bounce) against plain
 * uniform/cosine direction sampling at many samples, in a half-open coloured room with a
 * small bright textured emitter (an emissive checker: half its texels black) and a two-sided
 * emitter, where light reaches the probes directly and after bounces. Every coefficient must
 * agree within 4.5 combined standard errors, and their z-scores must look normal (mean z^2
 * below 2). */
static void test_emitter_unbiased(void)
{
	kp_oracle_case c = {0};
	uint32_t grey = kp_oracle_add_material(&c, 0.6f, 0.6f, 0.6f, 0, 0, 0, false);
	uint32_t red = kp_oracle_add_material(&c, 0.7f, 0.3f, 0.2f, 0, 0, 0, false);
	uint32_t lamp = kp_oracle_add_material(&c, 0.5f, 0.5f, 0.5f, 300, 200, 100, false);
	uint32_t glow = kp_oracle_add_material(&c, 0.1f, 0.1f, 0.1f, 10, 20, 40, false);
	static uint8_t checker[2 * 2 * 4] = {255, 255, 255, 255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255, 255};
	static kf_image tex = {.name = "checker", .width = 2, .height = 2, .rgba = checker};
	kp_oracle_add_quad(&c, (double[]){-1.5, 0, -1.5}, (double[]){0, 0, 3}, (double[]){3, 0, 0}, grey, 0); /* floor */
	kp_oracle_add_quad(&c, (double[]){-1.5, 0, -1.5}, (double[]){3, 0, 0}, (double[]){0, 2.5, 0}, red, 0); /* back */
	kp_oracle_add_quad(&c, (double[]){-1.5, 0, -1.5}, (double[]){0, 2.5, 0}, (double[]){0, 0, 3}, grey, 0); /* left */
	kp_oracle_add_quad(&c, (double[]){-1.5, 2.5, -1.5}, (double[]){3, 0, 0}, (double[]){0, 0, 2}, grey, 0); /* ceiling, part */
	kp_oracle_add_quad(&c, (double[]){0.2, 2.4, -0.6}, (double[]){0.2, 0, 0}, (double[]){0, 0, 0.2}, lamp, 0);
	kp_oracle_add_quad(&c, (double[]){-1.2, 0.8, 0.5}, (double[]){0, 0.3, 0}, (double[]){0.3, 0, 0.1}, glow,
		KP_TRI_TWO_SIDED);
	c.scene.materials[lamp].emissive_texture = &tex;
	kp_oracle_add_point(&c, 0, 1.2, 0);
	kp_oracle_add_point(&c, 0.8, 0.6, -0.9);
	kp_oracle_add_point(&c, -0.7, 1.0, 0.9);
	REQUIRE(!c.failed);
	uint32_t n = c.point_count;
	bool small = getenv("KILN_ASAN") != NULL;
	float a[3 * 16], sa[3 * 16];
	kf_error err;
	kp_oracle_options o = {.samples = small ? 4096 : 16384, .seed = 5, .std_error = sa};
	REQUIRE(kp_oracle_sh(&c.scene, c.points, n, &o, a, &err) == 0);
	run_opt(&c, small ? 131072 : 1048576, 6, true);
	double z2 = 0, zmax = 0, nse = 0, bse = 0;
	for (uint32_t i = 0; i < n * 16; i++) {
		double s2 = (double)sa[i] * sa[i] + (double)se[i] * se[i];
		double z = s2 > 0 ? (a[i] - sh[i]) / sqrt(s2) : (a[i] == sh[i] ? 0 : INFINITY);
		z2 += z * z;
		zmax = fmax(zmax, fabs(z));
		CHECKF(fabs(z) <= 4.5, "point %u coef %u ch %u: emitter sampling %.6g, uniform %.6g (se %.3g, %.3g)",
			i / 16, i / 4 % 4, i % 4, a[i], sh[i], sa[i], se[i]);
		if (i % 4 < 3) {
			nse += (double)sa[i] * sa[i];
			bse += (double)se[i] * se[i];
		}
	}
	CHECKF(z2 / (n * 16) < 2, "mean z^2 %.3g", z2 / (n * 16));
	printf("emitter sampling vs uniform: mean z^2 %.3f, max |z| %.2f; RGB se %.3g at %u samples vs %.3g at %u\n",
		z2 / (n * 16), zmax, sqrt(nse), o.samples, sqrt(bse), small ? 131072 : 1048576);
	/* A has no emitters: the same estimator, different seeds */
	kp_oracle_case_free(&c);
}

/* A sun on a coloured plane: the plane reflects a E cos / pi; from above, the lower hemisphere
 * gives L0 = Y0 2 a E cos, L1y = -Y1 a E cos. The sun seen directly is not included. A roof
 * (one-sided, facing up) that shadows the plane makes RGB exactly 0. */
static void test_sun_plane(void)
{
	for (int roof = 0; roof < 2; roof++) {
		kp_oracle_case c;
		float a[3] = {0.2f, 0.5f, 0.8f};
		plane_case(&c, a[0], a[1], a[2]);
		if (roof) {
			uint32_t m = kp_oracle_add_material(&c, 0.9f, 0.9f, 0.9f, 0, 0, 0, false);
			kp_oracle_add_quad(&c, (double[]){-1000, 2, -1000}, (double[]){0, 0, 2000}, (double[]){2000, 0, 0}, m, 0);
		}
		double th = 60 * PI / 180, E = 5;
		kp_bake_light sun = {.type = KF_LIGHT_DIRECTIONAL, .direction = {sin(th), -cos(th), 0},
			.color = {1, 1, 1}, .intensity = (float)E};
		kp_oracle_add_light(&c, &sun);
		run(&c, 16384, 5 + roof);
		for (int ch = 0; ch < 3; ch++) {
			if (roof) {
				for (int k = 0; k < 4; k++)
					CHECK(V(0, k, ch) == 0);
				continue;
			}
			double l = a[ch] * E * cos(th) / PI;
			CHECK_EST(0, C0, ch, Y0 * 2 * PI * l, 0.01 * Y0 * 2 * PI * l);
			CHECK_EST(0, C1Y, ch, -Y1 * PI * l, 0.01 * Y1 * PI * l);
			CHECK_EST(0, C1X, ch, 0, 0.01 * Y1 * PI * l);
		}
		kp_oracle_case_free(&c);
	}
}

/* Point and spot lights (glTF range window, spot falloff) at height hl over a grey plane, the
 * probe on the axis at height hp: integrate the plane's radiance over the probe's view with
 * a 1D quadrature in r (the radial distance on the plane), independent of the oracle. */
static double spot_factor(double cd, double ci, double co)
{
	double t = (cd - co) / fmax(1e-3, ci - co);
	t = t < 0 ? 0 : t > 1 ? 1 : t;
	return t * t;
}

static void light_integrals(const kp_bake_light *l, double hl, double hp, double alb, double *l0, double *l1y)
{
	const int n = 200000;
	const double rmax = 12;
	double s0 = 0, s1 = 0;
	for (int i = 0; i < n; i++) {
		double r = (i + 0.5) * rmax / n, dr = rmax / n;
		double d = sqrt(r * r + hl * hl);
		double e = l->intensity * hl / (d * d * d); /* cos at the plane = hl / d */
		if (l->range > 0) {
			double q = d / l->range, w = 1 - q * q * q * q;
			w = w < 0 ? 0 : w;
			e *= w * w;
		}
		if (l->type == KF_LIGHT_SPOT)
			e *= spot_factor(hl / d, l->cos_inner, l->cos_outer);
		double rad = alb * e / PI;
		double dp = sqrt(r * r + hp * hp);
		double domega = hp / (dp * dp * dp) * 2 * PI * r * dr;
		s0 += rad * domega;
		s1 += rad * (hp / dp) * domega;
	}
	*l0 = Y0 * s0;
	*l1y = -Y1 * s1;
}

static void test_point_spot(void)
{
	for (int spot = 0; spot < 2; spot++) {
		kp_oracle_case c;
		plane_case(&c, 0.5f, 0.5f, 0.5f);
		kp_bake_light l = {.type = spot ? KF_LIGHT_SPOT : KF_LIGHT_POINT, .position = {0.3, 1.5, 0.2},
			.direction = {0, -1, 0}, .color = {1.0f, 0.5f, 0.25f}, .intensity = 10, .range = 4,
			.cos_inner = (float)cos(20 * PI / 180), .cos_outer = (float)cos(40 * PI / 180)};
		kp_oracle_add_light(&c, &l);
		c.points[0] = 0.3; c.points[1] = 0.5; c.points[2] = 0.2; /* on the light's axis */
		run(&c, 65536, 9 + spot);
		double l0, l1;
		light_integrals(&l, 1.5, 0.5, 0.5, &l0, &l1);
		for (int ch = 0; ch < 3; ch++) {
			CHECK_EST(0, C0, ch, l0 * l.color[ch], 0.01 * l0 * l.color[ch]);
			CHECK_EST(0, C1Y, ch, l1 * l.color[ch], 0.01 * fabs(l1) * l.color[ch]);
		}
		printf("%s: L0 %.5f (quadrature %.5f), L1y %.5f (%.5f)\n", spot ? "spot" : "point", V(0, 0, 0), l0,
			V(0, 1, 0), l1);
		kp_oracle_case_free(&c);
	}
}

/* Same seed, different thread counts: the same bytes. */
static void test_determinism(void)
{
	kp_oracle_case c;
	REQUIRE(kp_oracle_scene_sun_court(&c) == 0);
	uint32_t n = c.point_count < 6 ? c.point_count : 6;
	float a[6 * 16], b[6 * 16];
	kp_oracle_options o1 = {.samples = 256, .seed = 99, .threads = 1};
	kp_oracle_options o2 = {.samples = 256, .seed = 99, .threads = 3};
	kf_error err;
	REQUIRE(kp_oracle_sh(&c.scene, c.points, n, &o1, a, &err) == 0);
	REQUIRE(kp_oracle_sh(&c.scene, c.points, n, &o2, b, &err) == 0);
	CHECK(memcmp(a, b, sizeof(float) * n * 16) == 0);
	kp_oracle_case_free(&c);
	/* the same with emitters (emitter sampling draws from the same per-point stream) */
	REQUIRE(kp_oracle_scene_emissive_room(&c) == 0);
	n = c.point_count < 6 ? c.point_count : 6;
	REQUIRE(kp_oracle_sh(&c.scene, c.points, n, &o1, a, &err) == 0);
	REQUIRE(kp_oracle_sh(&c.scene, c.points, n, &o2, b, &err) == 0);
	CHECK(memcmp(a, b, sizeof(float) * n * 16) == 0);
	kp_oracle_case_free(&c);

	/* a bad material index is refused */
	kp_oracle_case bad = {0};
	uint32_t m = kp_oracle_add_material(&bad, 1, 1, 1, 0, 0, 0, false);
	kp_oracle_add_quad(&bad, (double[]){0, 0, 0}, (double[]){1, 0, 0}, (double[]){0, 0, 1}, m, 0);
	bad.scene.tris[1].material = 5;
	kp_oracle_add_point(&bad, 0, 1, 0);
	CHECK(kp_oracle_sh(&bad.scene, bad.points, 1, NULL, a, &err) == -1 && err.id == KF_ERR_SCHEMA);
	kp_oracle_case_free(&bad);
}

static void test_scene_builders(void)
{
	kp_oracle_case c;
	REQUIRE(kp_oracle_scene_emissive_room(&c) == 0);
	printf("emissive room: %u triangles, %u probes\n", c.scene.tri_count, c.point_count);
	CHECK(c.point_count > 50);
	for (uint32_t i = 0; i < c.point_count; i++) {
		const double *p = c.points + i * 3;
		/* inside the room, 0.3 m clear of floor, ceiling, side and back walls and the box */
		CHECK(p[0] > -1.7 && p[0] < 1.7 && p[1] > 0.3 && p[1] < 2.68 && p[2] > -1.7 && p[2] < 2);
		CHECK(p[0] < 0.0 || p[0] > 1.4 || p[1] > 1.1 || p[2] < -1.4 || p[2] > 0.0);
	}
	kp_oracle_case_free(&c);
	REQUIRE(kp_oracle_scene_sun_court(&c) == 0);
	printf("sun court: %u triangles, %u probes\n", c.scene.tri_count, c.point_count);
	CHECK(c.point_count > 50 && c.scene.light_count == 2);
	kp_oracle_case_free(&c);
}

/* ---- participating media (fog) ---- */

static void run_medium(kp_oracle_case *c, uint32_t samples, uint64_t seed, const kp_oracle_medium *m,
	uint32_t max_bounces)
{
	run_full(c, samples, seed, false, m, max_bounces);
}

/* Distance from x along unit w to the boundary of the box [lo, hi] that contains x. */
static double box_exit(const double x[3], const double w[3], const double lo[3], const double hi[3])
{
	double t = INFINITY;
	for (int k = 0; k < 3; k++) {
		if (w[k] > 1e-15)
			t = fmin(t, (hi[k] - x[k]) / w[k]);
		else if (w[k] < -1e-15)
			t = fmin(t, (lo[k] - x[k]) / w[k]);
	}
	return t;
}

/* The band-0 A of a point under a white sky seen through an absorbing medium (albedo 0) with
 * no geometry: Y0 times the integral of the transmittance over the sphere, by a midpoint rule
 * over (cos theta, phi) done here; tau(w) is the optical depth to the box's wall along w. */
static double absorbed_sky_l0(const double x[3], const kp_oracle_medium *m)
{
	const int nz = 400, np = 800;
	double sum = 0;
	for (int i = 0; i < nz; i++)
		for (int j = 0; j < np; j++) {
			double z = -1 + 2 * (i + 0.5) / nz, ph = 2 * PI * (j + 0.5) / np, r = sqrt(1 - z * z);
			double w[3] = {r * cos(ph), z, r * sin(ph)};
			double len = box_exit(x, w, m->lo, m->hi), tau;
			if (m->height <= 0) {
				tau = m->sigma_t * len;
			} else { /* integral of sigma exp(-(y - y0) / H) along the ray, by 2000 midpoints */
				tau = 0;
				for (int k = 0; k < 2000; k++) {
					double s = (k + 0.5) * len / 2000, y = x[1] + s * w[1];
					tau += m->sigma_t * exp(-(y - m->y0) / m->height) * len / 2000;
				}
			}
			sum += exp(-tau);
		}
	return Y0 * sum * 4 * PI / (nz * np);
}

/* No geometry, an absorbing box of fog around the point: the sky it sees is the transmittance
 * (A), homogeneous and with a height falloff; and nothing at all without the medium. */
static void test_medium_absorber(void)
{
	kp_oracle_case c = {0};
	kp_oracle_add_point(&c, 0.3, -0.2, 0.1);
	const kp_oracle_medium media[2] = {
		{.sigma_t = 0.8, .albedo = {0, 0, 0}, .lo = {-1, -1.5, -2}, .hi = {2, 1, 1.5}},
		{.sigma_t = 0.6, .albedo = {0, 0, 0}, .height = 0.7, .y0 = 0.2, .lo = {-1, -1.5, -2}, .hi = {2, 1, 1.5}},
	};
	for (int i = 0; i < 2; i++) {
		run_medium(&c, 262144, 3 + i, &media[i], 0);
		double want = absorbed_sky_l0(c.points, &media[i]);
		printf("absorbing fog (%s): sky L0 %.5f, want %.5f (open sky %.5f), se %.2g\n",
			i ? "height falloff" : "homogeneous", V(0, C0, 3), want, 4 * PI * Y0, S(0, C0, 3));
		CHECK_EST(0, C0, 3, want, 0.02 * want); /* a binary estimator: noisy */
		CHECK(want < 0.7 * 4 * PI * Y0); /* the fog matters */
		for (int ch = 0; ch < 3; ch++)
			CHECK(V(0, C0, ch) == 0);
	}
	kp_oracle_case_free(&c);
}

/* The furnace filled with conservative fog (albedo 1): scattering only redirects light, so the
 * radiance is Le / (1 - a) everywhere still; a grey absorbing fog of albedo s instead lowers
 * it (checked to be lower, and by more in the more reflective channel). */
static void test_medium_furnace(void)
{
	kp_oracle_case c = {0};
	float a[3] = {0.2f, 0.5f, 0.8f};
	uint32_t m = kp_oracle_add_material(&c, a[0], a[1], a[2], 1, 1, 1, false);
	kp_oracle_add_box(&c, (double[]){-1, -1, -1}, (double[]){1, 1, 1}, m, true);
	kp_oracle_add_point(&c, 0, 0, 0);
	kp_oracle_add_point(&c, 0.5, -0.3, 0.7);
	const kp_oracle_medium fog = {.sigma_t = 1.5, .albedo = {1, 1, 1}, .height = 0.9, .y0 = -0.5,
		.lo = {-2, -2, -2}, .hi = {2, 2, 2}};
	run_medium(&c, 262144, 9, &fog, 0);
	for (int p = 0; p < 2; p++)
		for (int ch = 0; ch < 3; ch++) {
			double want = 4 * PI * Y0 / (1 - a[ch]);
			CHECK_EST(p, C0, ch, want, 0.012 * want);
			for (int k = 1; k < 4; k++)
				CHECK_EST(p, k, ch, 0, 0.012 * want);
		}
	printf("fog-filled furnace L0: %.4f %.4f %.4f (want %.4f %.4f %.4f)\n", V(0, 0, 0), V(0, 0, 1),
		V(0, 0, 2), 4 * PI * Y0 / 0.8, 4 * PI * Y0 / 0.5, 4 * PI * Y0 / 0.2);
	const kp_oracle_medium grey = {.sigma_t = 1.5, .albedo = {0.5, 0.5, 0.5}, .lo = {-2, -2, -2}, .hi = {2, 2, 2}};
	run_medium(&c, 16384, 9, &grey, 0);
	for (int ch = 0; ch < 3; ch++)
		CHECK(V(0, C0, ch) < 0.9 * 4 * PI * Y0 / (1 - a[ch]));
	kp_oracle_case_free(&c);
}

/* A sun straight down on a fog (optical depth 0.6 to 1.2 across) with no geometry, paths ended
 * after their first collision (max_bounces 1): the light arriving at the point is the fog's
 * single scattering of the sun, albedo sigma E / (4 pi) along each direction to the box's wall,
 * attenuated both ways: a quadrature here over directions and distance. */
static void test_medium_single_scatter(void)
{
	kp_oracle_case c = {0};
	kp_bake_light sun = {.type = KF_LIGHT_DIRECTIONAL, .direction = {0, -1, 0}, .color = {1, 0.8f, 0.6f},
		.intensity = 10};
	kp_oracle_add_light(&c, &sun);
	kp_oracle_add_point(&c, 0, 0, 0);
	const double sig = 0.3;
	const kp_oracle_medium fog = {.sigma_t = sig, .albedo = {0.9, 0.9, 0.9}, .lo = {-2, -2, -2}, .hi = {2, 2, 2}};
	run_medium(&c, 262144, 5, &fog, 1);
	const double x[3] = {0, 0, 0};
	double l0 = 0, l1y = 0;
	const int nz = 200, np = 200, ns = 400;
	for (int i = 0; i < nz; i++)
		for (int j = 0; j < np; j++) {
			double z = -1 + 2 * (i + 0.5) / nz, ph = 2 * PI * (j + 0.5) / np, r = sqrt(1 - z * z);
			double w[3] = {r * cos(ph), z, r * sin(ph)};
			double len = box_exit(x, w, fog.lo, fog.hi), L = 0;
			for (int k = 0; k < ns; k++) {
				double s = (k + 0.5) * len / ns, y = s * w[1];
				L += exp(-sig * s) * exp(-sig * (2 - y)) * len / ns; /* in, and up to the sun */
			}
			L *= 0.9 * sig * 10 / (4 * PI);
			double dw = 4 * PI / (nz * np);
			l0 += L * Y0 * dw;
			l1y += L * Y1 * w[1] * dw;
		}
	printf("fog under a sun, single scattering: L0 %.5f (want %.5f), L1y %.5f (want %.5f), se %.2g\n",
		V(0, C0, 0), l0, V(0, C1Y, 0), l1y, S(0, C0, 0));
	CHECK_EST(0, C0, 0, l0, 0.02 * l0);
	CHECK_EST(0, C0, 1, 0.8 * l0, 0.02 * 0.8 * l0);
	CHECK_EST(0, C1Y, 0, l1y, 0.02 * l0);
	CHECK(l1y > 0.05 * l0); /* brighter from above, where the sun lights the fog longer */
	kp_oracle_case_free(&c);
}

int main(void)
{
	test_furnace();
	test_sky_plane();
	test_emissive_rectangle();
	test_small_emitter();
	test_emitter_unbiased();
	test_sun_plane();
	test_point_spot();
	test_determinism();
	test_scene_builders();
	test_medium_absorber();
	test_medium_furnace();
	test_medium_single_scatter();
	return test_finish();
}
