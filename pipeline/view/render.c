/* render.c - kiln render's ray tracer (render.h says what a pixel is). */
#include "pipeline/view/render.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/shmath.h"
#include "pipeline/bake/bake_threads.h"
#include "pipeline/bake/direct.h"
#include "pipeline/bake/surfel.h"

const char *const kp_view_names[KP_VIEW_COUNT] = {
	"lit", "gi", "skyvis", "albedo", "normal", "resolution", "volumes",
};

static double dot3(const double a[3], const double b[3])
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const double a[3], const double b[3], double o[3])
{
	o[0] = a[1] * b[2] - a[2] * b[1];
	o[1] = a[2] * b[0] - a[0] * b[2];
	o[2] = a[0] * b[1] - a[1] * b[0];
}

static bool norm3(double v[3])
{
	double l = sqrt(dot3(v, v));
	if (!(l > 0) || !isfinite(l))
		return false;
	for (int k = 0; k < 3; k++)
		v[k] /= l;
	return true;
}

bool kp_camera_look(kp_camera *c, const double eye[3], const double at[3], const double up[3])
{
	double f[3] = { at[0] - eye[0], at[1] - eye[1], at[2] - eye[2] }, r[3], u[3];
	if (!norm3(f))
		return false;
	cross3(f, up, r);
	/* parallel (within rounding) to the up hint: no roll to take from it */
	if (!(sqrt(dot3(r, r)) > 1e-9 * sqrt(dot3(up, up))) || !norm3(r))
		return false;
	cross3(r, f, u);
	memcpy(c->eye, eye, sizeof c->eye);
	memcpy(c->fwd, f, sizeof c->fwd);
	memcpy(c->right, r, sizeof c->right);
	memcpy(c->up, u, sizeof c->up);
	return true;
}

bool kp_camera_from_matrix(kp_camera *c, const kf_mat4 *m)
{
	double x[3] = { m->m[0], m->m[1], m->m[2] }, y[3] = { m->m[4], m->m[5], m->m[6] };
	double z[3] = { m->m[8], m->m[9], m->m[10] };
	if (!norm3(x) || !norm3(y) || !norm3(z))
		return false;
	double eye[3] = { m->m[12], m->m[13], m->m[14] };
	double at[3] = { eye[0] - z[0], eye[1] - z[1], eye[2] - z[2] };
	return kp_camera_look(c, eye, at, y);
}

void kp_view_spacing_rgb(double s, float rgb[3])
{
	static const float stops[7][3] = {
		{ 1, 0, 0 }, { 1, 0.5f, 0 }, { 1, 1, 0 }, { 0, 1, 0 }, { 0, 1, 1 }, { 0, 0.3f, 1 }, { 1, 0, 1 },
	};
	double x = log2(s) + 3; /* 1/8 m -> 0, 8 m -> 6 */
	if (!(x > 0))
		x = 0;
	if (x > 6)
		x = 6;
	int i = (int)floor(x);
	if (i > 5)
		i = 5;
	double t = x - i;
	for (int k = 0; k < 3; k++)
		rgb[k] = (float)((1 - t) * stops[i][k] + t * stops[i + 1][k]);
}

void kp_view_volume_rgb(uint32_t i, float rgb[3])
{
	static const float hues[8][3] = {
		{ 1, 0.25f, 0.25f }, { 0.25f, 1, 0.25f }, { 0.3f, 0.5f, 1 }, { 1, 1, 0.2f },
		{ 1, 0.3f, 1 }, { 0.2f, 1, 1 }, { 1, 0.6f, 0.1f }, { 1, 1, 1 },
	};
	memcpy(rgb, hues[i % 8], 3 * sizeof *rgb);
}

typedef struct hit {
	double t, p[3], ng[3], ns[3], lam[3];
	uint32_t tri;
} hit;

/* The side of each triangle the runtime draws: 0 both, +1 the side (v1 - v0) x (v2 - v0) points
 * to, -1 the other; the front is where the vertex normals point (kp_bake_tri), which a mirrored
 * instance's winding does not follow */
