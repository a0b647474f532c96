/* shmath.h - real L1 spherical-harmonic arithmetic shared by the baker, the volume tools, the
 * runtime sampler and (in GLSL form) shaders/gi_sample.glsl.
 *
 * Basis (pipeline/bake/bake.h's definition, world axes, +Y up), w a unit direction:
 *    Y_0 = 1/(2 sqrt(pi))          = 0.282095
 *    Y_1 = sqrt(3/(4 pi)) * w.y    = 0.488603 w.y
 *    Y_2 = sqrt(3/(4 pi)) * w.z
 *    Y_3 = sqrt(3/(4 pi)) * w.x
 * A radiance field L(w) is stored as its projection L_c = integral L(w) Y_c(w) dw.
 *
 * Irradiance at a surface with unit normal n is the clamped-cosine convolution
 *    E(n) = integral L(w) max(0, n.w) dw = sum_c A_c L_c Y_c(n),  A_0 = pi, A_1 = 2 pi / 3
 * (Ramamoorthi & Hanrahan 2001: the clamped cosine's zonal coefficients; exact for an L1
 * field, so a test can check it against quadrature).
 *
 * Sky at runtime (the seed: "the sky lighting is joined at runtime, so we can change the sky
 * without rebaking"). The A channel of a bake is the radiance arriving from a white unit sky,
 * i.e. a directional sky visibility V(w). A sky with radiance S(w) (RGB, projected to L1 SH
 * from an EXR at build time) then arrives as S(w) V(w); its L1 projection is the SH product
 * truncated to L1:
 *    (S*V)_0 = Y_0 (S.V)                     (S.V = sum_c S_c V_c)
 *    (S*V)_m = Y_0 (S_0 V_m + S_m V_0),  m = 1..3
 * which is exact for the L1 part of a product of two L1 fields (the band-1 x band-1 terms
 * land in bands 0 and 2 only; band 2 is dropped). For the uniform unit sky, S_0 = 4 pi Y_0
 * and the product returns V itself.
 *
 * Total irradiance as `kiln sample` prints it:
 *    E_total(n) = E(n; RGB SH) + E(n; product(sky RGB SH, A SH))   (per colour channel). */
#ifndef KILN_SHMATH_H
#define KILN_SHMATH_H

#ifdef __cplusplus
extern "C" {
#endif

#define KF_PI 3.14159265358979323846
#define KF_SH_Y0 0.28209479177387814  /* 1 / (2 sqrt(pi)) */
#define KF_SH_Y1 0.48860251190291992  /* sqrt(3 / (4 pi)) */
#define KF_SH_A0 3.14159265358979324  /* pi: clamped-cosine band 0 */
#define KF_SH_A1 2.09439510239319549  /* 2 pi / 3: clamped-cosine band 1 */

enum { KF_SH_COEFFS = 4 };

/* The 4 basis values at unit direction (x, y, z), coefficient order 0, y, z, x. */
static inline void kf_sh_basis(double x, double y, double z, double out[4])
{
	out[0] = KF_SH_Y0;
	out[1] = KF_SH_Y1 * y;
	out[2] = KF_SH_Y1 * z;
	out[3] = KF_SH_Y1 * x;
}

/* Radiance of an L1 field sh[4] in unit direction (x, y, z). */
static inline double kf_sh_eval(const double sh[4], double x, double y, double z)
{
	double b[4];
	kf_sh_basis(x, y, z, b);
	return sh[0] * b[0] + sh[1] * b[1] + sh[2] * b[2] + sh[3] * b[3];
}

/* Irradiance E(n) of radiance field sh[4] on a surface with unit normal (x, y, z). */
static inline double kf_sh_irradiance(const double sh[4], double x, double y, double z)
{
	double b[4];
	kf_sh_basis(x, y, z, b);
	return KF_SH_A0 * sh[0] * b[0] + KF_SH_A1 * (sh[1] * b[1] + sh[2] * b[2] + sh[3] * b[3]);
}

/* out = L1 truncation of the product of fields a and b (out may alias a or b). */
static inline void kf_sh_product(const double a[4], const double b[4], double out[4])
{
	double c0 = KF_SH_Y0 * (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]);
	double c1 = KF_SH_Y0 * (a[0] * b[1] + a[1] * b[0]);
	double c2 = KF_SH_Y0 * (a[0] * b[2] + a[2] * b[0]);
	double c3 = KF_SH_Y0 * (a[0] * b[3] + a[3] * b[0]);
	out[0] = c0; out[1] = c1; out[2] = c2; out[3] = c3;
}

/* Gathers channel ch of a baked SH block laid out [coef][channel] (16 floats, bake.h's
 * layout) into a 4-coefficient field. */
static inline void kf_sh_channel(const float sh16[16], int ch, double out[4])
{
	for (int c = 0; c < 4; c++)
		out[c] = sh16[c * 4 + ch];
}

/* Irradiance on unit normal n of channel ch (0..2 RGB, 3 A) of a baked SH block sh16
 * ([coef][RGBA]). */
static inline double kf_sh_irradiance_of(const float sh16[16], int ch, const double n[3])
{
	double l[4];
	kf_sh_channel(sh16, ch, l);
	return kf_sh_irradiance(l, n[0], n[1], n[2]);
}

/* Irradiance from a baked SH block sh16 ([coef][RGBA]) at unit normal n, as the runtime reads
 * it (docs/engine.md, "Negative irradiance"): bounce[3] = E of the RGB channels; sky_vis = E of
 * A (the irradiance a white unit sky gives); total[3] = bounce + E of product(sky_rgb, A)
 * (sky_rgb [coef][RGB], NULL = no sky, then total = bounce). Each of the three terms is
 * clamped at 0 (the bounce per channel, the sky's per channel, the visibility): the L1
 * reconstruction goes below zero only for light more directional than it can hold, where the
 * true irradiance is small and never negative; where it is not negative it is left exact (a
 * uniform field, a hemisphere of sky). shaders/gi_sample.glsl does the same. Any output may be
 * NULL. */
static inline void kf_sh_irradiance_total(const float sh16[16], const float sky_rgb[4][3],
	double nx, double ny, double nz, double bounce[3], double *sky_vis, double total[3])
{
	double vis[4], e[3];
	kf_sh_channel(sh16, 3, vis);
	for (int ch = 0; ch < 3; ch++) {
		double l[4];
		kf_sh_channel(sh16, ch, l);
		e[ch] = kf_sh_irradiance(l, nx, ny, nz);
		e[ch] = e[ch] > 0 ? e[ch] : 0;
		if (bounce)
			bounce[ch] = e[ch];
		if (total) {
			double t = e[ch];
			if (sky_rgb) {
				double sk[4] = {sky_rgb[0][ch], sky_rgb[1][ch], sky_rgb[2][ch], sky_rgb[3][ch]};
				double p[4];
				kf_sh_product(sk, vis, p);
				double es = kf_sh_irradiance(p, nx, ny, nz);
				t += es > 0 ? es : 0;
			}
			total[ch] = t;
		}
	}
	if (sky_vis) {
		double v = kf_sh_irradiance(vis, nx, ny, nz);
		*sky_vis = v > 0 ? v : 0;
	}
}

#ifdef __cplusplus
}
#endif
#endif
