/* sh.h - real L1 spherical harmonics in the basis pipeline/bake.h defines (coefficient order
 * 0, y, z, x), shared by the CPU baker, its tests and the other backends. */
#ifndef KILN_PIPELINE_SH_H
#define KILN_PIPELINE_SH_H

#ifdef __cplusplus
extern "C" {
#endif

#define KP_SH_Y0 0.28209479177387814 /* 1 / (2 sqrt(pi)) */
#define KP_SH_Y1 0.48860251190291992 /* sqrt(3 / (4 pi)) */
#define KP_PI 3.14159265358979323846

/* The 4 basis values Y_c(w) at unit direction w. */
void kp_sh_basis(const double w[3], double y[4]);

/* Radiance in unit direction w of channel ch of a baked [coef][channel] block sh[16]. */
double kp_sh_eval(const float sh[16], int ch, const double w[3]);

/* Irradiance on a surface with unit normal n of channel ch of sh[16]: the clamped-cosine
 * convolution E(n) = pi Y0 L0 + (2 pi / 3) sum_m Y_m(n) L_m (Ramamoorthi & Hanrahan 2001;
 * exact when the radiance has no band above 1, e.g. the furnace's uniform field). */
double kp_sh_irradiance(const float sh[16], int ch, const double n[3]);

#ifdef __cplusplus
}
#endif
#endif
