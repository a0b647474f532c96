/* pathtracer.c - brute-force Monte Carlo path tracer on Embree 3 (see pathtracer.h). */
#include "pathtracer.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <embree3/rtcore.h>

#define PT_PI 3.14159265358979323846
#define PT_Y0 0.282095
#define PT_Y1 0.488603

/* Per-triangle data precomputed once: the front normal and the side rule. */
typedef struct pt_tri {
	double p0[3], e1[3], e2[3]; /* p0, p1 - p0, p2 - p0 in double: hit points from barycentrics */
	double nf[3];               /* unit normal of the front side */
	double light_pdf;           /* density (per m^2) of the emitter sampler at the triangle's
	                               points: P(triangle) / area; 0 = never sampled */
	int two_sided;
	int degenerate;
} pt_tri;

typedef struct pt_ctx {
	const kp_bake_scene *scene;
	const double *points;
	uint32_t point_count;
	pt_tri *tris;
	RTCScene rtc;
	uint32_t nz, nphi;        /* strata */
	uint32_t max_bounces, rr_start;
	uint32_t emit_count;      /* emitter sampling: triangles with power > 0, 0 = off */
	uint32_t *emit_tri;       /* [emit_count] triangle index */
	double *emit_cdf;         /* [emit_count] cumulative power, normalised to 1 at the end */
	uint64_t seed;
	float *sh_out, *std_error;
	float srgb[256];          /* sRGB byte -> linear */
	const kp_oracle_medium *medium; /* NULL: none (sigma_t 0 counts as none) */
	atomic_uint next;         /* next point to take */
} pt_ctx;

typedef struct pt_embree_err {
	char msg[512];
} pt_embree_err;

static void embree_error(void *user, enum RTCError code, const char *str)
{
	pt_embree_err *e = user;
	if (!e->msg[0])
		snprintf(e->msg, sizeof e->msg, "Embree error %d: %s", (int)code, str ? str : "");
}

/* splitmix64: tiny, good enough for Monte Carlo, and seedable per point. */
static uint64_t rng_next(uint64_t *s)
{
	uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
	return z ^ (z >> 31);
}
static double rng_unit(uint64_t *s) { return (double)(rng_next(s) >> 11) * (1.0 / 9007199254740992.0); }

