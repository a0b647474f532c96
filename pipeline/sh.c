/* sh.c - L1 SH evaluation and irradiance (basis and layout in pipeline/bake.h). */
#include "sh.h"

void kp_sh_basis(const double w[3], double y[4])
{
	y[0] = KP_SH_Y0;
	y[1] = KP_SH_Y1 * w[1];
	y[2] = KP_SH_Y1 * w[2];
	y[3] = KP_SH_Y1 * w[0];
}

double kp_sh_eval(const float sh[16], int ch, const double w[3])
{
	double y[4];
	kp_sh_basis(w, y);
	double r = 0;
	for (int c = 0; c < 4; c++)
		r += y[c] * sh[c * 4 + ch];
	return r;
}

double kp_sh_irradiance(const float sh[16], int ch, const double n[3])
{
	double y[4];
	kp_sh_basis(n, y);
	/* clamped-cosine zonal coefficients: A0 = pi, A1 = 2 pi / 3 */
	return KP_PI * y[0] * sh[ch] +
		(2.0 * KP_PI / 3.0) * (y[1] * sh[4 + ch] + y[2] * sh[8 + ch] + y[3] * sh[12 + ch]);
}