static int8_t front_of(const kp_bake_tri *t)
{
	double e1[3], e2[3], g[3], n = 0;
	for (int k = 0; k < 3; k++) {
		e1[k] = t->p[1][k] - t->p[0][k];
		e2[k] = t->p[2][k] - t->p[0][k];
	}
	cross3(e1, e2, g);
	for (int k = 0; k < 3; k++)
		n += g[k] * ((double)t->n[0][k] + t->n[1][k] + t->n[2][k]);
	return n < 0 ? -1 : 1;
}

/* The nearest surface the runtime would draw along o + t d (d unit): single-sided triangles
 * seen from behind are passed through, as back-face culling does */
static bool trace(const kp_render_input *in, const int8_t *front, const double o[3],
	const double d[3], hit *h)
{
	float fo[3] = { (float)o[0], (float)o[1], (float)o[2] }, fd[3] = { (float)d[0], (float)d[1], (float)d[2] };
	uint32_t ti;
	float t = kp_bvh_closest_culled(in->bvh, fo, fd, FLT_MAX, front, &ti);
	if (ti == UINT32_MAX)
		return false;
	const kp_bake_tri *tr = &in->scene->tris[ti];
	double p0[3], e1[3], e2[3];
	for (int k = 0; k < 3; k++) {
		p0[k] = tr->p[0][k];
		e1[k] = tr->p[1][k] - p0[k];
		e2[k] = tr->p[2][k] - p0[k];
	}
	double ng[3];
	cross3(e1, e2, ng);
	bool ok = norm3(ng);
	int8_t side = front_of(tr);
	for (int k = 0; k < 3; k++)
		ng[k] *= side;
	h->t = t;
	h->tri = ti;
	for (int k = 0; k < 3; k++)
		h->p[k] = o[k] + d[k] * t;
	/* barycentrics of the hit point */
	double q[3] = { h->p[0] - p0[0], h->p[1] - p0[1], h->p[2] - p0[2] };
	double d00 = dot3(e1, e1), d01 = dot3(e1, e2), d11 = dot3(e2, e2);
	double d20 = dot3(q, e1), d21 = dot3(q, e2), den = d00 * d11 - d01 * d01;
	double l1 = den != 0 ? (d11 * d20 - d01 * d21) / den : 1.0 / 3;
	double l2 = den != 0 ? (d00 * d21 - d01 * d20) / den : 1.0 / 3;
	h->lam[1] = l1 < 0 ? 0 : l1 > 1 ? 1 : l1;
	h->lam[2] = l2 < 0 ? 0 : l2 > 1 - h->lam[1] ? 1 - h->lam[1] : l2;
	h->lam[0] = 1 - h->lam[1] - h->lam[2];
	if (!ok) {
		ng[0] = -d[0];
		ng[1] = -d[1];
		ng[2] = -d[2];
	}
	double ns[3] = { 0, 0, 0 };
	for (int v = 0; v < 3; v++)
		for (int k = 0; k < 3; k++)
			ns[k] += h->lam[v] * tr->n[v][k];
	if (!norm3(ns))
		memcpy(ns, ng, sizeof ns);
	if (dot3(ng, d) > 0) { /* a two-sided triangle's back: its other side faces the eye */
		for (int k = 0; k < 3; k++) {
			ng[k] = -ng[k];
			ns[k] = -ns[k];
		}
	}
	memcpy(h->ng, ng, sizeof ng);
	memcpy(h->ns, ns, sizeof ns);
	return true;
}

static void direct_light(const kp_render_input *in, const hit *h, double e[3])
{
	e[0] = e[1] = e[2] = 0;
	double eps = 1e-4 * (1 + fabs(h->p[0]) + fabs(h->p[1]) + fabs(h->p[2]));
	double org[3] = { h->p[0] + h->ng[0] * eps, h->p[1] + h->ng[1] * eps, h->p[2] + h->ng[2] * eps };
	for (uint32_t li = 0; li < in->light_count; li++) {
		const kp_bake_light *l = &in->lights[li];
		double to[3], dist;
		double arr = kp_light_arrival(l, h->p, to, &dist);
		if (!(arr > 0))
			continue;
		double c = dot3(h->ns, to);
		if (!(c > 0) || !(dot3(h->ng, to) > 0))
			continue;
		double T = kp_bvh_transmittance(in->bvh, org, to, isfinite(dist) ? dist - eps : INFINITY);
		if (!(T > 0))
			continue;
		for (int k = 0; k < 3; k++)
			e[k] += arr * c * T * l->color[k];
	}
}

