/* direct.c - analytic lights on surfels: glTF falloff and spot cone, BVH shadow rays. */
#include "direct.h"

#include <math.h>

#include "bake_threads.h"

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

static void dl_run(void *vctx, uint32_t worker, uint64_t b, uint64_t e)
{
	(void)worker;
	dl_ctx *c = vctx;
	const kp_surfels *s = c->s;
	for (uint64_t i = b; i < e; i++) {
		double p[3], n[3], acc[3] = { 0, 0, 0 };
		for (int k = 0; k < 3; k++) {
			p[k] = s->pos[i * 3 + k];
			n[k] = s->normal[i * 3 + k];
		}
		for (uint32_t li = 0; li < c->scene->light_count; li++) {
			const kp_bake_light *l = &c->scene->lights[li];
			double to[3], dist;
			double arr = kp_light_arrival(l, p, to, &dist);
			double cosn = n[0] * to[0] + n[1] * to[1] + n[2] * to[2];
			if (!(arr > 0) || !(cosn > 0))
				continue;
			double o[3] = { p[0] + n[0] * c->offset, p[1] + n[1] * c->offset, p[2] + n[2] * c->offset };
			/* the segment ends just short of the light so a lamp's own glass need not be
			 * excluded by hand; distance re-measured from the offset origin */
			double tmax = INFINITY;
			if (isfinite(dist)) {
				double dd[3] = { l->position[0] - o[0], l->position[1] - o[1], l->position[2] - o[2] };
				tmax = sqrt(dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]) * (1 - 1e-4);
				double inv = 1.0 / (tmax / (1 - 1e-4));
				for (int k = 0; k < 3; k++)
					to[k] = dd[k] * inv;
			}
			if (kp_bvh_occluded(c->bvh, o, to, tmax))
				continue;
			for (int k = 0; k < 3; k++)
				acc[k] += arr * cosn * l->color[k];
		}
		for (int k = 0; k < 3; k++)
			c->out[i * 3 + k] = (float)acc[k];
	}
}

int kp_direct_light(const kp_bake_scene *scene, const kp_bvh *bvh, const kp_surfels *s,
	double offset, uint32_t threads, volatile sig_atomic_t *cancel, float *irradiance_out)
{
	dl_ctx c = { scene, bvh, s, offset, irradiance_out };
	return kp_parallel_for(threads, s->count, 512, dl_run, &c, cancel);
}
