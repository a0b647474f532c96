/* direct.c - analytic lights on surfels: glTF falloff and spot cone, BVH shadow rays. */
#include "pipeline/bake/direct.h"

#include <math.h>

#include "pipeline/bake/bake_threads.h"
#include "pipeline/bake/fog.h"

double kp_light_arrival(const kp_bake_light *l, const double p[3], double to_light[3], double *dist)
{
	if (l->type == KF_LIGHT_DIRECTIONAL) {
		double n = sqrt(l->direction[0] * l->direction[0] + l->direction[1] * l->direction[1] +
			l->direction[2] * l->direction[2]);
		if (!(n > 0))
			return 0;
		for (int c = 0; c < 3; c++)
			to_light[c] = -l->direction[c] / n;
		*dist = INFINITY;
		return l->intensity;
	}
	double d[3] = { l->position[0] - p[0], l->position[1] - p[1], l->position[2] - p[2] };
	double d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
	double dl = sqrt(d2);
	*dist = dl;
	if (!(dl > 0))
		return 0;
	for (int c = 0; c < 3; c++)
		to_light[c] = d[c] / dl;
	double e = l->intensity / d2;
	if (l->range > 0) {
		/* glTF's recommended window: reaches zero at the range without a hard edge */
		double r = dl / l->range;
		double w = 1 - r * r * r * r;
		w = w < 0 ? 0 : w > 1 ? 1 : w;
		e *= w * w;
	}
	if (l->type == KF_LIGHT_SPOT) {
		double dn = sqrt(l->direction[0] * l->direction[0] + l->direction[1] * l->direction[1] +
			l->direction[2] * l->direction[2]);
		if (!(dn > 0))
			return 0;
		/* cosine between the spot axis and the direction from the light to p */
		double cd = -(to_light[0] * l->direction[0] + to_light[1] * l->direction[1] +
			to_light[2] * l->direction[2]) / dn;
		double scale = 1.0 / fmax(0.001, (double)l->cos_inner - l->cos_outer);
		double off = -l->cos_outer * scale;
		double a = cd * scale + off;
		a = a < 0 ? 0 : a > 1 ? 1 : a;
		e *= a * a;
	}
	return e;
}

typedef struct dl_ctx {
	const kp_bake_scene *scene;
	const kp_bvh *bvh;
	const kp_surfels *s;
	double offset;
	float *out;
} dl_ctx;

uint32_t kp_direct_subsamples(const kp_surfels *s, uint32_t i, double out[KP_DIRECT_SUBSAMPLES][3])
{
	const float *pf = s->pos + (size_t)i * 3, *cf = s->cell + (size_t)i * 3, *n = s->normal + (size_t)i * 3;
	const uint32_t m = KP_DIRECT_SUBSAMPLE_EDGE;
	/* the footprint's box (its half-edges lifted onto the plane, as the list stage's test) on
	 * an m x m grid; a point off the footprint (a partial cell's part beyond its surface) is
	 * left out */
	int dom = KP_SURFEL_AXIS(s->flags[i]), a1 = (dom + 1) % 3, a2 = (dom + 2) % 3;
	double h1 = s->half[(size_t)i * 2], h2 = s->half[(size_t)i * 2 + 1];
	double ea[3] = { 0, 0, 0 }, eb[3] = { 0, 0, 0 };
	ea[a1] = h1;
	eb[a2] = h2;
	if (n[dom] != 0) {
		ea[dom] = -h1 * n[a1] / n[dom];
		eb[dom] = -h2 * n[a2] / n[dom];
	}
	uint32_t keep = 0;
	for (uint32_t y = 0; y < m; y++)
		for (uint32_t x = 0; x < m; x++) {
			uint32_t j = y * m + x;
			double fu = (2.0 * x + 1) / m - 1, fv = (2.0 * y + 1) / m - 1;
			for (int k = 0; k < 3; k++)
				out[j][k] = cf[k] + fu * ea[k] + fv * eb[k];
			if (kp_surfel_bounded(s, i) && !kp_surfel_covers(s, i, fu * h1, fv * h2))
				continue;
			keep |= 1u << j;
		}
	if (keep == 0) { /* a sliver the grid missed: its ray origin (surfel.h KP_SURFEL_SLIVER) */
		for (int k = 0; k < 3; k++)
			out[0][k] = pf[k];
		keep = 1;
	}
	return keep;
}

/* What light l gives at point p of a surface with normal n before shadowing (arrival times
 * cosine, colour not applied; 0 when it does not reach), and the shadow segment: origin o
 * (p offset along n), unit direction to, length tmax. n NULL: a point in a medium (no cosine,
 * no offset). */