/* The GI at the hit: what kf_sampler_sample gives the runtime at p + n x offset, with the sky
 * of the volume that serves it. false when no volume does. */
static bool gi_at(const kp_render_input *in, const hit *h, kf_gi_sample *gs)
{
	memset(gs, 0, sizeof *gs);
	if (!in->gi || in->gi->volume_count == 0)
		return false;
	kf_vec3 p = kf_v3(h->p[0], h->p[1], h->p[2]), n = kf_v3(h->ns[0], h->ns[1], h->ns[2]);
	if (kf_sampler_sample(in->gi, p, n, in->normal_offset, NULL, gs) < 0)
		return false;
	/* the sky of the volume that served the point, through its visibility */
	const kp_sky_rgb *sky = in->volume_sky ? &in->volume_sky[gs->volume] : NULL;
	if (sky && sky->set)
		kf_sh_irradiance_total(gs->sh, (const float(*)[3])sky->sh, h->ns[0], h->ns[1], h->ns[2],
			gs->bounce, &gs->sky_vis, gs->total);
	return true;
}

static void shade(const kp_render_input *in, const int8_t *front, kp_view view, const double o[3],
	const double d[3], double out[3])
{
	out[0] = out[1] = out[2] = 0;
	hit h;
	if (!trace(in, front, o, d, &h)) {
		if (view == KP_VIEW_LIT && in->background && in->background->set) {
			double b[4];
			kf_sh_basis(d[0], d[1], d[2], b);
			for (int k = 0; k < 3; k++) {
				double L = 0;
				for (int c = 0; c < 4; c++)
					L += in->background->sh[c][k] * b[c];
				out[k] = L > 0 ? L : 0;
			}
		}
		return;
	}
	const kp_bake_tri *tr = &in->scene->tris[h.tri];
	double alb[3], emi[3];
	kp_tri_shade(in->scene, tr, h.lam, alb, emi, NULL);
	kf_gi_sample gs;
	switch (view) {
	case KP_VIEW_LIT: {
		double ed[3];
		direct_light(in, &h, ed);
		bool g = gi_at(in, &h, &gs);
		for (int k = 0; k < 3; k++) {
			double eg = g && gs.total[k] > 0 ? gs.total[k] : 0;
			out[k] = emi[k] + alb[k] / M_PI * (ed[k] + eg);
		}
		break;
	}
	case KP_VIEW_GI:
		if (gi_at(in, &h, &gs))
			for (int k = 0; k < 3; k++)
				out[k] = gs.total[k] > 0 ? gs.total[k] / M_PI : 0;
		break;
	case KP_VIEW_SKYVIS:
		if (gi_at(in, &h, &gs))
			out[0] = out[1] = out[2] = gs.sky_vis > 0 ? gs.sky_vis / M_PI : 0;
		break;
	case KP_VIEW_ALBEDO:
		memcpy(out, alb, sizeof alb);
		break;
	case KP_VIEW_NORMAL:
		for (int k = 0; k < 3; k++)
			out[k] = h.ns[k] * 0.5 + 0.5;
		break;
	case KP_VIEW_RESOLUTION:
		if (gi_at(in, &h, &gs)) {
			float c[3];
			kp_view_spacing_rgb(cbrt(gs.spacing[0] * gs.spacing[1] * gs.spacing[2]), c);
			double shade_k = (gs.lattice[0] + gs.lattice[1] + gs.lattice[2]) & 1 ? 0.6 : 1;
			for (int k = 0; k < 3; k++)
				out[k] = c[k] * shade_k;
		} else {
			out[0] = out[1] = out[2] = 0.15;
		}
		break;
	case KP_VIEW_VOLUMES: {
		double f = 0.2 + 0.8 * fabs(dot3(h.ns, d));
		for (int k = 0; k < 3; k++)
			out[k] = alb[k] * f;
		break;
	}
	default:
		break;
	}
}

