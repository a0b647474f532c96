/* volume_fixture.h - synthetic SH volumes for the volume-file, KTX2 and sampler tests: smooth
 * analytic functions of position, so expected values are known exactly. */
#ifndef KILN_VOLUME_FIXTURE_H
#define KILN_VOLUME_FIXTURE_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "formats/compress.h"
#include "formats/linalg.h"
#include "formats/volume.h"

/* World position of voxel (i, j, k)'s centre: local -1 + (2i + 1) / n per axis. */
static inline kf_vec3 fx_voxel_world(const kf_volume *v, uint32_t i, uint32_t j, uint32_t k)
{
	kf_vec3 u = kf_v3(-1 + (2.0 * i + 1) / v->dims[0], -1 + (2.0 * j + 1) / v->dims[1],
		-1 + (2.0 * k + 1) / v->dims[2]);
	return kf_mat4_point(&v->transform, u);
}

/* A smooth field: component k (= coef * 4 + channel) at world point p. Band 0 positive,
 * band 1 signed, magnitudes like baked radiance (0.1 .. 10). */
static inline double fx_smooth(int k, kf_vec3 p)
{
	double s = sin(0.7 * p.x + 0.3 * k) * cos(0.5 * p.y - 0.2 * k) + 0.3 * sin(0.9 * p.z + k);
	return k < 4 ? 2.5 + (1 + 0.4 * k) * (1.2 + s) : (0.5 + 0.1 * k) * s;
}

/* A field linear in world position: a_k + b_k . p (trilinear interpolation reproduces it). */
static inline double fx_linear(int k, kf_vec3 p)
{
	return (k < 4 ? 3.0 : 0.2) + 0.01 * k + (0.05 + 0.01 * k) * p.x - (0.03 - 0.002 * k) * p.y +
		0.02 * (k % 5) * p.z;
}

/* A volume named name with dims and transform, formats b0/b1, SH from fn at the voxel
 * centres into *sh_out (malloc'd, caller frees; may be NULL), encoded. Returns 0 or -1. */
static inline int fx_make(kf_volume *v, const char *name, uint32_t nx, uint32_t ny, uint32_t nz,
	const kf_mat4 *transform, kf_band0_format b0, kf_band1_format b1,
	double (*fn)(int, kf_vec3), float **sh_out, kf_error *err)
{
	memset(v, 0, sizeof *v);
	v->name = strdup(name);
	v->wad = strdup("test_wad");
	v->transform = *transform;
	v->priority = 3;
	v->voxel_size = 0.5;
	v->dims[0] = nx; v->dims[1] = ny; v->dims[2] = nz;
	v->band0 = b0;
	v->band1 = b1;
	for (int i = 0; i < 32; i++)
		v->bake_key[i] = (uint8_t)(i * 37 + 11);
	size_t n = kf_volume_voxels(v);
	float *sh = malloc(n * 16 * sizeof(float));
	for (uint32_t k = 0; k < nz; k++)
		for (uint32_t j = 0; j < ny; j++)
			for (uint32_t i = 0; i < nx; i++) {
				kf_vec3 p = fx_voxel_world(v, i, j, k);
				size_t idx = ((size_t)k * ny + j) * nx + i;
				for (int c = 0; c < 16; c++)
					sh[idx * 16 + c] = (float)fn(c, p);
			}
	int rc = kf_volume_encode(v, sh, err);
	if (sh_out)
		*sh_out = sh;
	else
		free(sh);
	return rc;
}

/* A rotated, non-uniformly scaled, translated box (about 6 x 4 x 3 m). */
static inline kf_mat4 fx_box(void)
{
	double t[3] = {10.5, -2.25, 4.0}, q[4] = {0.1, 0.3, -0.2, 0.93}, s[3] = {3.0, 2.0, 1.5};
	return kf_mat4_trs(t, q, s);
}

#endif
