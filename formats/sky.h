/* sky.h - the sky as the runtime sees it: an equirectangular radiance map projected onto the
 * same real L1 SH basis as the baked volumes (pipeline/bake/bake.h), so a game applies any sky
 * to the baked sky visibility without a rebake.
 *
 * Sky SH file (kiln writes it beside a wad's outputs, e.g. "sky.json"): UTF-8 JSON,
 *   {
 *     "format": "kiln-sky-sh",
 *     "version": 1,
 *     "source": "manifests/sky/sky_day.exr",       (the EXR it came from, as given)
 *     "basis": "...",                               (human-readable reminder, ignored)
 *     "sh": [[r, g, b], [r, g, b], [r, g, b], [r, g, b]]
 *   }
 * with sh[c][ch] = integral over the sphere of L_sky(w) Y_c(w) dw, Y_0 = 0.282095,
 * Y_1 = 0.488603 w.y, Y_2 = 0.488603 w.z, Y_3 = 0.488603 w.x, world = glTF axes (+Y up),
 * w the direction towards the sky. Numbers are printed with 9 significant digits so the
 * floats read back bit-exactly. A reader refuses a version newer than it knows. */
#ifndef KILN_SKY_H
#define KILN_SKY_H

#include <stdint.h>

#include "formats/error.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { KP_SKY_SH_VERSION = 1 };

typedef struct kp_sky_sh {
	float sh[4][3];       /* [coefficient][R, G, B], basis above */
	char source[1024];    /* path of the source EXR, informational ("" = unknown) */
} kp_sky_sh;

/* Direction (glTF world axes, unit) that the centre of texel (u, v) of an equirectangular
 * sky faces, u, v in [0, 1] across and down the image as stored (row 0 = zenith). */
void kp_sky_texel_dir(double u, double v, double dir[3]);

/* Projects a w x h equirectangular RGBA sky (interleaved floats, row 0 = zenith; A is
 * ignored) onto L1 SH: each texel's radiance times its exact solid angle times Y at its
 * centre. Returns 0, or -1 with err on an empty image or a non-finite texel. */
int kp_sky_project(const float *rgba, uint32_t w, uint32_t h, float sh_out[4][3], kf_error *err);

/* Reads an EXR sky (formats/exr) and projects it; out->source is set to path. */
int kp_sky_project_file(const char *path, kp_sky_sh *out, kf_error *err);

/* Writes the sky SH file (format above) atomically: temp file, fsync, rename. */
int kp_sky_sh_write(const char *path, const kp_sky_sh *sky, kf_error *err);

/* Reads a sky SH file; -1 with KF_ERR_SYNTAX / KF_ERR_SCHEMA (path:line:col where known) or
 * KF_ERR_VERSION for a newer format. */
int kp_sky_sh_read(const char *path, kp_sky_sh *out, kf_error *err);

/* The sky turned by rotation R (row-major 3 x 3, taking a world direction w to R w): the SH of
 * L'(w) = L(R^T w). Band 0 is unchanged and the band-1 vector (x, y, z) = (sh[3], sh[1], sh[2])
 * is multiplied by R: L1 rotates exactly, with no resampling of the EXR and no rebake.
 * out may be in. shaders/gi_sample.glsl gi_sky_rotate is the same. */
void kp_sky_sh_rotate(const float in[4][3], const double R[9], float out[4][3]);

/* R of a turn by deg degrees about the world's +Y axis, right-handed (seen from above,
 * counter-clockwise: +X goes towards -Z). */
void kp_sky_yaw_matrix(double deg, double R[9]);

#ifdef __cplusplus
}
#endif
#endif