/* The ray through image-plane point (x, y) (pixels, y down) */
static void ray_dir(const kp_camera *c, double x, double y, double d[3])
{
	double th = tan(c->yfov / 2), aspect = (double)c->width / c->height;
	double sx = (2 * x / c->width - 1) * th * aspect, sy = (1 - 2 * y / c->height) * th;
	for (int k = 0; k < 3; k++)
		d[k] = c->fwd[k] + sx * c->right[k] + sy * c->up[k];
	norm3(d);
}

typedef struct job {
	const kp_render_input *in;
	const kp_camera *cam;
	kp_view view;
	float *rgb;
	const int8_t *front; /* per triangle, front_of */
	float *depth; /* volumes view: the distance along each pixel's centre ray, or NULL */
	uint32_t row0;
} job;

static void rows(void *ctx, uint32_t worker, uint64_t begin, uint64_t end)
{
	(void)worker;
	const job *j = ctx;
	const kp_camera *c = j->cam;
	uint32_t aa = j->in->aa ? j->in->aa : 1;
	for (uint64_t r = begin; r < end; r++) {
		uint32_t y = j->row0 + (uint32_t)r;
		for (uint32_t x = 0; x < c->width; x++) {
			double acc[3] = { 0, 0, 0 };
			for (uint32_t sy = 0; sy < aa; sy++)
				for (uint32_t sx = 0; sx < aa; sx++) {
					double d[3], v[3];
					ray_dir(c, x + (sx + 0.5) / aa, y + (sy + 0.5) / aa, d);
					shade(j->in, j->front, j->view, c->eye, d, v);
					for (int k = 0; k < 3; k++)
						acc[k] += v[k];
				}
			float *o = j->rgb + ((size_t)y * c->width + x) * 3;
			for (int k = 0; k < 3; k++)
				o[k] = (float)(acc[k] / (aa * aa));
			if (j->depth) {
				double d[3];
				hit h;
				ray_dir(c, x + 0.5, y + 0.5, d);
				j->depth[(size_t)y * c->width + x] = trace(j->in, j->front, c->eye, d, &h) ? (float)h.t : INFINITY;
			}
		}
	}
}

/* Camera-space (x right, y up, z forward) of world point p */
static void to_cam(const kp_camera *c, const double p[3], double o[3])
{
	double v[3] = { p[0] - c->eye[0], p[1] - c->eye[1], p[2] - c->eye[2] };
	o[0] = dot3(v, c->right);
	o[1] = dot3(v, c->up);
	o[2] = dot3(v, c->fwd);
}

/* Draws the 12 edges of box b (its transform applied to [-1,1]^3) in colour col, depth tested
 * against the surfaces behind each pixel. */
