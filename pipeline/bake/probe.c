/* probe.c - see probe.h. */
#include "pipeline/bake/probe.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/cube.h"
#include "formats/shmath.h"
#include "formats/sampler.h"
#include "pipeline/bake/direct.h"
#include "pipeline/bake/fog.h"
#include "pipeline/bake/settings.h"
#include "pipeline/bake/surfel.h"

/* Barycentric coordinates of point h on triangle t (h on its plane). */
static void barycentric(const kp_bake_tri *t, const double h[3], double lam[3])
{
	double e1[3], e2[3], d[3];
	for (int k = 0; k < 3; k++) {
		e1[k] = (double)t->p[1][k] - t->p[0][k];
		e2[k] = (double)t->p[2][k] - t->p[0][k];
		d[k] = h[k] - t->p[0][k];
	}
	double d11 = 0, d12 = 0, d22 = 0, dp1 = 0, dp2 = 0;
	for (int k = 0; k < 3; k++) {
		d11 += e1[k] * e1[k];
		d12 += e1[k] * e2[k];
		d22 += e2[k] * e2[k];
		dp1 += d[k] * e1[k];
		dp2 += d[k] * e2[k];
	}
	double den = d11 * d22 - d12 * d12;
	double b = den != 0 ? (d22 * dp1 - d12 * dp2) / den : 0;
	double c = den != 0 ? (d11 * dp2 - d12 * dp1) / den : 0;
	b = fmin(fmax(b, 0), 1);
	c = fmin(fmax(c, 0), 1 - b);
	lam[0] = 1 - b - c;
	lam[1] = b;
	lam[2] = c;
}

/* The sky's radiance towards d. */
static void sky_radiance(const kp_probe_sky *sky, const double d[3], float out[3])
{
	out[0] = out[1] = out[2] = 0;
	if (!sky)
		return;
	if (sky->rgba && sky->w && sky->h) {
		/* the inverse of formats/sky.c kp_sky_texel_dir: v = theta / pi from the zenith,
		 * u - 1/2 = atan2(x, -z) / (2 pi) */
		double v = acos(fmin(fmax(d[1], -1), 1)) / KF_PI;
		double u = atan2(d[0], -d[2]) / (2 * KF_PI) + 0.5;
		uint32_t x = (uint32_t)fmin(floor(u * sky->w), sky->w - 1);
		uint32_t y = (uint32_t)fmin(floor(v * sky->h), sky->h - 1);
		const float *px = sky->rgba + ((size_t)y * sky->w + x) * 4;
		for (int k = 0; k < 3; k++)
			out[k] = px[k];
	} else if (sky->sh) {
		double y[4];
		kf_sh_basis(d[0], d[1], d[2], y);
		for (int k = 0; k < 3; k++) {
			double l = 0;
			for (int c = 0; c < 4; c++)
				l += sky->sh[c][k] * y[c];
			out[k] = (float)(l > 0 ? l : 0);
		}
	}
}

/* The sky a texel whose centre ray meets nothing shows: the mean of the sky over a sub x sub
 * grid of directions across the texel, over those that meet nothing either (a texel spans
 * up to 1/24 of the sphere, and the sky's sun is a few of its EXR's texels). */
static void sky_texel(const kp_bvh *bvh, const double pos[3], uint32_t f, uint32_t i, uint32_t j,
	uint32_t edge, const kp_probe_sky *sky, float out[3])
{
	out[0] = out[1] = out[2] = 0;
	if (!sky)
		return;
	uint32_t sub = edge >= 32 ? 2 : 64 / edge;
	sub = sub > 16 ? 16 : sub;
	float o[3] = { (float)pos[0], (float)pos[1], (float)pos[2] };
	double acc[3] = { 0, 0, 0 };
	uint32_t seen = 0;
	for (uint32_t b = 0; b < sub; b++)
		for (uint32_t a = 0; a < sub; a++) {
			double d[3];
			kf_cube_dir_sc(f, 2.0 * (i + (a + 0.5) / sub) / edge - 1.0,
				2.0 * (j + (b + 0.5) / sub) / edge - 1.0, d);
			float df[3] = { (float)d[0], (float)d[1], (float)d[2] };
			uint32_t hit = UINT32_MAX;
			kp_bvh_closest(bvh, o, df, FLT_MAX, &hit);
			if (hit != UINT32_MAX)
				continue;
			float l[3];
			sky_radiance(sky, d, l);
			for (int k = 0; k < 3; k++)
				acc[k] += l[k];
			seen++;
		}
	for (int k = 0; k < 3; k++)
		out[k] = seen ? (float)(acc[k] / seen) : 0;
}

