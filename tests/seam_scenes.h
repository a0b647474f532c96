/* seam_scenes.h - tessellated meshes for the seam tests (tests/test_seams.c, the Vulkan
 * agreement test) and bench/bench_seams.c: a box room whose faces are split into many
 * triangles (k x k quads, a random insertion triangulation, a fan, long slivers), moved by a
 * seeded rotation and shift, and a UV sphere and a cylinder. Everything is appended to a
 * kp_bake_scene through bake_scenes.h. */
#ifndef KILN_TEST_SEAM_SCENES_H
#define KILN_TEST_SEAM_SCENES_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "bake_scenes.h"
#include "pipeline/bake/lists.h"

/* How each face of the room is triangulated. */
typedef enum ss_tess {
	SS_QUADS,   /* k x k quads, two triangles each */
	SS_RANDOM,  /* two triangles, then k random points each splitting the triangle holding it
	               into three (slivers of every shape) */
	SS_FAN,     /* a fan from the face's centre to k points on each side */
	SS_SLIVERS, /* k strips across the face, two long slivers each */
} ss_tess;

static inline uint64_t ss_next(uint64_t *s)
{
	uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
	z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
	z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
	return z ^ (z >> 31);
}

static inline double ss_unit(uint64_t *s)
{
	return (double)(ss_next(s) >> 11) * (1.0 / 9007199254740992.0);
}

/* A rigid motion: x' = R x + t. */
typedef struct ss_xf {
	double r[9], t[3];
} ss_xf;

static inline void ss_identity(ss_xf *x)
{
	memset(x, 0, sizeof *x);
	x->r[0] = x->r[4] = x->r[8] = 1;
}

/* A uniform random rotation (pipeline/bake/lists.h kp_random_rotation) and a shift of up to
 * `shift` metres per axis. */
static inline void ss_random(ss_xf *x, uint64_t seed, double shift)
{
	kp_random_rotation(seed, x->r);
	uint64_t st = seed ^ 0x3C6EF372FE94F82Bull;
	for (int k = 0; k < 3; k++)
		x->t[k] = shift * ss_unit(&st);
}

/* Rotation about x by ax, then about y by ay (radians), no shift. */
static inline void ss_euler(ss_xf *x, double ax, double ay)
{
	double ca = cos(ax), sa = sin(ax), cb = cos(ay), sb = sin(ay);
	double rx[9] = { 1, 0, 0, 0, ca, -sa, 0, sa, ca }, ry[9] = { cb, 0, sb, 0, 1, 0, -sb, 0, cb };
	memset(x, 0, sizeof *x);
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			for (int k = 0; k < 3; k++)
				x->r[i * 3 + j] += ry[i * 3 + k] * rx[k * 3 + j];
}

static inline void ss_point(const ss_xf *x, const double p[3], double o[3])
{
	for (int i = 0; i < 3; i++)
		o[i] = x->t[i] + x->r[i * 3] * p[0] + x->r[i * 3 + 1] * p[1] + x->r[i * 3 + 2] * p[2];
}

static inline void ss_dir(const ss_xf *x, const double p[3], double o[3])
{
	for (int i = 0; i < 3; i++)
		o[i] = x->r[i * 3] * p[0] + x->r[i * 3 + 1] * p[1] + x->r[i * 3 + 2] * p[2];
}

/* A triangle given in face coordinates (u, v) of the face c + u e1 + v e2, front along
 * e1 x e2, moved by x. */
static inline void ss_face_tri(kp_bake_scene *s, const ss_xf *x, const double c[3], const double e1[3],
	const double e2[3], const double uv[3][2], uint32_t mat, uint32_t flags)
{
	double p[3][3], n[3], w[3][3];
	for (int v = 0; v < 3; v++) {
		for (int k = 0; k < 3; k++)
			p[v][k] = c[k] + uv[v][0] * e1[k] + uv[v][1] * e2[k];
		ss_point(x, p[v], w[v]);
	}
	double nn[3] = { e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0] };
	double l = sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
	for (int k = 0; k < 3; k++)
		nn[k] /= l;
	ss_dir(x, nn, n);
	bs_tri(s, w[0], w[1], w[2], n, mat, flags);
}