static void draw_box(const kp_camera *c, const kf_mat4 *b, const float col[3], const float *depth,
	float *rgb)
{
	const double near = 1e-3;
	double th = tan(c->yfov / 2), aspect = (double)c->width / c->height;
	for (int e = 0; e < 12; e++) {
		/* edge e: along axis e / 4, the other two axes' signs from e % 4 */
		int ax = e / 4, a1 = (ax + 1) % 3, a2 = (ax + 2) % 3;
		double lo[3], hi[3];
		lo[ax] = -1;
		hi[ax] = 1;
		lo[a1] = hi[a1] = e & 1 ? 1 : -1;
		lo[a2] = hi[a2] = e & 2 ? 1 : -1;
		kf_vec3 wa = kf_mat4_point(b, kf_v3(lo[0], lo[1], lo[2]));
		kf_vec3 wb = kf_mat4_point(b, kf_v3(hi[0], hi[1], hi[2]));
		double A[3] = { wa.x, wa.y, wa.z }, B[3] = { wb.x, wb.y, wb.z }, ca[3], cb[3];
		to_cam(c, A, ca);
		to_cam(c, B, cb);
		/* clip to z >= near */
		if (ca[2] < near && cb[2] < near)
			continue;
		if (ca[2] < near || cb[2] < near) {
			double t = (near - ca[2]) / (cb[2] - ca[2]);
			double m[3];
			for (int k = 0; k < 3; k++)
				m[k] = ca[k] + t * (cb[k] - ca[k]);
			if (ca[2] < near)
				memcpy(ca, m, sizeof m);
			else
				memcpy(cb, m, sizeof m);
		}
		double pa[2] = { (ca[0] / (ca[2] * th * aspect) + 1) * 0.5 * c->width,
			(1 - ca[1] / (ca[2] * th)) * 0.5 * c->height };
		double pb[2] = { (cb[0] / (cb[2] * th * aspect) + 1) * 0.5 * c->width,
			(1 - cb[1] / (cb[2] * th)) * 0.5 * c->height };
		double len = fmax(fabs(pb[0] - pa[0]), fabs(pb[1] - pa[1]));
		if (!isfinite(len))
			continue;
		uint64_t steps = (uint64_t)fmin(ceil(len * 2), 1e6) + 1;
		for (uint64_t s = 0; s <= steps; s++) {
			double t = (double)s / steps;
			/* perspective-correct depth along the edge: interpolate in camera space */
			double px = pa[0] + t * (pb[0] - pa[0]), py = pa[1] + t * (pb[1] - pa[1]);
			if (px < 0 || py < 0 || px >= c->width || py >= c->height)
				continue;
			double iz = (1 - t) / ca[2] + t / cb[2], z = 1 / iz;
			uint32_t ix = (uint32_t)px, iy = (uint32_t)py;
			size_t at = (size_t)iy * c->width + ix;
			/* the distance along the pixel's centre ray at camera depth z */
			double d[3];
			ray_dir(c, ix + 0.5, iy + 0.5, d);
			double dist = z / dot3(d, c->fwd);
			float k = dist <= depth[at] * (1 + 1e-4) ? 1.0f : 0.5f;
			for (int q = 0; q < 3; q++)
				rgb[at * 3 + q] = col[q] * k;
		}
	}
}

int kp_render(const kp_render_input *in, const kp_camera *cam, kp_view view, float *rgb,
	kf_error *err)
{
	float *depth = NULL;
	int8_t *front = kf_mallocarray((size_t)in->scene->tri_count + 1, sizeof *front);
	if (!front)
		return kf_nomem(err, "the sides of %u triangles", in->scene->tri_count);
	for (uint32_t t = 0; t < in->scene->tri_count; t++)
		front[t] = in->scene->tris[t].flags & KP_TRI_TWO_SIDED ? 0 : front_of(&in->scene->tris[t]);
	if (view == KP_VIEW_VOLUMES) {
		depth = kf_mallocarray((size_t)cam->width * cam->height, sizeof *depth);
		if (!depth) {
			free(front);
			return kf_nomem(err, "the depth of a %ux%u image", cam->width, cam->height);
		}
	}
	uint32_t threads = kp_threads_resolve(in->threads);
	/* bands of rows, so progress can be told between them from this thread */
	uint32_t band = cam->height / 20 ? cam->height / 20 : 1;
	for (uint32_t r0 = 0; r0 < cam->height; r0 += band) {
		uint32_t n = cam->height - r0 < band ? cam->height - r0 : band;
		job j = { in, cam, view, rgb, front, depth, r0 };
		kp_parallel_for(threads, n, 1, rows, &j, NULL);
		if (in->progress)
			in->progress(in->progress_user, r0 + n, cam->height);
	}
	if (depth) {
		for (uint32_t b = 0; b < in->box_count; b++) {
			float col[3];
			kp_view_volume_rgb(b, col);
			draw_box(cam, &in->boxes[b], col, depth, rgb);
		}
		free(depth);
	}
	free(front);
	return 0;
}