static double light_at(const kp_bake_light *l, const double p[3], const double n[3], double offset,
	double o[3], double to[3], double *tmax)
{
	double dist;
	double arr = kp_light_arrival(l, p, to, &dist);
	double cosn = n ? n[0] * to[0] + n[1] * to[1] + n[2] * to[2] : 1;
	if (!(arr > 0) || !(cosn > 0))
		return 0;
	for (int k = 0; k < 3; k++)
		o[k] = n ? p[k] + n[k] * offset : p[k];
	/* the segment ends just short of the light so a lamp's own glass need not be excluded by
	 * hand; distance re-measured from the offset origin */
	*tmax = INFINITY;
	if (isfinite(dist)) {
		double dd[3] = { l->position[0] - o[0], l->position[1] - o[1], l->position[2] - o[2] };
		double len = sqrt(dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]);
		*tmax = len * (1 - 1e-4);
		for (int k = 0; k < 3; k++)
			to[k] = dd[k] / len;
	}
	return arr * cosn;
}

/* The share of a light's arrival that crosses the shadow segment: past the triangles, and
 * through the fog (fog.h) when the scene has any. */
static double shadow(const kp_bake_scene *scene, const kp_bvh *bvh, const double o[3],
	const double to[3], double tmax)
{
	double T = kp_bvh_transmittance(bvh, o, to, tmax);
	if (T > 0 && scene->fog_count)
		T *= kp_fog_transmittance(scene->fogs, scene->fog_count, o, to, 0, tmax);
	return T;
}

static void dl_run(void *vctx, uint32_t worker, uint64_t b, uint64_t e)
{
	(void)worker;
	dl_ctx *c = vctx;
	const kp_surfels *s = c->s;
	double q[KP_DIRECT_SUBSAMPLES][3];
	for (uint64_t i = b; i < e; i++) {
		double n[3], acc[3] = { 0, 0, 0 };
		for (int k = 0; k < 3; k++)
			n[k] = s->normal[i * 3 + k];
		uint32_t keep = kp_direct_subsamples(s, (uint32_t)i, q), kept = 0;
		for (uint32_t j = 0; j < KP_DIRECT_SUBSAMPLES; j++) {
			if (!(keep >> j & 1))
				continue;
			kept++;
			for (uint32_t li = 0; li < c->scene->light_count; li++) {
				const kp_bake_light *l = &c->scene->lights[li];
				double o[3], to[3], tmax;
				double g = light_at(l, q[j], n, c->offset, o, to, &tmax);
				if (!(g > 0))
					continue;
				double T = shadow(c->scene, c->bvh, o, to, tmax);
				if (T > 0)
					for (int k = 0; k < 3; k++)
						acc[k] += g * T * l->color[k];
			}
		}
		for (int k = 0; k < 3; k++)
			c->out[i * 3 + k] = (float)(acc[k] / kept);
	}
}

/* The lights at p (normal n, or NULL: a point of a medium), a point or spot light's falloff no
 * nearer than min_dist (0: none): kp_direct_at and kp_direct_medium. */
static void lights_at(const kp_bake_scene *scene, const kp_bvh *bvh, const double p[3],
	const double n[3], double offset, double min_dist, double out[3])
{
	out[0] = out[1] = out[2] = 0;
	for (uint32_t li = 0; li < scene->light_count; li++) {
		const kp_bake_light *l = &scene->lights[li];
		double o[3], to[3], tmax, dist;
		double g = light_at(l, p, n, offset, o, to, &tmax);
		if (!(g > 0))
			continue;
		if (min_dist > 0) {
			kp_light_arrival(l, p, to, &dist);
			if (isfinite(dist) && dist < min_dist) /* 1 / d^2 no nearer than min_dist */
				g *= (dist / min_dist) * (dist / min_dist);
		}
		double T = shadow(scene, bvh, o, to, tmax);
		if (T > 0)
			for (int k = 0; k < 3; k++)
				out[k] += g * T * l->color[k];
	}
}

void kp_direct_at(const kp_bake_scene *scene, const kp_bvh *bvh, const double p[3],
	const double n[3], double offset, double out[3])
{
	lights_at(scene, bvh, p, n, offset, 0, out);
}

void kp_direct_medium(const kp_bake_scene *scene, const kp_bvh *bvh, const double p[3],
	double min_dist, double out[3])
{
	lights_at(scene, bvh, p, NULL, 0, min_dist, out);
}

int kp_direct_light(const kp_bake_scene *scene, const kp_bvh *bvh, const kp_surfels *s,
	double offset, uint32_t threads, volatile sig_atomic_t *cancel, float *irradiance_out)
{
	dl_ctx c = { scene, bvh, s, offset, irradiance_out };
	return kp_parallel_for(threads, s->count, 512, dl_run, &c, cancel);
}