/* Fills texel x for the ray pos + s dir; *pt is the next free point slot; the distance
 * (*dist) to what the ray meets (INFINITY: the sky). */
static void trace_texel(const kp_bake_scene *scene, const kp_bvh *bvh, const double pos[3],
	uint32_t f, uint32_t i, uint32_t j, uint32_t edge, const kp_probe_sky *sky, double spacing,
	kp_probe_texel *x, double *points, uint32_t *pt, double *dist)
{
	double dir[3];
	kf_cube_dir(f, i, j, edge, dir);
	float o[3] = { (float)pos[0], (float)pos[1], (float)pos[2] };
	float d[3] = { (float)dir[0], (float)dir[1], (float)dir[2] };
	uint32_t ti = UINT32_MAX;
	float s = kp_bvh_closest(bvh, o, d, FLT_MAX, &ti);
	memset(x, 0, sizeof *x);
	*dist = ti == UINT32_MAX ? INFINITY : s;
	if (ti == UINT32_MAX) {
		x->point = KP_PROBE_SKY;
		sky_texel(bvh, pos, f, i, j, edge, sky, x->radiance);
		return;
	}
	const kp_bake_tri *t = &scene->tris[ti];
	double e1[3], e2[3], ng[3];
	for (int k = 0; k < 3; k++) {
		e1[k] = (double)t->p[1][k] - t->p[0][k];
		e2[k] = (double)t->p[2][k] - t->p[0][k];
	}
	ng[0] = e1[1] * e2[2] - e1[2] * e2[1];
	ng[1] = e1[2] * e2[0] - e1[0] * e2[2];
	ng[2] = e1[0] * e2[1] - e1[1] * e2[0];
	double len = sqrt(ng[0] * ng[0] + ng[1] * ng[1] + ng[2] * ng[2]);
	double side = 0;
	for (int v = 0; v < 3; v++)
		side += ng[0] * t->n[v][0] + ng[1] * t->n[v][1] + ng[2] * t->n[v][2];
	double sgn = side < 0 ? -1.0 : 1.0;
	for (int k = 0; k < 3; k++)
		ng[k] = len > 0 ? sgn * ng[k] / len : 0;
	double facing = ng[0] * dir[0] + ng[1] * dir[1] + ng[2] * dir[2];
	bool two_sided = (t->flags & KP_TRI_TWO_SIDED) || scene->materials[t->material].double_sided;
	if (facing > 0) {
		if (!two_sided) {
			x->point = KP_PROBE_BLACK;
			return;
		}
		for (int k = 0; k < 3; k++)
			ng[k] = -ng[k];
	}
	double h[3], lam[3], alb[3], emi[3], el[3], q[3];
	for (int k = 0; k < 3; k++)
		h[k] = pos[k] + (double)s * dir[k];
	barycentric(t, h, lam);
	kp_tri_shade(scene, t, lam, alb, emi, NULL);
	kp_direct_at(scene, bvh, h, ng, spacing * KP_BAKE_SHADOW_OFFSET, el); /* as the bakers' */
	for (int k = 0; k < 3; k++) {
		x->normal[k] = (float)ng[k];
		x->albedo[k] = (float)alb[k];
		x->radiance[k] = (float)(emi[k] + alb[k] / KF_PI * el[k]);
		q[k] = h[k] + ng[k] * spacing * KP_PROBE_POINT_OFFSET;
	}
	x->point = (int32_t)*pt;
	memcpy(points + 3 * (size_t)*pt, q, sizeof q);
	(*pt)++;
}

/* The fog along texel x's ray pos + t dir, t in [0, len]: its transmittance, the lights'
 * single scattering and the weight of the GI's S (probe.h). cap: where the equal pieces end
 * (the scene region's far side; the rest is one piece). */
