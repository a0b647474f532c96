/* cube.h - the cube map convention of kiln's reflection-probe cubemaps: Vulkan's (and GL's)
 * "cube map face selection" (Vulkan spec, Cube Map Face Selection and Transformations), so a
 * samplerCube over the KTX2 file kiln writes returns texel (face, i, j) for direction
 * kf_cube_dir(face, i, j). Faces in KTX2's order: 0 +X, 1 -X, 2 +Y, 3 -Y, 4 +Z, 5 -Z; in a face
 * s runs across (texel column i) and t down (row j), both (index + 0.5) / edge:
 *
 *   face  major axis  sc   tc          direction of (sc, tc) = (2s - 1, 2t - 1)
 *   +X    +rx         -rz  -ry         ( 1,  -tc, -sc)
 *   -X    -rx         +rz  -ry         (-1,  -tc,  sc)
 *   +Y    +ry         +rx  +rz         ( sc,  1,   tc)
 *   -Y    -ry         +rx  -rz         ( sc, -1,  -tc)
 *   +Z    +rz         +rx  -ry         ( sc, -tc,  1)
 *   -Z    -rz         -rx  -ry         (-sc, -tc, -1)
 *
 * with s = (sc / |ma| + 1) / 2, t = (tc / |ma| + 1) / 2. The axes are the world's (glTF, +Y
 * up), as for every other direction kiln stores: an engine whose world is left-handed flips
 * its lookup vector's z, as it would for any glTF content. Header only: the baker, the
 * runtime sampler and the tests use the same arithmetic. */
#ifndef KILN_CUBE_H
#define KILN_CUBE_H

#include <math.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

enum { KF_CUBE_FACES = 6 };

/* The unit direction through (sc, tc) in [-1, 1]^2 of face f. */
static inline void kf_cube_dir_sc(uint32_t f, double sc, double tc, double d[3])
{
	double x, y, z;
	switch (f) {
	case 0: x = 1; y = -tc; z = -sc; break;
	case 1: x = -1; y = -tc; z = sc; break;
	case 2: x = sc; y = 1; z = tc; break;
	case 3: x = sc; y = -1; z = -tc; break;
	case 4: x = sc; y = -tc; z = 1; break;
	default: x = -sc; y = -tc; z = -1; break;
	}
	double l = sqrt(x * x + y * y + z * z);
	d[0] = x / l; d[1] = y / l; d[2] = z / l;
}

/* The unit direction through the centre of texel (i, j) of face f, edge texels a side. */
static inline void kf_cube_dir(uint32_t f, uint32_t i, uint32_t j, uint32_t edge, double d[3])
{
	kf_cube_dir_sc(f, 2.0 * (i + 0.5) / edge - 1.0, 2.0 * (j + 0.5) / edge - 1.0, d);
}

/* The face direction d (need not be unit, not zero) selects and its s, t in [0, 1]. Ties
 * between axes of equal magnitude go to x, then y (the spec leaves them to the
 * implementation; they are a set of measure zero). */
static inline uint32_t kf_cube_face_st(const double d[3], double *s, double *t)
{
	double ax = fabs(d[0]), ay = fabs(d[1]), az = fabs(d[2]);
	uint32_t f;
	double sc, tc, ma;
	if (ax >= ay && ax >= az) {
		f = d[0] >= 0 ? 0 : 1;
		ma = ax;
		sc = d[0] >= 0 ? -d[2] : d[2];
		tc = -d[1];
	} else if (ay >= az) {
		f = d[1] >= 0 ? 2 : 3;
		ma = ay;
		sc = d[0];
		tc = d[1] >= 0 ? d[2] : -d[2];
	} else {
		f = d[2] >= 0 ? 4 : 5;
		ma = az;
		sc = d[2] >= 0 ? d[0] : -d[0];
		tc = -d[1];
	}
	*s = (sc / ma + 1) / 2;
	*t = (tc / ma + 1) / 2;
	return f;
}

/* The solid angle of texel (i, j) of a face edge texels a side (the same for every face):
 * exact, from the area of a rectangle of the face plane at distance 1 seen from the centre,
 * A(x, y) = atan2(x y, sqrt(x^2 + y^2 + 1)). The texels of a cube sum to 4 pi. */
static inline double kf_cube_texel_solid_angle(uint32_t i, uint32_t j, uint32_t edge)
{
	double x0 = 2.0 * i / edge - 1, x1 = 2.0 * (i + 1) / edge - 1;
	double y0 = 2.0 * j / edge - 1, y1 = 2.0 * (j + 1) / edge - 1;
#define KF_CUBE_A(x, y) atan2((x) * (y), sqrt((x) * (x) + (y) * (y) + 1))
	return KF_CUBE_A(x0, y0) - KF_CUBE_A(x0, y1) - KF_CUBE_A(x1, y0) + KF_CUBE_A(x1, y1);
#undef KF_CUBE_A
}

#ifdef __cplusplus
}
#endif
#endif