static double srgb_to_linear(double c)
{
	return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

/* Bilinear, repeat-wrapped lookup of an sRGB-encoded image at glTF uv ((0,0) = top-left
 * texel corner), filtering the decoded linear values. */
static void tex_sample(const pt_ctx *c, const kf_image *img, double u, double v, double out[3])
{
	out[0] = out[1] = out[2] = 1.0;
	if (!img || !img->rgba || img->width == 0 || img->height == 0)
		return;
	int W = (int)img->width, H = (int)img->height;
	double x = u * W - 0.5, y = v * H - 0.5;
	if (!isfinite(x) || !isfinite(y))
		return;
	double fx = floor(x), fy = floor(y);
	double ax = x - fx, ay = y - fy;
	long x0 = (long)fmod(fx, W), y0 = (long)fmod(fy, H);
	if (x0 < 0) x0 += W;
	if (y0 < 0) y0 += H;
	long x1 = (x0 + 1) % W, y1 = (y0 + 1) % H;
	out[0] = out[1] = out[2] = 0.0;
	long xs[2] = {x0, x1}, ys[2] = {y0, y1};
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			double wgt = (i ? ax : 1 - ax) * (j ? ay : 1 - ay);
			const uint8_t *t = img->rgba + ((size_t)ys[j] * W + xs[i]) * 4;
			for (int k = 0; k < 3; k++)
				out[k] += wgt * c->srgb[t[k]];
		}
}

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* Ray from o along d (unit), tnear 0, tfar as given; fills rh. */
static void make_ray(struct RTCRayHit *rh, const double o[3], const double d[3], double tfar)
{
	memset(rh, 0, sizeof *rh);
	rh->ray.org_x = (float)o[0]; rh->ray.org_y = (float)o[1]; rh->ray.org_z = (float)o[2];
	rh->ray.dir_x = (float)d[0]; rh->ray.dir_y = (float)d[1]; rh->ray.dir_z = (float)d[2];
	rh->ray.tnear = 0.0f;
	rh->ray.tfar = (float)tfar;
	rh->ray.mask = 0xffffffffu;
	rh->ray.flags = 0;
	rh->hit.geomID = RTC_INVALID_GEOMETRY_ID;
	rh->hit.primID = RTC_INVALID_GEOMETRY_ID;
	rh->hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

static int occluded(const pt_ctx *c, const double o[3], const double d[3], double tfar)
{
	struct RTCRayHit rh;
	make_ray(&rh, o, d, tfar);
	struct RTCIntersectContext ictx;
	rtcInitIntersectContext(&ictx);
	rtcOccluded1(c->rtc, &ictx, &rh.ray);
	return rh.ray.tfar < 0.0f; /* Embree sets tfar = -inf on a hit */
}

/* ---- the medium ---- */

/* The part [*ta, *tb] of the ray o + t d, 0 <= t <= tmax, inside the medium's box; false when
 * it misses. */
static int medium_clip(const kp_oracle_medium *m, const double o[3], const double d[3], double tmax,
	double *ta, double *tb)
{
	double a = 0, b = tmax;
	for (int k = 0; k < 3; k++) {
		if (fabs(d[k]) < 1e-300) {
			if (o[k] < m->lo[k] || o[k] > m->hi[k])
				return 0;
			continue;
		}
		double t1 = (m->lo[k] - o[k]) / d[k], t2 = (m->hi[k] - o[k]) / d[k];
		if (t1 > t2) {
			double x = t1; t1 = t2; t2 = x;
		}
		a = fmax(a, t1);
		b = fmin(b, t2);
	}
	*ta = a;
	*tb = b;
	return a < b;
}

/* The density at o + t d (inside the box). */
static double medium_density(const kp_oracle_medium *m, const double o[3], const double d[3], double t)
{
	if (m->height <= 0)
		return m->sigma_t;
	return m->sigma_t * exp(-(o[1] + t * d[1] - m->y0) / m->height);
}

/* The integral of exp(-k s) over [0, len] (len finite, or infinite with k > 0). */
static double exp_integral(double k, double len)
{
	if (fabs(k) * (isfinite(len) ? len : 1) < 1e-12)
		return len;
	if (!isfinite(len))
		return 1 / k;
	return -expm1(-k * len) / k;
}

/* Optical depth of o + t d over 0 <= t <= tmax (tmax may be INFINITY). */
static double optical_depth(const pt_ctx *c, const double o[3], const double d[3], double tmax)
{
	const kp_oracle_medium *m = c->medium;
	double ta, tb;
	if (!m || !medium_clip(m, o, d, tmax, &ta, &tb))
		return 0;
	if (!isfinite(tb))
		return INFINITY; /* an unbounded box: only for a box the test made so */
	double base = medium_density(m, o, d, ta);
	if (m->height <= 0)
		return base * (tb - ta);
	return base * exp_integral(d[1] / m->height, tb - ta);
}

static double transmittance(const pt_ctx *c, const double o[3], const double d[3], double tmax)
{
	return c->medium ? exp(-optical_depth(c, o, d, tmax)) : 1;
}

/* A free flight from o along d before tmax: the distance of the collision for uniform u, or
 * INFINITY when the path crosses [0, tmax] without one (probability: the transmittance). */
static double free_flight(const pt_ctx *c, const double o[3], const double d[3], double tmax, double u)
{
	const kp_oracle_medium *m = c->medium;
	double ta, tb;
	if (!m || !medium_clip(m, o, d, tmax, &ta, &tb))
		return INFINITY;
	double tau = -log1p(-u); /* the optical depth it reaches */
	double base = medium_density(m, o, d, ta);
	if (!(base > 0))
		return INFINITY;
	double dt;
	if (m->height <= 0) {
		dt = tau / base;
	} else {
		double k = d[1] / m->height; /* the density goes as base exp(-k s) from ta */
		double q = k * tau / base;
		if (fabs(k) < 1e-12)
			dt = tau / base;
		else if (q >= 1)
			return INFINITY; /* upwards: the whole column's depth is below tau */
		else
			dt = -log1p(-q) / k;
	}
	double t = ta + dt;
	return t < tb ? t : INFINITY;
}

/* Irradiance (linear RGB, W/m^2 in kiln's units) at p with normal n from the analytic lights,
 * with shadows (and the medium's transmittance); n NULL: the light arriving at a point of the
 * medium, without a cosine. */
static void light_irradiance(const pt_ctx *c, const double p[3], const double n[3], double e[3])
{
	e[0] = e[1] = e[2] = 0;
	for (uint32_t i = 0; i < c->scene->light_count; i++) {
		const kp_bake_light *l = &c->scene->lights[i];
		double wi[3], dist = INFINITY, scale;
		if (l->type == KF_LIGHT_DIRECTIONAL) {
			double len = sqrt(dot3(l->direction, l->direction));
			if (!(len > 0))
				continue;
			for (int k = 0; k < 3; k++)
				wi[k] = -l->direction[k] / len;
			scale = l->intensity;
		} else {
			double v[3] = {l->position[0] - p[0], l->position[1] - p[1], l->position[2] - p[2]};
			double d2 = dot3(v, v);
			if (!(d2 > 0))
				continue;
			dist = sqrt(d2);
			for (int k = 0; k < 3; k++)
				wi[k] = v[k] / dist;
			scale = l->intensity / d2;
			if (l->range > 0) {
				double q = dist / l->range;
				double win = 1 - q * q * q * q;
				win = win < 0 ? 0 : win;
				scale *= win * win;
			}
			if (l->type == KF_LIGHT_SPOT) {
				double len = sqrt(dot3(l->direction, l->direction));
				double cd = len > 0 ? -dot3(l->direction, wi) / len : 1;
				double t = (cd - l->cos_outer) / fmax(1e-3, (double)l->cos_inner - l->cos_outer);
				t = t < 0 ? 0 : t > 1 ? 1 : t;
				scale *= t * t;
			}
		}
		double cosn = n ? dot3(n, wi) : 1;
		if (cosn <= 0 || scale <= 0)
			continue;
		double tfar = isfinite(dist) ? dist * (1 - 1e-6) - 1e-5 : INFINITY;
		if (tfar <= 0 || occluded(c, p, wi, tfar))
			continue;
		double tr = transmittance(c, p, wi, tfar);
		for (int k = 0; k < 3; k++)
			e[k] += l->color[k] * scale * cosn * tr;
	}
}

/* Orthonormal basis around unit n (Duff et al. 2017, branchless). */
static void basis(const double n[3], double t[3], double b[3])
{
	double s = n[2] >= 0 ? 1.0 : -1.0;
	double a = -1.0 / (s + n[2]);
	double bb = n[0] * n[1] * a;
	t[0] = 1 + s * n[0] * n[0] * a; t[1] = s * bb; t[2] = -s * n[0];
	b[0] = bb; b[1] = s + n[1] * n[1] * a; b[2] = -n[1];
}

/* Emitted radiance of triangle ti at barycentrics (bu, bv) (weights of p1, p2). */
static void emitted(const pt_ctx *c, uint32_t ti, double bu, double bv, double le[3])
{
	const kp_bake_tri *bt = &c->scene->tris[ti];
	const kp_bake_material *m = &c->scene->materials[bt->material];
	double bw = 1 - bu - bv, uv[2];
	for (int k = 0; k < 2; k++)
		uv[k] = bw * bt->uv[0][k] + bu * bt->uv[1][k] + bv * bt->uv[2][k];
	tex_sample(c, m->emissive_texture, uv[0], uv[1], le);
	for (int k = 0; k < 3; k++)
		le[k] *= m->emissive[k];
}

/* Solid-angle density, seen from a point at squared distance d2, of the emitter sampler
 * producing a point of triangle t whose normal makes |cos| = cosl with the direction. */
static double emitter_pdf(const pt_tri *t, double d2, double cosl)
{
	return t->light_pdf > 0 && cosl > 0 ? t->light_pdf * d2 / cosl : 0;
}

/* Power heuristic (beta = 2) weight of a strategy with density pa against one with pb. */
static double power_heuristic(double pa, double pb)
{
	double a2 = pa * pa, b2 = pb * pb;
	return a2 + b2 > 0 ? a2 / (a2 + b2) : 0;
}

/* Emitter next-event sample seen from x, from two uniform numbers u, r2 in [0, 1): u picks a
 * triangle by power and, rescaled within the triangle's share, is reused with r2 for a point
 * uniform on it by area (so a stratified (u, r2) stays stratified over the emitters' points).
 * Returns 1 with the radiance le emitted towards x, the unit direction wi from x to the point
 * and its solid-angle density pdf if the point is unoccluded and its side facing x emits; 0
 * otherwise (the sample then contributes nothing). */
static int sample_emitter(const pt_ctx *c, const double x[3], double u, double r2, double le[3], double wi[3],
	double *pdf)
{
	uint32_t lo = 0, hi = c->emit_count - 1; /* first index with cdf > u */
	while (lo < hi) {
		uint32_t mid = lo + (hi - lo) / 2;
		if (c->emit_cdf[mid] > u)
			hi = mid;
		else
			lo = mid + 1;
	}
	double c0 = lo ? c->emit_cdf[lo - 1] : 0, c1 = c->emit_cdf[lo];
	double r1 = c1 > c0 ? (u - c0) / (c1 - c0) : 0.5;
	r1 = r1 < 0 ? 0 : r1 > 1 ? 1 : r1;
	uint32_t ti = c->emit_tri[lo];
	const pt_tri *t = &c->tris[ti];
	double s = sqrt(r1), bu = s * (1 - r2), bv = s * r2; /* uniform on the triangle */
	double y[3], v[3];
	for (int k = 0; k < 3; k++) {
		y[k] = t->p0[k] + bu * t->e1[k] + bv * t->e2[k];
		v[k] = y[k] - x[k];
	}
	double d2 = dot3(v, v);
	if (!(d2 > 0))
		return 0;
	double dist = sqrt(d2);
	for (int k = 0; k < 3; k++)
		wi[k] = v[k] / dist;
	double cosl = -dot3(wi, t->nf); /* > 0: x is on the front side */
	if (cosl <= 0 && !t->two_sided)
		return 0;
	*pdf = emitter_pdf(t, d2, fabs(cosl));
	if (!(*pdf > 0) || !isfinite(*pdf))
		return 0;
	emitted(c, ti, bu, bv, le);
	if (!(le[0] > 0 || le[1] > 0 || le[2] > 0))
		return 0;
	double mag = fmax(fabs(y[0]), fmax(fabs(y[1]), fabs(y[2])));
	double tfar = dist * (1 - 1e-6) - (1e-5 + 4e-7 * mag);
	if (!(tfar > 0) || occluded(c, x, wi, tfar))
		return 0;
	double tr = transmittance(c, x, wi, dist);
	for (int k = 0; k < 3; k++)
		le[k] *= tr;
	return tr > 0;
}

/* After a scattering vertex of albedo alb (RGB) and lum (A): the throughput times them, then
 * Russian roulette from rr_start on. False when the path ends. */
static int carry_on(const pt_ctx *c, uint32_t bounce, const double alb[3], double lum, double thr[3],
	double *thr_a, uint64_t *rng)
{
	for (int k = 0; k < 3; k++)
		thr[k] *= alb[k];
	*thr_a *= lum;
	if (bounce + 1 >= c->rr_start) {
		double q = fmax(*thr_a, fmax(thr[0], fmax(thr[1], thr[2])));
		q = q > 0.95 ? 0.95 : q;
		if (q <= 0 || rng_unit(rng) >= q)
			return 0;
		for (int k = 0; k < 3; k++)
			thr[k] /= q;
		*thr_a /= q;
		return 1;
	}
	return *thr_a > 0 || thr[0] > 0 || thr[1] > 0 || thr[2] > 0;
}

/* One path from x along d, sampled with solid-angle density pdf0: adds the radiance arriving
 * at x from d to rgb[3] and a[0]. With emitter sampling on, emission reached by the path is
 * weighted against the emitter sampler's density (power heuristic) at every vertex, and at
 * every surface vertex an emitter sample adds its own weighted share; the caller adds the
 * probe's emitter sample. */
static void trace_path(const pt_ctx *c, const double x[3], const double d_in[3], double pdf0, uint64_t *rng,
	double rgb[3], double *a)
{
	double o[3] = {x[0], x[1], x[2]}, d[3] = {d_in[0], d_in[1], d_in[2]};
	double thr[3] = {1, 1, 1}, thr_a = 1;
	double pdf_dir = pdf0; /* solid-angle density of d at o */
	int after_medium = 0;  /* the last vertex was a medium collision (no emitter sample there) */
	rgb[0] = rgb[1] = rgb[2] = 0;
	*a = 0;
	for (uint32_t bounce = 0;; bounce++) {
		struct RTCRayHit rh;
		make_ray(&rh, o, d, INFINITY);
		struct RTCIntersectContext ictx;
		rtcInitIntersectContext(&ictx);
		rtcIntersect1(c->rtc, &ictx, &rh);
		int missed = rh.hit.geomID == RTC_INVALID_GEOMETRY_ID;
		if (c->medium) {
			double tf = free_flight(c, o, d, missed ? INFINITY : (double)rh.ray.tfar, rng_unit(rng));
			if (tf < INFINITY) {
				/* a collision in the medium: in-scattered light of the analytic lights, then
				 * on in a uniform direction */
				if (bounce + 1 > c->max_bounces)
					return;
				const double *sa = c->medium->albedo;
				double lum = 0.2126 * sa[0] + 0.7152 * sa[1] + 0.0722 * sa[2];
				for (int k = 0; k < 3; k++)
					o[k] += tf * d[k];
				if (c->scene->light_count && (thr[0] > 0 || thr[1] > 0 || thr[2] > 0)) {
					double e[3];
					light_irradiance(c, o, NULL, e);
					for (int k = 0; k < 3; k++)
						rgb[k] += thr[k] * sa[k] * e[k] / (4 * PT_PI);
				}
				if (!carry_on(c, bounce, sa, lum, thr, &thr_a, rng))
					return;
				double z = 1 - 2 * rng_unit(rng), phi = 2 * PT_PI * rng_unit(rng);
				double r = sqrt(fmax(0, 1 - z * z));
				d[0] = r * cos(phi);
				d[1] = r * sin(phi);
				d[2] = z;
				pdf_dir = 1 / (4 * PT_PI);
				after_medium = 1;
				continue;
			}
		}
		if (missed) {
			*a += thr_a; /* the sky: black for RGB, 1 for A */
			return;
		}
		const pt_tri *t = &c->tris[rh.hit.primID];
		const kp_bake_tri *bt = &c->scene->tris[rh.hit.primID];
		if (t->degenerate)
			return;
		double cosd = dot3(d, t->nf);
		int front = cosd < 0;
		if (!front && !t->two_sided)
			return; /* back of a one-sided surface: black */
		double n[3] = {front ? t->nf[0] : -t->nf[0], front ? t->nf[1] : -t->nf[1], front ? t->nf[2] : -t->nf[2]};
		double bu = rh.hit.u, bv = rh.hit.v, bw = 1 - bu - bv;
		double p[3];
		for (int k = 0; k < 3; k++)
			p[k] = t->p0[k] + bu * t->e1[k] + bv * t->e2[k];
		double uv[2], col[3];
		for (int k = 0; k < 2; k++)
			uv[k] = bw * bt->uv[0][k] + bu * bt->uv[1][k] + bv * bt->uv[2][k];
		for (int k = 0; k < 3; k++)
			col[k] = bw * bt->color[0][k] + bu * bt->color[1][k] + bv * bt->color[2][k];
		const kp_bake_material *m = &c->scene->materials[bt->material];

		if (m->emissive[0] > 0 || m->emissive[1] > 0 || m->emissive[2] > 0) {
			double le[3], wgt = 1;
			tex_sample(c, m->emissive_texture, uv[0], uv[1], le);
			if (c->emit_count && t->light_pdf > 0 && !after_medium) {
				/* the emitter sampler could have produced this point from o too */
				double v[3] = {p[0] - o[0], p[1] - o[1], p[2] - o[2]};
				wgt = power_heuristic(pdf_dir, emitter_pdf(t, dot3(v, v), fabs(cosd)));
			}
			for (int k = 0; k < 3; k++)
				rgb[k] += thr[k] * m->emissive[k] * le[k] * wgt;
		}
		if (bounce + 1 > c->max_bounces)
			return;

		double alb[3];
		tex_sample(c, m->base_texture, uv[0], uv[1], alb);
		for (int k = 0; k < 3; k++)
			alb[k] *= m->base_color[k] * col[k];
		double lum = 0.2126 * alb[0] + 0.7152 * alb[1] + 0.0722 * alb[2];

		/* Offset along the hit side's normal: the double-precision hit point lies on the
		 * plane, Embree's float test needs a margin above its rounding. */
		double mag = fmax(fabs(p[0]), fmax(fabs(p[1]), fabs(p[2])));
		double eps = 1e-5 + 4e-7 * mag;
		for (int k = 0; k < 3; k++)
			o[k] = p[k] + n[k] * eps;

		if (c->scene->light_count && (thr[0] > 0 || thr[1] > 0 || thr[2] > 0)) {
			double e[3];
			light_irradiance(c, o, n, e);
			for (int k = 0; k < 3; k++)
				rgb[k] += thr[k] * alb[k] / PT_PI * e[k];
		}
		if (c->emit_count && (thr[0] > 0 || thr[1] > 0 || thr[2] > 0)) {
			/* emitter next-event estimation, MIS against the cosine continuation below */
			double le[3], wi[3], pl;
			double u1 = rng_unit(rng), u2 = rng_unit(rng);
			if (sample_emitter(c, o, u1, u2, le, wi, &pl)) {
				double cx = dot3(n, wi);
				if (cx > 0) {
					double f = cx / pl * power_heuristic(pl, cx / PT_PI) / PT_PI;
					for (int k = 0; k < 3; k++)
						rgb[k] += thr[k] * alb[k] * le[k] * f;
				}
			}
		}

		if (!carry_on(c, bounce, alb, lum, thr, &thr_a, rng))
			return;
		/* cosine-weighted continuation: pdf cos/pi cancels the BRDF's albedo/pi * cos */
		double tt[3], bb[3];
		basis(n, tt, bb);
		double r1 = rng_unit(rng), r2 = rng_unit(rng);
		double rr = sqrt(r1), phi = 2 * PT_PI * r2;
		double lx = rr * cos(phi), ly = rr * sin(phi), lz = sqrt(fmax(0, 1 - r1));
		for (int k = 0; k < 3; k++)
			d[k] = lx * tt[k] + ly * bb[k] + lz * n[k];
		double dl = sqrt(dot3(d, d));
		for (int k = 0; k < 3; k++)
			d[k] /= dl;
		pdf_dir = fmax(0, dot3(d, n)) / PT_PI;
		after_medium = 0;
	}
}

/* The emitter sampler: every non-degenerate triangle with emission, chosen with probability
 * proportional to its area x the max channel of its mean emitted radiance (the emissive
 * texture averaged over the centroids of an 8 x 8 subdivision), a point on it uniform by area.
 * Any positive weights keep the estimate unbiased (the MIS weights use the true densities);
 * these only make it efficient. Returns -1 when out of memory. */
static int build_emitters(pt_ctx *c)
{
	const kp_bake_scene *s = c->scene;
	uint32_t n = 0;
	for (uint32_t i = 0; i < s->tri_count; i++) {
		const float *e = s->materials[s->tris[i].material].emissive;
		n += !c->tris[i].degenerate && (e[0] > 0 || e[1] > 0 || e[2] > 0);
	}
	if (n == 0)
		return 0;
	c->emit_tri = malloc(sizeof *c->emit_tri * n);
	c->emit_cdf = malloc(sizeof *c->emit_cdf * n);
	double *area = malloc(sizeof *area * n);
	if (!c->emit_tri || !c->emit_cdf || !area) {
		free(area);
		return -1;
	}
	double total = 0;
	uint32_t k = 0;
	for (uint32_t i = 0; i < s->tri_count; i++) {
		pt_tri *t = &c->tris[i];
		const kp_bake_material *m = &s->materials[s->tris[i].material];
		double emax = fmax(m->emissive[0], fmax(m->emissive[1], m->emissive[2]));
		if (t->degenerate || !(emax > 0))
			continue;
		double mean = emax;
		if (m->emissive_texture) {
			enum { G = 8 };
			double sum[3] = {0, 0, 0};
			for (int a = 0; a < G; a++)
				for (int b = 0; a + b < G; b++)
					for (int down = 0; down < 2 && a + b + down < G; down++) {
						double le[3], o3 = down ? 2.0 / 3 : 1.0 / 3;
						emitted(c, i, (a + o3) / G, (b + o3) / G, le);
						for (int q = 0; q < 3; q++)
							sum[q] += le[q] / (G * G);
					}
			/* a floor, so emission between the probed points is still sampled */
			mean = fmax(fmax(sum[0], fmax(sum[1], sum[2])), 1e-3 * emax);
		}
		double ng[3] = {t->e1[1] * t->e2[2] - t->e1[2] * t->e2[1], t->e1[2] * t->e2[0] - t->e1[0] * t->e2[2],
			t->e1[0] * t->e2[1] - t->e1[1] * t->e2[0]};
		area[k] = 0.5 * sqrt(dot3(ng, ng));
		total += area[k] * mean;
		c->emit_tri[k] = i;
		c->emit_cdf[k] = total;
		k++;
	}
	if (!(total > 0) || !isfinite(total)) {
		free(area);
		return 0; /* emit_count stays 0: no emitter sampling */
	}
	for (uint32_t j = 0; j < k; j++) {
		double prev = j ? c->emit_cdf[j - 1] : 0;
		c->tris[c->emit_tri[j]].light_pdf = (c->emit_cdf[j] - prev) / total / area[j];
	}
	for (uint32_t j = 0; j < k; j++)
		c->emit_cdf[j] /= total;
	c->emit_cdf[k - 1] = 1.0;
	c->emit_count = k;
	free(area);
	return 0;
}

static void oracle_point(const pt_ctx *c, uint32_t pi)
{
	const double *x = c->points + (size_t)pi * 3;
	uint64_t rng = c->seed ^ (0xd1b54a32d192ed03ull * (pi + 1));
	rng_next(&rng);
	double sum[16] = {0}, pair2[16] = {0}, prev[16] = {0};
	uint32_t total = c->nz * c->nphi;
	for (uint32_t iz = 0; iz < c->nz; iz++)
		for (uint32_t ip = 0; ip < c->nphi; ip++) {
			double z = 1 - 2 * (iz + rng_unit(&rng)) / c->nz;
			double phi = 2 * PT_PI * (ip + rng_unit(&rng)) / c->nphi;
			double r = sqrt(fmax(0, 1 - z * z));
			double w[3] = {r * cos(phi), r * sin(phi), z};
			double rgb[3], a;
			trace_path(c, x, w, 1 / (4 * PT_PI), &rng, rgb, &a);
			double y[4] = {PT_Y0, PT_Y1 * w[1], PT_Y1 * w[2], PT_Y1 * w[0]};
			double l[4] = {rgb[0], rgb[1], rgb[2], a};
			/* the probe's emitter sample (its weight against the uniform directions), its
			 * two numbers stratified on the same grid */
			double le[3] = {0, 0, 0}, wi[3] = {0, 0, 1}, pl = 1;
			double u1 = 0, u2 = 0;
			if (c->emit_count) { /* no draws without emitters: the stream stays as it was */
				u1 = (iz + rng_unit(&rng)) / c->nz;
				u2 = (ip + rng_unit(&rng)) / c->nphi;
			}
			if (c->emit_count && sample_emitter(c, x, u1, u2, le, wi, &pl)) {
				double f = power_heuristic(pl, 1 / (4 * PT_PI)) / pl;
				for (int k = 0; k < 3; k++)
					le[k] *= f;
			} else {
				le[0] = le[1] = le[2] = 0;
			}
			double yl[4] = {PT_Y0, PT_Y1 * wi[1], PT_Y1 * wi[2], PT_Y1 * wi[0]};
			for (int cc = 0; cc < 4; cc++)
				for (int ch = 0; ch < 4; ch++) {
					double v = l[ch] * y[cc] * 4 * PT_PI + (ch < 3 ? le[ch] * yl[cc] : 0);
					sum[cc * 4 + ch] += v;
					/* collapsed strata: neighbours along phi form pairs */
					if (ip & 1)
						pair2[cc * 4 + ch] += (v - prev[cc * 4 + ch]) * (v - prev[cc * 4 + ch]);
					else
						prev[cc * 4 + ch] = v;
				}
		}
	for (int i = 0; i < 16; i++) {
		double mean = sum[i] / total;
		c->sh_out[(size_t)pi * 16 + i] = (float)mean;
		/* Variance of a stratified mean with one sample per stratum, each stratum's variance
		 * estimated from its pair: sum over pairs (a - b)^2 / N^2 ("collapsed strata"; a
		 * little conservative, as neighbours differ by the integrand's slope too). */
		if (c->std_error)
			c->std_error[(size_t)pi * 16 + i] = (float)(sqrt(pair2[i]) / total);
	}
}

static void *worker(void *arg)
{
	pt_ctx *c = arg;
	for (;;) {
		uint32_t i = atomic_fetch_add(&c->next, 1u);
		if (i >= c->point_count)
			break;
		oracle_point(c, i);
	}
	return NULL;
}

int kp_oracle_sh(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_oracle_options *opt_in, float *sh_out, kf_error *err)
{
	kp_oracle_options opt = {0};
	if (opt_in)
		opt = *opt_in;
	uint32_t samples = opt.samples ? opt.samples : 4096;
	pt_ctx c;
	memset(&c, 0, sizeof c);
	c.scene = scene;
	c.points = points;
	c.point_count = point_count;
	c.max_bounces = opt.max_bounces ? opt.max_bounces : 64;
	c.rr_start = opt.rr_start ? opt.rr_start : 3;
	c.seed = opt.seed ? opt.seed : 1;
	c.sh_out = sh_out;
	c.std_error = opt.std_error;
	c.medium = opt.medium && opt.medium->sigma_t > 0 ? opt.medium : NULL;
	c.nz = (uint32_t)floor(sqrt((double)samples));
	if (c.nz < 1)
		c.nz = 1;
	c.nphi = samples / c.nz;
	if (c.nphi > 1)
		c.nphi &= ~1u; /* even, so the strata pair up for the error estimate */
	for (int i = 0; i < 256; i++)
		c.srgb[i] = (float)srgb_to_linear(i / 255.0);
	atomic_init(&c.next, 0u);

	for (uint32_t i = 0; i < point_count; i++)
		for (int k = 0; k < 3; k++)
			if (!isfinite(points[i * 3 + k]))
				return kf_fail(err, KF_ERR_SCHEMA, "oracle: point %u is not finite", i);
	c.tris = calloc(scene->tri_count ? scene->tri_count : 1, sizeof *c.tris);
	if (!c.tris)
		return kf_fail(err, KF_ERR_LIMIT, "oracle: out of memory for %u triangles", scene->tri_count);
	for (uint32_t i = 0; i < scene->tri_count; i++) {
		const kp_bake_tri *bt = &scene->tris[i];
		pt_tri *t = &c.tris[i];
		if (bt->material >= scene->material_count) {
			free(c.tris);
			return kf_fail(err, KF_ERR_SCHEMA, "oracle: triangle %u uses material %u of %u", i,
				bt->material, scene->material_count);
		}
		double nsum[3] = {0};
		for (int k = 0; k < 3; k++) {
			if (!isfinite(bt->p[0][k]) || !isfinite(bt->p[1][k]) || !isfinite(bt->p[2][k])) {
				free(c.tris);
				return kf_fail(err, KF_ERR_SCHEMA, "oracle: triangle %u has a non-finite vertex", i);
			}
			t->p0[k] = bt->p[0][k];
			t->e1[k] = (double)bt->p[1][k] - bt->p[0][k];
			t->e2[k] = (double)bt->p[2][k] - bt->p[0][k];
			nsum[k] = (double)bt->n[0][k] + bt->n[1][k] + bt->n[2][k];
		}
		double ng[3] = {t->e1[1] * t->e2[2] - t->e1[2] * t->e2[1], t->e1[2] * t->e2[0] - t->e1[0] * t->e2[2],
			t->e1[0] * t->e2[1] - t->e1[1] * t->e2[0]};
		double len = sqrt(dot3(ng, ng));
		t->degenerate = !(len > 0);
		double s = dot3(ng, nsum) < 0 ? -1.0 : 1.0; /* the side the vertex normals point to */
		for (int k = 0; k < 3; k++)
			t->nf[k] = t->degenerate ? 0 : s * ng[k] / len;
		t->two_sided = (bt->flags & KP_TRI_TWO_SIDED) || scene->materials[bt->material].double_sided;
	}
	if (!opt.no_emitter_sampling && build_emitters(&c) != 0) {
		free(c.tris);
		return kf_fail(err, KF_ERR_LIMIT, "oracle: out of memory for the emitter sampler");
	}

	pt_embree_err eerr = {{0}};
	RTCDevice dev = rtcNewDevice("verbose=0");
	if (!dev) {
		free(c.tris);
		free(c.emit_tri);
		free(c.emit_cdf);
		return kf_fail(err, KF_ERR_DEVICE, "oracle: cannot create an Embree device (error %d)",
			(int)rtcGetDeviceError(NULL));
	}
	rtcSetDeviceErrorFunction(dev, embree_error, &eerr);
	c.rtc = rtcNewScene(dev);
	rtcSetSceneFlags(c.rtc, RTC_SCENE_FLAG_ROBUST);
	rtcSetSceneBuildQuality(c.rtc, RTC_BUILD_QUALITY_HIGH);
	if (scene->tri_count) {
		RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
		float *vb = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
			3 * sizeof(float), (size_t)scene->tri_count * 3);
		unsigned *ib = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
			3 * sizeof(unsigned), scene->tri_count);
		if (vb && ib) {
			for (uint32_t i = 0; i < scene->tri_count; i++)
				for (int v = 0; v < 3; v++) {
					for (int k = 0; k < 3; k++)
						vb[((size_t)i * 3 + v) * 3 + k] = scene->tris[i].p[v][k];
					ib[(size_t)i * 3 + v] = i * 3 + (unsigned)v;
				}
			rtcCommitGeometry(g);
			rtcAttachGeometry(c.rtc, g);
		}
		rtcReleaseGeometry(g);
	}
	rtcCommitScene(c.rtc);
	int ret = 0;
	if (rtcGetDeviceError(dev) != RTC_ERROR_NONE || eerr.msg[0]) {
		ret = kf_fail(err, KF_ERR_DEVICE, "oracle: building the Embree scene of %u triangles: %s",
			scene->tri_count, eerr.msg[0] ? eerr.msg : "unknown error");
	} else {
		long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
		uint32_t nt = opt.threads ? opt.threads : (uint32_t)(ncpu > 0 ? ncpu : 1);
		if (nt > point_count)
			nt = point_count ? point_count : 1;
		if (nt > 256)
			nt = 256;
		pthread_t th[256];
		uint32_t started = 0;
		for (uint32_t i = 1; i < nt; i++) {
			if (pthread_create(&th[started], NULL, worker, &c) != 0)
				break;
			started++;
		}
		worker(&c); /* the calling thread works too; fewer threads started is still correct */
		for (uint32_t i = 0; i < started; i++)
			pthread_join(th[i], NULL);
		if (eerr.msg[0])
			ret = kf_fail(err, KF_ERR_DEVICE, "oracle: tracing: %s", eerr.msg);
	}
	rtcReleaseScene(c.rtc);
	rtcReleaseDevice(dev);
	free(c.tris);
	free(c.emit_tri);
	free(c.emit_cdf);
	return ret;
}