/* One face c + [0,1]^2 (e1, e2) triangulated by `tess` with parameter k. */
static inline void ss_face(kp_bake_scene *s, const ss_xf *x, const double c[3], const double e1[3],
	const double e2[3], ss_tess tess, int k, uint64_t seed, uint32_t mat, uint32_t flags)
{
	if (tess == SS_QUADS || tess == SS_SLIVERS) {
		int nu = k, nv = tess == SS_QUADS ? k : 1;
		for (int i = 0; i < nu; i++)
			for (int j = 0; j < nv; j++) {
				double u0 = (double)i / nu, u1 = (double)(i + 1) / nu, v0 = (double)j / nv, v1 = (double)(j + 1) / nv;
				double a[3][2] = { { u0, v0 }, { u1, v0 }, { u1, v1 } }, b[3][2] = { { u0, v0 }, { u1, v1 }, { u0, v1 } };
				ss_face_tri(s, x, c, e1, e2, a, mat, flags);
				ss_face_tri(s, x, c, e1, e2, b, mat, flags);
			}
		return;
	}
	if (tess == SS_FAN) {
		/* the boundary counter-clockwise: k points a side */
		double ctr[2] = { 0.5, 0.5 };
		for (int side = 0; side < 4; side++)
			for (int i = 0; i < k; i++) {
				double f0 = (double)i / k, f1 = (double)(i + 1) / k, a[2], b[2];
				switch (side) {
				case 0: a[0] = f0; a[1] = 0; b[0] = f1; b[1] = 0; break;
				case 1: a[0] = 1; a[1] = f0; b[0] = 1; b[1] = f1; break;
				case 2: a[0] = 1 - f0; a[1] = 1; b[0] = 1 - f1; b[1] = 1; break;
				default: a[0] = 0; a[1] = 1 - f0; b[0] = 0; b[1] = 1 - f1; break;
				}
				double t[3][2] = { { ctr[0], ctr[1] }, { a[0], a[1] }, { b[0], b[1] } };
				ss_face_tri(s, x, c, e1, e2, t, mat, flags);
			}
		return;
	}
	/* SS_RANDOM: k insertions, each splitting the triangle that holds the point into three */
	uint32_t cap = 2 + 2 * (uint32_t)k, n = 2;
	double (*t)[3][2] = malloc(sizeof *t * cap);
	if (!t)
		abort();
	double init[2][3][2] = { { { 0, 0 }, { 1, 0 }, { 1, 1 } }, { { 0, 0 }, { 1, 1 }, { 0, 1 } } };
	memcpy(t, init, sizeof init);
	uint64_t st = seed;
	for (int i = 0; i < k; i++) {
		double q[2] = { ss_unit(&st), ss_unit(&st) };
		for (uint32_t j = 0; j < n; j++) {
			double l[3];
			for (int e = 0; e < 3; e++) {
				const double *a = t[j][(e + 1) % 3], *b = t[j][(e + 2) % 3];
				l[e] = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]);
			}
			if (l[0] <= 0 || l[1] <= 0 || l[2] <= 0)
				continue;
			double v0[2] = { t[j][0][0], t[j][0][1] }, v1[2] = { t[j][1][0], t[j][1][1] }, v2[2] = { t[j][2][0], t[j][2][1] };
			double n0[3][2] = { { v0[0], v0[1] }, { v1[0], v1[1] }, { q[0], q[1] } };
			double n1[3][2] = { { v1[0], v1[1] }, { v2[0], v2[1] }, { q[0], q[1] } };
			double n2[3][2] = { { v2[0], v2[1] }, { v0[0], v0[1] }, { q[0], q[1] } };
			memcpy(t[j], n0, sizeof n0);
			memcpy(t[n++], n1, sizeof n1);
			memcpy(t[n++], n2, sizeof n2);
			break;
		}
	}
	for (uint32_t j = 0; j < n; j++)
		ss_face_tri(s, x, c, e1, e2, t[j], mat, flags);
	free(t);
}

