/* linalg.h - the small vector and matrix algebra that formats/ and pipeline/ share.
 *
 * Matrices are 4x4, column-major as glTF stores them: m[col*4 + row], so a point transforms
 * as p' = M p with the translation in m[12..14]. Quaternions are (x, y, z, w), glTF's order.
 * Everything is double precision: transforms multiply through deep refnode chains, and a
 * world a few kilometres wide must not lose millimetres. */
#ifndef KILN_LINALG_H
#define KILN_LINALG_H

#include <math.h>
#include <stdbool.h>
#include <string.h>

typedef struct kf_vec3 { double x, y, z; } kf_vec3;
typedef struct kf_mat4 { double m[16]; } kf_mat4;
typedef struct kf_aabb { kf_vec3 lo, hi; } kf_aabb;

static inline kf_vec3 kf_v3(double x, double y, double z) { kf_vec3 r = {x, y, z}; return r; }
static inline kf_vec3 kf_v3_add(kf_vec3 a, kf_vec3 b) { return kf_v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline kf_vec3 kf_v3_sub(kf_vec3 a, kf_vec3 b) { return kf_v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline kf_vec3 kf_v3_scale(kf_vec3 a, double s) { return kf_v3(a.x * s, a.y * s, a.z * s); }
static inline double kf_v3_dot(kf_vec3 a, kf_vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline kf_vec3 kf_v3_cross(kf_vec3 a, kf_vec3 b)
{
	return kf_v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline double kf_v3_len(kf_vec3 a) { return sqrt(kf_v3_dot(a, a)); }
static inline kf_vec3 kf_v3_norm(kf_vec3 a)
{
	double l = kf_v3_len(a);
	return l > 0 ? kf_v3_scale(a, 1.0 / l) : kf_v3(0, 0, 0);
}
static inline kf_vec3 kf_v3_min(kf_vec3 a, kf_vec3 b) { return kf_v3(fmin(a.x, b.x), fmin(a.y, b.y), fmin(a.z, b.z)); }
static inline kf_vec3 kf_v3_max(kf_vec3 a, kf_vec3 b) { return kf_v3(fmax(a.x, b.x), fmax(a.y, b.y), fmax(a.z, b.z)); }
static inline double kf_v3_get(kf_vec3 a, int i) { return i == 0 ? a.x : i == 1 ? a.y : a.z; }

static inline kf_mat4 kf_mat4_identity(void)
{
	kf_mat4 r;
	memset(&r, 0, sizeof r);
	r.m[0] = r.m[5] = r.m[10] = r.m[15] = 1.0;
	return r;
}

/* r = a * b (apply b first, then a). */
static inline kf_mat4 kf_mat4_mul(const kf_mat4 *a, const kf_mat4 *b)
{
	kf_mat4 r;
	for (int c = 0; c < 4; c++)
		for (int rr = 0; rr < 4; rr++) {
			double s = 0;
			for (int k = 0; k < 4; k++)
				s += a->m[k * 4 + rr] * b->m[c * 4 + k];
			r.m[c * 4 + rr] = s;
		}
	return r;
}

/* M = T * R * S, glTF's node transform from translation, rotation quaternion (x,y,z,w) and
 * scale. The quaternion is normalised first. */
static inline kf_mat4 kf_mat4_trs(const double t[3], const double q_in[4], const double s[3])
{
	double x = q_in[0], y = q_in[1], z = q_in[2], w = q_in[3];
	double n = sqrt(x * x + y * y + z * z + w * w);
	if (n > 0) { x /= n; y /= n; z /= n; w /= n; } else { w = 1; }
	kf_mat4 r;
	r.m[0] = (1 - 2 * (y * y + z * z)) * s[0];
	r.m[1] = (2 * (x * y + z * w)) * s[0];
	r.m[2] = (2 * (x * z - y * w)) * s[0];
	r.m[3] = 0;
	r.m[4] = (2 * (x * y - z * w)) * s[1];
	r.m[5] = (1 - 2 * (x * x + z * z)) * s[1];
	r.m[6] = (2 * (y * z + x * w)) * s[1];
	r.m[7] = 0;
	r.m[8] = (2 * (x * z + y * w)) * s[2];
	r.m[9] = (2 * (y * z - x * w)) * s[2];
	r.m[10] = (1 - 2 * (x * x + y * y)) * s[2];
	r.m[11] = 0;
	r.m[12] = t[0]; r.m[13] = t[1]; r.m[14] = t[2]; r.m[15] = 1;
	return r;
}

static inline kf_vec3 kf_mat4_point(const kf_mat4 *a, kf_vec3 p)
{
	return kf_v3(a->m[0] * p.x + a->m[4] * p.y + a->m[8] * p.z + a->m[12],
		a->m[1] * p.x + a->m[5] * p.y + a->m[9] * p.z + a->m[13],
		a->m[2] * p.x + a->m[6] * p.y + a->m[10] * p.z + a->m[14]);
}

static inline kf_vec3 kf_mat4_dir(const kf_mat4 *a, kf_vec3 d)
{
	return kf_v3(a->m[0] * d.x + a->m[4] * d.y + a->m[8] * d.z,
		a->m[1] * d.x + a->m[5] * d.y + a->m[9] * d.z,
		a->m[2] * d.x + a->m[6] * d.y + a->m[10] * d.z);
}

/* Determinant of the upper 3x3 (negative: the transform mirrors, so winding flips). */
static inline double kf_mat4_det3(const kf_mat4 *a)
{
	const double *m = a->m;
	return m[0] * (m[5] * m[10] - m[9] * m[6]) - m[4] * (m[1] * m[10] - m[9] * m[2]) +
		m[8] * (m[1] * m[6] - m[5] * m[2]);
}

/* Inverse-transpose of the upper 3x3, for normals; returns false if singular. */
static inline bool kf_mat4_normal_matrix(const kf_mat4 *a, double out[9])
{
	const double *m = a->m;
	double det = kf_mat4_det3(a);
	if (!(fabs(det) > 1e-300))
		return false;
	double id = 1.0 / det;
	/* cofactor matrix / det = inverse transpose; out is column-major 3x3 */
	out[0] = (m[5] * m[10] - m[9] * m[6]) * id;
	out[1] = -(m[4] * m[10] - m[8] * m[6]) * id;
	out[2] = (m[4] * m[9] - m[8] * m[5]) * id;
	out[3] = -(m[1] * m[10] - m[9] * m[2]) * id;
	out[4] = (m[0] * m[10] - m[8] * m[2]) * id;
	out[5] = -(m[0] * m[9] - m[8] * m[1]) * id;
	out[6] = (m[1] * m[6] - m[5] * m[2]) * id;
	out[7] = -(m[0] * m[6] - m[4] * m[2]) * id;
	out[8] = (m[0] * m[5] - m[4] * m[1]) * id;
	return true;
}

/* Full inverse of an affine matrix (last row 0 0 0 1); false if singular. */
static inline bool kf_mat4_inverse_affine(const kf_mat4 *a, kf_mat4 *out)
{
	double nm[9];
	if (!kf_mat4_normal_matrix(a, nm))
		return false;
	/* nm is inverse-transpose; the inverse's 3x3 is its transpose */
	kf_mat4 r = kf_mat4_identity();
	for (int c = 0; c < 3; c++)
		for (int rr = 0; rr < 3; rr++)
			r.m[c * 4 + rr] = nm[rr * 3 + c];
	kf_vec3 t = kf_v3(a->m[12], a->m[13], a->m[14]);
	kf_vec3 it = kf_mat4_dir(&r, t);
	r.m[12] = -it.x; r.m[13] = -it.y; r.m[14] = -it.z;
	*out = r;
	return true;
}

/* True when every entry is finite, the last row is 0 0 0 1 and the 3x3 part is invertible
 * (no zero scale). */
static inline bool kf_mat4_valid(const kf_mat4 *a)
{
	for (int i = 0; i < 16; i++)
		if (!isfinite(a->m[i]))
			return false;
	if (a->m[3] != 0 || a->m[7] != 0 || a->m[11] != 0 || a->m[15] != 1)
		return false;
	return fabs(kf_mat4_det3(a)) > 1e-12;
}

static inline kf_aabb kf_aabb_empty(void)
{
	kf_aabb b = {{INFINITY, INFINITY, INFINITY}, {-INFINITY, -INFINITY, -INFINITY}};
	return b;
}
static inline void kf_aabb_add(kf_aabb *b, kf_vec3 p) { b->lo = kf_v3_min(b->lo, p); b->hi = kf_v3_max(b->hi, p); }
static inline bool kf_aabb_overlap(const kf_aabb *a, const kf_aabb *b)
{
	return a->lo.x <= b->hi.x && b->lo.x <= a->hi.x && a->lo.y <= b->hi.y && b->lo.y <= a->hi.y &&
		a->lo.z <= b->hi.z && b->lo.z <= a->hi.z;
}
/* World bounds of a local box under an affine transform (the 8 corners, exactly). */
static inline kf_aabb kf_aabb_transform(const kf_aabb *b, const kf_mat4 *m)
{
	kf_aabb r = kf_aabb_empty();
	for (int i = 0; i < 8; i++) {
		kf_vec3 p = kf_v3(i & 1 ? b->hi.x : b->lo.x, i & 2 ? b->hi.y : b->lo.y, i & 4 ? b->hi.z : b->lo.z);
		kf_aabb_add(&r, kf_mat4_point(m, p));
	}
	return r;
}

#endif