enum { KP_PROBE_FOG_SPANS = 4 };
static void texel_fog(const kp_bake_scene *scene, const kp_bvh *bvh, const double pos[3],
	const double dir[3], double len, double cap, kp_probe_texel *x)
{
	/* KP_PROBE_FOG_SPANS spans of KP_FOG_TAPS pieces each over [0, min(len, cap)], then the rest:
	 * the texel's ray is one, where the walks' segments are many */
	double dl[3] = { 0, 0, 0 }, gi[2][3] = { { 0, 0, 0 }, { 0, 0, 0 } }, Tall = 1;
	double end = fmin(len, cap > 0 ? cap : 0);
	for (uint32_t sp = 0; sp <= KP_PROBE_FOG_SPANS; sp++) {
		double a = sp < KP_PROBE_FOG_SPANS ? end * sp / KP_PROBE_FOG_SPANS : end;
		double b = sp < KP_PROBE_FOG_SPANS ? end * (sp + 1) / KP_PROBE_FOG_SPANS : len;
		if (!(b > a))
			continue;
		double o[3] = { pos[0] + a * dir[0], pos[1] + a * dir[1], pos[2] + a * dir[2] };
		double tap[KP_FOG_TAPS + 1], wt[KP_FOG_TAPS + 1][4], T;
		bool tail = sp == KP_PROBE_FOG_SPANS;
		uint32_t np = kp_fog_pieces(scene->fogs, scene->fog_count, o, dir, b - a, tail ? 0 : b - a,
			(b - a) / KP_FOG_TAPS, 0.5, tap, wt, &T);
		for (uint32_t k = 0; k < np; k++) {
			double p[3] = { o[0] + tap[k] * dir[0], o[1] + tap[k] * dir[1], o[2] + tap[k] * dir[2] }, e[3];
			/* S of the lights = E / 4 pi, the tap standing for its piece */
			kp_direct_medium(scene, bvh, p, 0.5 * end / (KP_PROBE_FOG_SPANS * KP_FOG_TAPS), e);
			double f1 = isinf(len) ? 0 : fmin(1, (a + tap[k]) / len); /* how far to the hit */
			for (int ch = 0; ch < 3; ch++) {
				dl[ch] += Tall * wt[k][ch] * e[ch] / (4 * KF_PI);
				gi[0][ch] += Tall * wt[k][ch] * (1 - f1);
				gi[1][ch] += Tall * wt[k][ch] * f1;
			}
		}
		Tall *= T;
	}
	x->fog_t = (float)Tall;
	for (int ch = 0; ch < 3; ch++) {
		x->fog_direct[ch] = (float)dl[ch];
		x->fog_gi[0][ch] = (float)gi[0][ch];
		x->fog_gi[1][ch] = (float)gi[1][ch];
	}
}

int kp_probe_view_make(const kp_bake_scene *scene, const kp_bvh *bvh, const double pos[3],
	uint32_t edge, double spacing, const kp_probe_sky *sky, kp_probe_view *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (edge < KP_PROBE_EDGE_MIN || edge > KP_PROBE_EDGE_MAX)
		return kf_fail(err, KF_ERR_INTERNAL, "reflection probe: %u texels a face, not in %d..%d",
			edge, KP_PROBE_EDGE_MIN, KP_PROBE_EDGE_MAX);
	size_t n = (size_t)KF_CUBE_FACES * edge * edge;
	out->edge = edge;
	out->capture = -1;
	out->texels = kf_calloc(n, sizeof *out->texels);
	out->points = kf_mallocarray(n * 3 + 3, sizeof *out->points);
	if (!out->texels || !out->points)
		return kf_nomem(err, "reflection probe: a cube of %u texels a face", edge);
	uint32_t pt = 0;
	const kf_aabb *r = &scene->region;
	const double rlo[3] = { r->lo.x, r->lo.y, r->lo.z }, rhi[3] = { r->hi.x, r->hi.y, r->hi.z };
	for (uint32_t f = 0; f < KF_CUBE_FACES; f++)
		for (uint32_t j = 0; j < edge; j++)
			for (uint32_t i = 0; i < edge; i++) {
				kp_probe_texel *x = &out->texels[((size_t)f * edge + j) * edge + i];
				double len;
				trace_texel(scene, bvh, pos, f, i, j, edge, sky, spacing, x, out->points, &pt, &len);
				if (scene->fog_count && x->point != KP_PROBE_BLACK) {
					double dir[3];
					kf_cube_dir(f, i, j, edge, dir);
					texel_fog(scene, bvh, pos, dir, len, kp_fog_box_exit(rlo, rhi, pos, dir), x);
				}
			}
	if (scene->fog_count) {
		out->capture = (int32_t)pt;
		memcpy(out->points + 3 * (size_t)pt, pos, 3 * sizeof *pos);
		pt++;
	}
	out->point_count = pt;
	return 0;
}

