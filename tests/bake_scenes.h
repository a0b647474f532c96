/* bake_scenes.h - hand-built kp_bake_scene helpers for the bake tests: quads, inward boxes,
 * materials and lights appended to growable arrays (released by kp_bake_scene_free), and the
 * closed forms the tests compare with. */
#ifndef KILN_TEST_BAKE_SCENES_H
#define KILN_TEST_BAKE_SCENES_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline/bake/bake.h"

static inline void *bs_grow(void *p, uint32_t count, size_t size)
{
	/* capacity doubles at powers of two */
	if (count == 0 || (count & (count - 1)) == 0) {
		p = realloc(p, size * (count ? 2 * count : 1));
		if (!p)
			abort();
	}
	return p;
}

static inline uint32_t bs_material(kp_bake_scene *s, float r, float g, float b, float er, float eg,
	float eb, bool double_sided)
{
	s->materials = bs_grow(s->materials, s->material_count, sizeof *s->materials);
	kp_bake_material *m = &s->materials[s->material_count];
	memset(m, 0, sizeof *m);
	m->base_color[0] = r; m->base_color[1] = g; m->base_color[2] = b; m->base_color[3] = 1;
	m->emissive[0] = er; m->emissive[1] = eg; m->emissive[2] = eb;
	m->double_sided = double_sided;
	return s->material_count++;
}

static inline void bs_tri(kp_bake_scene *s, const double a[3], const double b[3], const double c[3],
	const double n[3], uint32_t mat, uint32_t flags)
{
	s->tris = bs_grow(s->tris, s->tri_count, sizeof *s->tris);
	kp_bake_tri *t = &s->tris[s->tri_count++];
	memset(t, 0, sizeof *t);
	const double *v[3] = { a, b, c };
	for (int i = 0; i < 3; i++) {
		for (int k = 0; k < 3; k++) {
			t->p[i][k] = (float)v[i][k];
			t->n[i][k] = (float)n[k];
		}
		for (int k = 0; k < 4; k++)
			t->color[i][k] = 1;
	}
	t->material = mat;
	t->flags = flags;
}

/* Quad corner c, edges e1, e2; front side along e1 x e2. */
static inline void bs_quad(kp_bake_scene *s, const double c[3], const double e1[3], const double e2[3],
	uint32_t mat, uint32_t flags)
{
	double p1[3], p2[3], p3[3], n[3];
	for (int k = 0; k < 3; k++) {
		p1[k] = c[k] + e1[k];
		p2[k] = c[k] + e1[k] + e2[k];
		p3[k] = c[k] + e2[k];
	}
	n[0] = e1[1] * e2[2] - e1[2] * e2[1];
	n[1] = e1[2] * e2[0] - e1[0] * e2[2];
	n[2] = e1[0] * e2[1] - e1[1] * e2[0];
	double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
	for (int k = 0; k < 3; k++)
		n[k] /= l;
	bs_tri(s, c, p1, p2, n, mat, flags);
	bs_tri(s, c, p2, p3, n, mat, flags);
}

/* Axis-aligned box [lo, hi] with every face's front inside. */
static inline void bs_box_inward(kp_bake_scene *s, const double lo[3], const double hi[3], uint32_t mat)
{
	double d[3] = { hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2] };
	double X[3] = { d[0], 0, 0 }, Y[3] = { 0, d[1], 0 }, Z[3] = { 0, 0, d[2] };
	double cx[3] = { hi[0], lo[1], lo[2] }, cy[3] = { lo[0], hi[1], lo[2] }, cz[3] = { lo[0], lo[1], hi[2] };
	bs_quad(s, lo, Y, Z, mat, 0);  /* x = lo, normal +x */
	bs_quad(s, cx, Z, Y, mat, 0);  /* x = hi, normal -x */
	bs_quad(s, lo, Z, X, mat, 0);  /* y = lo, normal +y */
	bs_quad(s, cy, X, Z, mat, 0);  /* y = hi, normal -y */
	bs_quad(s, lo, X, Y, mat, 0);  /* z = lo, normal +z */
	bs_quad(s, cz, Y, X, mat, 0);  /* z = hi, normal -z */
}

static inline kp_bake_light *bs_light(kp_bake_scene *s, kf_light_type type)
{
	s->lights = bs_grow(s->lights, s->light_count, sizeof *s->lights);
	kp_bake_light *l = &s->lights[s->light_count++];
	memset(l, 0, sizeof *l);
	l->type = type;
	l->color[0] = l->color[1] = l->color[2] = 1;
	return l;
}

static inline void bs_region(kp_bake_scene *s, double x0, double y0, double z0, double x1, double y1, double z1)
{
	s->region.lo = kf_v3(x0, y0, z0);
	s->region.hi = kf_v3(x1, y1, z1);
}

