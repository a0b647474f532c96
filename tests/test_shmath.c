/* test_shmath.c - L1 SH basis, irradiance and product (formats/shmath.h) against quadrature
 * over the sphere, which knows nothing of the closed forms. */
#include <math.h>
#include <stdint.h>

#include "formats/shmath.h"
#include "test.h"

/* Equal-area midpoint grid: z uniform in [-1,1], phi uniform: every cell has solid angle
 * 4 pi / (NZ * NPHI). Smooth integrands converge as h^2; the clamped cosine's kink costs a
 * little more, hence the tolerances below. */
enum { NZ = 400, NPHI = 800 };

typedef double (*sphere_fn)(const double w[3], const void *ctx);

static double integrate(sphere_fn f, const void *ctx)
{
	double sum = 0, dw = 4 * M_PI / ((double)NZ * NPHI);
	for (int i = 0; i < NZ; i++) {
		double z = -1 + (i + 0.5) * 2.0 / NZ, r = sqrt(1 - z * z);
		for (int j = 0; j < NPHI; j++) {
			double ph = (j + 0.5) * 2 * M_PI / NPHI;
			double w[3] = {r * cos(ph), r * sin(ph), z};
			sum += f(w, ctx);
		}
	}
	return sum * dw;
}

/* the basis written out independently of kf_sh_basis: Y0, 0.488603 y, z, x */
static double ybasis(int c, const double w[3])
{
	const double y0 = 0.5 / sqrt(M_PI), y1 = sqrt(3.0 / (4 * M_PI));
	return c == 0 ? y0 : c == 1 ? y1 * w[1] : c == 2 ? y1 * w[2] : y1 * w[0];
}

static double field(const double sh[4], const double w[3])
{
	double s = 0;
	for (int c = 0; c < 4; c++)
		s += sh[c] * ybasis(c, w);
	return s;
}

typedef struct ctx_ij { int i, j; } ctx_ij;
static double f_ortho(const double w[3], const void *p)
{
	const ctx_ij *c = p;
	return ybasis(c->i, w) * ybasis(c->j, w);
}

typedef struct ctx_irr { const double *sh; double n[3]; } ctx_irr;
static double f_irr(const double w[3], const void *p)
{
	const ctx_irr *c = p;
	double cs = c->n[0] * w[0] + c->n[1] * w[1] + c->n[2] * w[2];
	return cs > 0 ? field(c->sh, w) * cs : 0;
}

typedef struct ctx_prod { const double *a, *b; int k; } ctx_prod;
static double f_prod(const double w[3], const void *p)
{
	const ctx_prod *c = p;
	return field(c->a, w) * field(c->b, w) * ybasis(c->k, w);
}

static uint64_t rng = 88172645463325252ull;
static double urand(void)
{
	rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
	return (double)(rng >> 11) / 9007199254740992.0;
}