/* The inward box [lo, hi] (every face's front inside), each face triangulated by tess. */
static inline void ss_room(kp_bake_scene *s, const ss_xf *x, const double lo[3], const double hi[3],
	ss_tess tess, int k, uint64_t seed, uint32_t mat)
{
	double d[3] = { hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2] };
	double X[3] = { d[0], 0, 0 }, Y[3] = { 0, d[1], 0 }, Z[3] = { 0, 0, d[2] };
	double cx[3] = { hi[0], lo[1], lo[2] }, cy[3] = { lo[0], hi[1], lo[2] }, cz[3] = { lo[0], lo[1], hi[2] };
	ss_face(s, x, lo, Y, Z, tess, k, seed + 1, mat, 0);
	ss_face(s, x, cx, Z, Y, tess, k, seed + 2, mat, 0);
	ss_face(s, x, lo, Z, X, tess, k, seed + 3, mat, 0);
	ss_face(s, x, cy, X, Z, tess, k, seed + 4, mat, 0);
	ss_face(s, x, lo, X, Y, tess, k, seed + 5, mat, 0);
	ss_face(s, x, cz, Y, X, tess, k, seed + 6, mat, 0);
}

/* A closed box [lo, hi] whose faces point out (a solid), two triangles a face. */
static inline void ss_solid_box(kp_bake_scene *s, const double lo[3], const double hi[3], uint32_t mat)
{
	uint32_t first = s->tri_count;
	bs_box_inward(s, lo, hi, mat);
	for (uint32_t t = first; t < s->tri_count; t++) {
		float tmp[3];
		memcpy(tmp, s->tris[t].p[1], sizeof tmp);
		memcpy(s->tris[t].p[1], s->tris[t].p[2], sizeof tmp);
		memcpy(s->tris[t].p[2], tmp, sizeof tmp);
		for (int v = 0; v < 3; v++)
			for (int k = 0; k < 3; k++)
				s->tris[t].n[v][k] = -s->tris[t].n[v][k];
	}
}

/* A UV sphere (centre c, radius r, `seg` longitudes, `rings` latitudes), outward, flat
 * facets with vertex normals along the radius. */
static inline void ss_sphere(kp_bake_scene *s, const double c[3], double r, int seg, int rings, uint32_t mat)
{
	for (int i = 0; i < rings; i++)
		for (int j = 0; j < seg; j++) {
			double th0 = M_PI * i / rings, th1 = M_PI * (i + 1) / rings;
			double ph0 = 2 * M_PI * j / seg, ph1 = 2 * M_PI * (j + 1) / seg;
			double p[4][3], q[4][3];
			const double th[4] = { th0, th1, th1, th0 }, ph[4] = { ph0, ph0, ph1, ph1 };
			for (int v = 0; v < 4; v++) {
				double dir[3] = { sin(th[v]) * cos(ph[v]), cos(th[v]), sin(th[v]) * sin(ph[v]) };
				for (int k = 0; k < 3; k++) {
					q[v][k] = dir[k];
					p[v][k] = c[k] + r * dir[k];
				}
			}
			/* outward: (p1 - p0) x (p2 - p0) along the radius; the poles' degenerate
			 * quads keep one triangle */
			double nrm[3];
			for (int k = 0; k < 3; k++)
				nrm[k] = (q[0][k] + q[1][k] + q[2][k] + q[3][k]) / 4;
			if (i != rings - 1)
				bs_tri(s, p[0], p[2], p[1], nrm, mat, 0);
			if (i != 0)
				bs_tri(s, p[0], p[3], p[2], nrm, mat, 0);
		}
}

/* A closed cylinder along y (centre of its base c, radius r, height h, `seg` sides), outward. */
static inline void ss_cylinder(kp_bake_scene *s, const double c[3], double r, double h, int seg, uint32_t mat)
{
	double up[3] = { 0, 1, 0 }, down[3] = { 0, -1, 0 };
	double top[3] = { c[0], c[1] + h, c[2] };
	for (int j = 0; j < seg; j++) {
		double a0 = 2 * M_PI * j / seg, a1 = 2 * M_PI * (j + 1) / seg;
		double b0[3] = { c[0] + r * cos(a0), c[1], c[2] + r * sin(a0) }, b1[3] = { c[0] + r * cos(a1), c[1], c[2] + r * sin(a1) };
		double t0[3] = { b0[0], c[1] + h, b0[2] }, t1[3] = { b1[0], c[1] + h, b1[2] };
		double n[3] = { cos(0.5 * (a0 + a1)), 0, sin(0.5 * (a0 + a1)) };
		bs_tri(s, b0, t0, t1, n, mat, 0);
		bs_tri(s, b0, t1, b1, n, mat, 0);
		bs_tri(s, top, t1, t0, up, mat, 0);
		bs_tri(s, c, b0, b1, down, mat, 0);
	}
}

#endif