/* View factor from a differential area to a parallel a x b rectangle whose corner lies on the
 * area's normal at distance c (the standard closed form). */
static inline double bs_view_factor_corner(double a, double b, double c)
{
	double A = a / c, B = b / c;
	double sa = sqrt(1 + A * A), sb = sqrt(1 + B * B);
	return (A / sa * atan(B / sa) + B / sb * atan(A / sb)) / (2 * M_PI);
}

/* Solid angle of that rectangle. */
static inline double bs_solid_angle_corner(double a, double b, double c)
{
	return atan(a * b / (c * sqrt(a * a + b * b + c * c)));
}

/* Sums of the corner forms over the four sub-rectangles of [x0, x1] x [z0, z1] around the
 * foot (px, pz) of the point (which must lie inside). */
static inline double bs_view_factor_rect(double x0, double x1, double z0, double z1, double px,
	double pz, double c)
{
	return bs_view_factor_corner(x1 - px, z1 - pz, c) + bs_view_factor_corner(px - x0, z1 - pz, c) +
		bs_view_factor_corner(x1 - px, pz - z0, c) + bs_view_factor_corner(px - x0, pz - z0, c);
}

static inline double bs_solid_angle_rect(double x0, double x1, double z0, double z1, double px,
	double pz, double c)
{
	return bs_solid_angle_corner(x1 - px, z1 - pz, c) + bs_solid_angle_corner(px - x0, z1 - pz, c) +
		bs_solid_angle_corner(x1 - px, pz - z0, c) + bs_solid_angle_corner(px - x0, pz - z0, c);
}

/* A busy room: an inward box open to the sky at +z, a thin two-sided panel, an emissive quad
 * under the ceiling, a point, a spot and a sun (the determinism and gather-stop tests' scene). */
static inline void bs_busy_scene(kp_bake_scene *s)
{
	memset(s, 0, sizeof *s);
	uint32_t wall = bs_material(s, 0.7f, 0.5f, 0.3f, 0, 0, 0, false);
	uint32_t thin = bs_material(s, 0.2f, 0.8f, 0.4f, 0, 0, 0, true);
	uint32_t lamp = bs_material(s, 0.1f, 0.1f, 0.1f, 3, 2, 1, false);
	double lo[3] = { -1, -1, -1 }, hi[3] = { 1, 1, 1 };
	bs_box_inward(s, lo, hi, wall);
	s->tri_count -= 2; /* open the +z face to the sky and the sun */
	double c[3] = { -0.6, -0.3, -0.5 }, e1[3] = { 1.1, 0.3, 0.2 }, e2[3] = { 0.1, 0.9, 0.4 };
	bs_quad(s, c, e1, e2, thin, 0);
	double c2[3] = { -0.3, 0.98, -0.3 }, e3[3] = { 0.6, 0, 0 }, e4[3] = { 0, 0, 0.6 };
	bs_quad(s, c2, e3, e4, lamp, 0); /* faces down from just under the ceiling */
	kp_bake_light *p = bs_light(s, KF_LIGHT_POINT);
	p->position[0] = 0.5; p->position[1] = 0.5; p->position[2] = 0.2;
	p->intensity = 4; p->range = 3;
	kp_bake_light *sp = bs_light(s, KF_LIGHT_SPOT);
	sp->position[0] = -0.5; sp->position[1] = 0.8; sp->position[2] = 0.5;
	sp->direction[1] = -1;
	sp->intensity = 10; sp->cos_inner = 0.9f; sp->cos_outer = 0.7f;
	kp_bake_light *sun = bs_light(s, KF_LIGHT_DIRECTIONAL);
	sun->direction[0] = 0.3; sun->direction[1] = -0.5; sun->direction[2] = -0.81;
	sun->intensity = 5;
	bs_region(s, -1.2, -1.2, -1.2, 1.2, 1.2, 1.2);
}

/* 27 points on a 3 x 3 x 3 lattice of pitch 0.7 m about the busy room's centre (81 doubles). */
static inline void bs_busy_points(double *pts)
{
	for (int i = 0; i < 27; i++) {
		pts[i * 3] = -0.7 + 0.7 * (i % 3);
		pts[i * 3 + 1] = -0.7 + 0.7 * (i / 3 % 3);
		pts[i * 3 + 2] = -0.7 + 0.7 * (i / 9);
	}
}

/* True when the test runs under AddressSanitizer (smaller parameters, same assertions). */
static inline bool bs_sanitized(void)
{
#if defined(__SANITIZE_ADDRESS__)
	return true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
	return true;
#else
	return false;
#endif
#else
	return false;
#endif
}

#endif