int main(void)
{
	/* constants are the exact closed forms (bake.h's 0.282095 / 0.488603 rounded) */
	CHECK_NEAR(KF_SH_Y0, 0.282095, 5e-7);
	CHECK_NEAR(KF_SH_Y1, 0.488603, 5e-7);
	CHECK_NEAR(KF_SH_Y0 * KF_SH_Y0 * 4 * M_PI, 1.0, 1e-15);

	/* kf_sh_eval: the field in a direction, against the basis written out here */
	for (int t = 0; t < 8; t++) {
		double sh[4] = {urand() * 2 - 1, urand() * 2 - 1, urand() * 2 - 1, urand() * 2 - 1};
		double w[3] = {urand() * 2 - 1, urand() * 2 - 1, urand() * 2 - 1};
		double l = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
		for (int k = 0; k < 3; k++)
			w[k] /= l;
		CHECK_NEAR(kf_sh_eval(sh, w[0], w[1], w[2]), field(sh, w), 1e-12);
	}

	/* basis is what bake.h says, coefficient order 0, y, z, x */
	double b[4];
	kf_sh_basis(0.6, 0.0, 0.8, b);
	CHECK_NEAR(b[0], 0.282095, 1e-6);
	CHECK_NEAR(b[1], 0.0, 0);
	CHECK_NEAR(b[2], 0.488603 * 0.8, 1e-6);
	CHECK_NEAR(b[3], 0.488603 * 0.6, 1e-6);

	/* orthonormal over the sphere */
	for (int i = 0; i < 4; i++)
		for (int j = 0; j < 4; j++) {
			ctx_ij c = {i, j};
			CHECK_NEAR(integrate(f_ortho, &c), i == j ? 1.0 : 0.0, 2e-5);
		}

	/* uniform radiance 1: sh0 = 4 pi Y0; irradiance pi whatever the normal */
	double one[4] = {4 * M_PI * KF_SH_Y0, 0, 0, 0};
	CHECK_NEAR(kf_sh_irradiance(one, 0, 1, 0), M_PI, 1e-12);
	CHECK_NEAR(kf_sh_irradiance(one, 0.6, 0, -0.8), M_PI, 1e-12);

	/* irradiance of random L1 fields at random normals vs cosine-weighted quadrature */
	double worst = 0;
	for (int t = 0; t < 6; t++) {
		double sh[4];
		for (int c = 0; c < 4; c++)
			sh[c] = urand() * 2 - 1;
		sh[0] += 3; /* mostly positive radiance, as light is */
		double n[3] = {urand() - 0.5, urand() - 0.5, urand() - 0.5};
		double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
		for (int a = 0; a < 3; a++)
			n[a] /= l;
		ctx_irr c = {sh, {n[0], n[1], n[2]}};
		double q = integrate(f_irr, &c), e = kf_sh_irradiance(sh, n[0], n[1], n[2]);
		CHECKF(fabs(q - e) < 2e-4 * fabs(q), "quadrature %.8g closed form %.8g", q, e);
		worst = fmax(worst, fabs(q - e) / fabs(q));
	}
	printf("irradiance vs quadrature: worst relative difference %.2g\n", worst);

	/* the product's L1 projection vs quadrature of a(w) b(w) Y_k(w) */
	for (int t = 0; t < 3; t++) {
		double a[4], bb[4], p[4];
		for (int c = 0; c < 4; c++) {
			a[c] = urand() * 2 - 1;
			bb[c] = urand() * 2 - 1;
		}
		kf_sh_product(a, bb, p);
		for (int k = 0; k < 4; k++) {
			ctx_prod c = {a, bb, k};
			CHECK_NEAR(p[k], integrate(f_prod, &c), 1e-5);
		}
		double alias[4] = {a[0], a[1], a[2], a[3]};
		kf_sh_product(alias, bb, alias); /* out may alias an input */
		for (int k = 0; k < 4; k++)
			CHECK_NEAR(alias[k], p[k], 0);
	}

	/* a uniform white unit sky through visibility V gives V back: the A channel is the
	 * irradiance of exactly that sky, and total = bounce + sky_vis */
	float sh16[16];
	for (int i = 0; i < 16; i++)
		sh16[i] = (float)(urand() * 2 - 1);
	sh16[0] += 4; sh16[1] += 4; sh16[2] += 4; sh16[3] += 4;
	float white[4][3] = {{0}};
	for (int ch = 0; ch < 3; ch++)
		white[0][ch] = (float)(4 * M_PI * KF_SH_Y0);
	double bounce[3], vis, total[3], nx = 0.48, ny = 0.6, nz = 0.64;
	kf_sh_irradiance_total(sh16, white, nx, ny, nz, bounce, &vis, total);
	for (int ch = 0; ch < 3; ch++) {
		/* the bounce against quadrature of channel ch's field ([coef][RGBA] layout) */
		double l[4] = {sh16[ch], sh16[4 + ch], sh16[8 + ch], sh16[12 + ch]};
		ctx_irr c = {l, {nx, ny, nz}};
		double q = integrate(f_irr, &c);
		CHECKF(fabs(bounce[ch] - q) < 2e-4 * fabs(q), "bounce %.8g quadrature %.8g", bounce[ch], q);
		CHECK_NEAR(total[ch], bounce[ch] + vis, 1e-6 * fabs(total[ch]));
	}
	/* a sky of colour (r, g, b) from straight above (an L1 lobe) scales per channel */
	float sky[4][3] = {{1, 2, 3}, {0.5f, 1, 1.5f}, {0}, {0}};
	kf_sh_irradiance_total(sh16, sky, nx, ny, nz, bounce, &vis, total);
	double d0 = total[0] - bounce[0];
	CHECK(fabs(d0) > 1e-3);
	CHECK_NEAR(total[1] - bounce[1], 2 * d0, 1e-9 * fabs(d0) + 1e-12);
	CHECK_NEAR(total[2] - bounce[2], 3 * d0, 1e-9 * fabs(d0) + 1e-12);
	/* no sky: total is the bounce */
	kf_sh_irradiance_total(sh16, NULL, nx, ny, nz, bounce, NULL, total);
	for (int ch = 0; ch < 3; ch++)
		CHECK_NEAR(total[ch], bounce[ch], 0);

	/* the runtime's rule for negative irradiance (docs/engine.md): light from one direction d
	 * (a delta's L1 projection, Y_c(d) per channel, A too) reconstructs to 1/4 + cos / 2 at
	 * angle theta from d (pi Y0^2 + (2 pi / 3) Y1^2 cos, per unit of the delta), negative past
	 * 120 degrees: there each term is 0, elsewhere the reconstruction unchanged */
	{
		double d[3] = {0.36, 0.48, 0.8}, yd[4];
		kf_sh_basis(d[0], d[1], d[2], yd);
		float lobe[16];
		for (int c = 0; c < 4; c++)
			for (int ch = 0; ch < 4; ch++)
				lobe[c * 4 + ch] = (float)(yd[c] * (ch + 1));
		float skyd[4][3] = {{0}};
		for (int c = 0; c < 4; c++)
			for (int ch = 0; ch < 3; ch++)
				skyd[c][ch] = (float)(yd[c] * 2); /* the same lobe as the sky */
		int negative = 0;
		for (int k = 0; k <= 36; k++) {
			double th = k * M_PI / 36, cth = cos(th);
			/* a normal at angle th from d, in the plane of d and (0.8, 0, -0.36)/|.| */
			double o[3] = {0.8, 0, -0.36}, ol = sqrt(0.8 * 0.8 + 0.36 * 0.36), n[3];
			for (int a = 0; a < 3; a++)
				n[a] = cth * d[a] + sin(th) * o[a] / ol;
			kf_sh_irradiance_total(lobe, skyd, n[0], n[1], n[2], bounce, &vis, total);
			for (int ch = 0; ch < 3; ch++) {
				double raw = kf_sh_irradiance_of(lobe, ch, n);
				CHECK_NEAR(raw, (ch + 1) * (0.25 + 0.5 * cth), 1e-6 * (ch + 1));
				CHECK(bounce[ch] == (raw > 0 ? raw : 0));
				CHECK(bounce[ch] >= 0 && total[ch] >= bounce[ch]);
				negative += raw < 0;
			}
			double rawv = kf_sh_irradiance_of(lobe, 3, n);
			CHECK(vis == (rawv > 0 ? rawv : 0));
		}
		CHECK(negative > 0); /* the clamp was reached */
	}
	return test_finish();
}