void kp_probe_shade(const kp_probe_view *v, const float *sh, const kp_probe_sky *sky, float *rgba)
{
	uint32_t e = v->edge;
	const float (*sky_sh)[3] = sky ? sky->sh : NULL;
	for (uint32_t f = 0; f < KF_CUBE_FACES; f++)
		for (uint32_t j = 0; j < e; j++)
			for (uint32_t i = 0; i < e; i++) {
				size_t ti = ((size_t)f * e + j) * e + i;
				const kp_probe_texel *x = &v->texels[ti];
				float *o = rgba + 4 * ti;
				o[3] = 1;
				if (x->point == KP_PROBE_BLACK) {
					o[0] = o[1] = o[2] = 0;
				} else if (x->point == KP_PROBE_SKY) {
					memcpy(o, x->radiance, 3 * sizeof *o); /* the view's mean of the sky */
				} else {
					double total[3];
					kf_sh_irradiance_total(sh + 16 * (size_t)x->point, sky_sh, x->normal[0],
						x->normal[1], x->normal[2], NULL, NULL, total);
					for (int k = 0; k < 3; k++)
						o[k] = (float)(x->radiance[k] + x->albedo[k] / KF_PI * total[k]);
				}
				if (v->capture >= 0 && x->point != KP_PROBE_BLACK) { /* through the fog */
					/* the GI's S at the capture point and at the hit, the sky's share with it */
					double s0[3], s1[3] = { 0, 0, 0 };
					kf_fog_inscatter(sh + 16 * (size_t)v->capture, sky_sh, s0);
					if (x->point >= 0)
						kf_fog_inscatter(sh + 16 * (size_t)x->point, sky_sh, s1);
					for (int k = 0; k < 3; k++)
						o[k] = (float)(x->fog_t * o[k] + x->fog_direct[k] + x->fog_gi[0][k] * s0[k] +
							x->fog_gi[1][k] * s1[k]);
				}
			}
}

void kp_probe_project(const float *rgba, uint32_t edge, float sh[4][3])
{
	double acc[4][3] = { { 0 } };
	for (uint32_t f = 0; f < KF_CUBE_FACES; f++)
		for (uint32_t j = 0; j < edge; j++)
			for (uint32_t i = 0; i < edge; i++) {
				double d[3], y[4];
				kf_cube_dir(f, i, j, edge, d);
				kf_sh_basis(d[0], d[1], d[2], y);
				double w = kf_cube_texel_solid_angle(i, j, edge);
				const float *px = rgba + 4 * (((size_t)f * edge + j) * edge + i);
				for (int c = 0; c < 4; c++)
					for (int k = 0; k < 3; k++)
						acc[c][k] += px[k] * y[c] * w;
			}
	for (int c = 0; c < 4; c++)
		for (int k = 0; k < 3; k++)
			sh[c][k] = (float)acc[c][k];
}

void kp_probe_soften(const float in[4][3], double desaturate, double directionality,
	float out[4][3])
{
	for (int c = 0; c < 4; c++) {
		double lum = 0.2126 * in[c][0] + 0.7152 * in[c][1] + 0.0722 * in[c][2];
		double keep = c == 0 ? 1 : directionality;
		for (int k = 0; k < 3; k++)
			out[c][k] = (float)(keep * (lum + (1 - desaturate) * (in[c][k] - lum)));
	}
}

void kp_probe_view_free(kp_probe_view *v)
{
	free(v->texels);
	free(v->points);
	memset(v, 0, sizeof *v);
}
