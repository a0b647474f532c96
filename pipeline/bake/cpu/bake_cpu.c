/* bake_cpu.c - the CPU reference baker: surfels -> direct light -> per-direction lists ->
 * Jacobi bounce passes over surfels -> final gather at the points into L1 SH.
 *
 * Determinism (bake.h) by construction: every parallel item owns its outputs; a surfel's or
 * a point's sum over directions is taken in direction order by the one thread that owns it;
 * the lists are sorted by a total order. So the bytes do not depend on the thread count.
 *
 * Bounces (docs/design.md, "Bake"): instead of feeding each direction the running
 * average of what was gathered so far (biased while the average is young), pass k gathers
 * every surfel's irradiance over all directions from the outgoing radiance of pass k - 1, and
 * the points gather the last pass. After B passes a point sees light that bounced up to B
 * times: in the furnace (albedo a, emission Le) L = Le (1 - a^(B+1)) / (1 - a). */
#include "pipeline/bake/cpu/bake_cpu.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/shmath.h"
#include "formats/manifest.h"
#include "pipeline/bake/bake_threads.h"
#include "pipeline/bake/bvh.h"
#include "pipeline/bake/direct.h"
#include "pipeline/bake/fog.h"
#include "pipeline/bake/lists.h"
#include "pipeline/bake/surfel.h"

/* the defaults of an unset option are the manifest's (kf_bake_settings_defaults): one source */
enum { CACHED_BATCH = 32 };
static const uint64_t DEFAULT_LINK_BUDGET = 512ull << 20;

typedef struct bake {
	const kp_bake_scene *scene;
	const kp_bake_options *opt;
	uint32_t threads;
	volatile sig_atomic_t *cancel;
	kp_surfels s;
	float *edirect;        /* 3 per surfel: irradiance from the analytic lights */
	float *lout;           /* 4 per surfel: outgoing RGB radiance, outgoing sky radiance (A) */
	float *lprev[2];       /* lout after the previous two passes (the bounce tail's ratio) */
	double *egather;       /* 4 per surfel: sum over directions of L cos (times weight later) */
	uint32_t n;            /* directions */
	double *dirs;
	double weight;         /* 4 pi / (2 n): each direction and its opposite */
	kf_aabb bounds;        /* region and points: what the list grids cover */
	double texel, near_eps, plane_eps;
	uint64_t max_texels;
	const double *points;
	uint32_t point_count;
	double *shacc;         /* 16 per point */
	/* links of directions [base, base + span): slinks[(d - base) * S + i],
	 * plinks[(d - base) * 2P + 2p + side] */
	int32_t *slinks, *plinks;
	uint32_t base, span, slot_base; /* building directions [base, base + span) into slots
	                                  slot_base.. of the link arrays */
	int want_s, want_p, want_f;
	/* fog (scene->fog_count, fog.h): the grid its S lives on, its nodes (positions, back counts,
	 * which a tap reads, the lights' S), the S the walks read (fsrc) and the next (fnext), the nodes' gather and
	 * links (flinks as plinks) */
	int fog;
	kp_fog_grid fgrid;
	kp_fog_nodes fnod;
	float *fsrc, *fnext;
	double *fgather;
	int32_t *flinks;
	kp_lists *lists;       /* one per worker during a build */
	uint8_t *list_failed;  /* one per worker: a direction's list entries did not fit */
} bake;

static void progress(const bake *b, const char *stage, uint64_t done, uint64_t total)
{
	if (b->opt->progress)
		b->opt->progress(b->opt->progress_user, stage, done, total);
}

/* ---- link building: one item per direction ---- */

static void build_run(void *vctx, uint32_t worker, uint64_t first, uint64_t end)
{
	bake *b = vctx;
	kp_lists *l = &b->lists[worker];
	for (uint64_t k = first; k < end; k++) {
		uint32_t d = b->base + (uint32_t)k;
		uint64_t slot = b->slot_base + k;
		kp_list_grid g;
		kp_list_grid_init(&g, b->dirs + (size_t)d * 3, &b->bounds, b->texel, b->opt->seed, d);
		int rc = b->list_failed[worker] ? -1 : b->want_s ? kp_lists_build(l, &g, &b->s)
			: kp_lists_build_for_points(l, &g, &b->s, b->points, b->point_count);
		if (rc) {
			b->list_failed[worker] = 1;
			continue;
		}
		if (b->want_s)
			kp_lists_link_surfels(l, &g, &b->s, b->near_eps, b->plane_eps, b->slinks + slot * b->s.count);
		if (b->want_p)
			kp_lists_link_points(l, &g, &b->s, b->points, b->point_count, b->near_eps,
				b->plinks + slot * 2 * (uint64_t)b->point_count);
		if (b->want_f)
			kp_lists_link_points(l, &g, &b->s, b->fnod.pos, b->fnod.count, b->near_eps,
				b->flinks + slot * 2 * (uint64_t)b->fnod.count);
	}
}

/* Builds links for directions [base, base + span) into slots slot_base.. of the link
 * arrays. Returns 0, 1 cancelled, -1 error. */
static int build_links(bake *b, uint32_t base, uint32_t span, uint32_t slot_base, kf_error *err)
{
	uint32_t workers = b->threads < span ? b->threads : span;
	b->lists = kf_calloc(workers, sizeof *b->lists);
	b->list_failed = kf_calloc(workers, 1);
	if (!b->lists || !b->list_failed) {
		free(b->lists);
		free(b->list_failed);
		b->lists = NULL;
		b->list_failed = NULL;
		return kf_nomem(err, "list workers");
	}
	for (uint32_t w = 0; w < workers; w++)
		if (kp_lists_alloc(&b->lists[w], b->max_texels, b->s.count, err)) {
			for (uint32_t v = 0; v < w; v++)
				kp_lists_free(&b->lists[v]);
			free(b->lists);
			free(b->list_failed);
			b->lists = NULL;
			b->list_failed = NULL;
			return -1;
		}
	b->base = base;
	b->span = span;
	b->slot_base = slot_base;
	int rc = kp_parallel_for(workers, span, 1, build_run, b, b->cancel);
	int failed = 0;
	for (uint32_t w = 0; w < workers; w++) {
		failed |= b->list_failed[w];
		kp_lists_free(&b->lists[w]);
	}
	free(b->lists);
	free(b->list_failed);
	b->lists = NULL;
	b->list_failed = NULL;
	if (failed && rc == 0)
		return kf_nomem(err, "the surfel lists of %u surfels", b->s.count);
	return rc;
}

/* ---- gathers: one item per block of surfels or points, directions in order inside ---- */

typedef struct gather_ctx {
	bake *b;
	uint32_t d0, d1;  /* directions to gather */
	uint32_t slot0;   /* link slot of d0 */
} gather_ctx;

/* What link v (a surfel, the sky) brings to a receiver at o looking along w through the fog
 * (fog.h): its end's radiance attenuated plus the in-scatter on the way. A back (BLACK) brings
 * nothing: where it lies is not kept. */
static void fog_link(const bake *b, int32_t v, const double o[3], const double w[3], double u,
	float out[4])
{
	static const float sky[4] = { 0, 0, 0, 1 };
	double len = INFINITY;
	const float *end = sky;
	if (v >= 0) {
		const float *c = b->s.cell + (size_t)v * 3, *n = b->s.normal + (size_t)v * 3;
		double dc[3] = { c[0] - o[0], c[1] - o[1], c[2] - o[2] };
		double dn = n[0] * w[0] + n[1] * w[1] + n[2] * w[2];
		double along = dc[0] * w[0] + dc[1] * w[1] + dc[2] * w[2];
		/* the crossing of the hit's plane; grazing, its centre's depth */
		len = fabs(dn) > 1e-3 ? (dc[0] * n[0] + dc[1] * n[1] + dc[2] * n[2]) / dn : along;
		if (!(len > 0))
			len = 0;
		end = b->lout + (size_t)v * 4;
	}
	kp_fog_segment(b->scene->fogs, b->scene->fog_count, &b->fgrid, b->fsrc, b->fnod.backs, o, w, len,
		u, end, out);
}

/* receivers' jitter streams: surfels, points and fog nodes apart */
enum { JIT_SURFEL = 0, JIT_POINT = 1, JIT_NODE = 2 };

static uint64_t jit_index(uint64_t i, int kind)
{
	return i * 3 + (uint64_t)kind;
}

static void gather_surfels_fog(const gather_ctx *c, uint64_t first, uint64_t end);

static void gather_surfels_run(void *vctx, uint32_t worker, uint64_t first, uint64_t end)
{
	(void)worker;
	gather_ctx *c = vctx;
	bake *b = c->b;
	uint32_t S = b->s.count;
	if (b->fog) {
		gather_surfels_fog(c, first, end);
		return;
	}
	for (uint32_t d = c->d0; d < c->d1; d++) {
		const double *dir = b->dirs + (size_t)d * 3;
		const int32_t *links = b->slinks + (size_t)(c->slot0 + d - c->d0) * S;
		for (uint64_t i = first; i < end; i++) {
			int32_t v = links[i];
			if (v == KP_LINK_BLACK)
				continue;
			const float *n = b->s.normal + i * 3;
			double cw = fabs(n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2]);
			double *acc = b->egather + i * 4;
			if (v == KP_LINK_SKY) {
				acc[3] += cw; /* unit white sky, A only: RGB bakes with the sky black */
			} else {
				const float *lo = b->lout + (size_t)v * 4;
				acc[0] += cw * lo[0];
				acc[1] += cw * lo[1];
				acc[2] += cw * lo[2];
				acc[3] += cw * lo[3];
			}
		}
	}
}

static void gather_surfels_fog(const gather_ctx *c, uint64_t first, uint64_t end)
{
	bake *b = c->b;
	uint32_t S = b->s.count;
	for (uint32_t d = c->d0; d < c->d1; d++) {
		const double *dir = b->dirs + (size_t)d * 3;
		const int32_t *links = b->slinks + (size_t)(c->slot0 + d - c->d0) * S;
		for (uint64_t i = first; i < end; i++) {
			int32_t v = links[i];
			if (v == KP_LINK_BLACK)
				continue;
			const float *n = b->s.normal + i * 3, *pf = b->s.pos + i * 3;
			double dn = n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2], cw = fabs(dn);
			double o[3] = { pf[0], pf[1], pf[2] }, sgn = dn > 0 ? 1 : -1;
			double w[3] = { sgn * dir[0], sgn * dir[1], sgn * dir[2] };
			float lo[4];
			fog_link(b, v, o, w, kp_fog_jitter(b->opt->seed, jit_index(i, JIT_SURFEL), d), lo);
			double *acc = b->egather + i * 4;
			for (int ch = 0; ch < 4; ch++)
				acc[ch] += cw * lo[ch];
		}
	}
}

/* The light arriving at point p (of pts) from +d (lp) and from -d (lm): a link's end, or
 * through the fog. */
static void point_pair(const bake *b, const double *pts, uint64_t p, int kind, uint32_t d,
	const double dir[3], int32_t vp, int32_t vm, float lp[4], float lm[4])
{
	static const float sky[4] = { 0, 0, 0, 1 }, black[4] = { 0, 0, 0, 0 };
	if (!b->fog) {
		memcpy(lp, vp >= 0 ? b->lout + (size_t)vp * 4 : vp == KP_LINK_SKY ? sky : black, 4 * sizeof *lp);
		memcpy(lm, vm >= 0 ? b->lout + (size_t)vm * 4 : vm == KP_LINK_SKY ? sky : black, 4 * sizeof *lm);
		return;
	}
	const double *o = pts + p * 3;
	double u = kp_fog_jitter(b->opt->seed, jit_index(p, kind), d);
	double mdir[3] = { -dir[0], -dir[1], -dir[2] };
	if (vp == KP_LINK_BLACK)
		memcpy(lp, black, sizeof black);
	else
		fog_link(b, vp, o, dir, u, lp);
	if (vm == KP_LINK_BLACK)
		memcpy(lm, black, sizeof black);
	else
		fog_link(b, vm, o, mdir, u, lm);
}

/* the fog nodes' gather: band 0 alone (their fluence), both sides of every direction */
static void gather_nodes_run(void *vctx, uint32_t worker, uint64_t first, uint64_t end)
{
	(void)worker;
	gather_ctx *c = vctx;
	bake *b = c->b;
	uint64_t F = b->fnod.count;
	for (uint32_t d = c->d0; d < c->d1; d++) {
		const double *dir = b->dirs + (size_t)d * 3;
		const int32_t *links = b->flinks + (size_t)(c->slot0 + d - c->d0) * 2 * F;
		for (uint64_t p = first; p < end; p++) {
			if (!b->fnod.read[p])
				continue; /* no tap reads it (fog.h) */
			float lp[4], lm[4];
			point_pair(b, b->fnod.pos, p, JIT_NODE, d, dir, links[2 * p], links[2 * p + 1], lp, lm);
			double *acc = b->fgather + p * 4;
			for (int ch = 0; ch < 4; ch++)
				acc[ch] += (double)lp[ch] + lm[ch];
		}
	}
}

static void gather_points_run(void *vctx, uint32_t worker, uint64_t first, uint64_t end)
{
	(void)worker;
	gather_ctx *c = vctx;
	bake *b = c->b;
	uint64_t P = b->point_count;
	for (uint32_t d = c->d0; d < c->d1; d++) {
		const double *dir = b->dirs + (size_t)d * 3;
		double y[4];
		kf_sh_basis(dir[0], dir[1], dir[2], y); /* Y(-d) = (Y0, -Y1, -Y2, -Y3) */
		const int32_t *links = b->plinks + (size_t)(c->slot0 + d - c->d0) * 2 * P;
		for (uint64_t p = first; p < end; p++) {
			float lp[4], lm[4];
			point_pair(b, b->points, p, JIT_POINT, d, dir, links[2 * p], links[2 * p + 1], lp, lm);
			double *acc = b->shacc + p * 16;
			for (int ch = 0; ch < 4; ch++) {
				double sum = (double)lp[ch] + lm[ch], dif = (double)lp[ch] - lm[ch];
				acc[ch] += y[0] * sum;
				acc[4 + ch] += y[1] * dif;
				acc[8 + ch] += y[2] * dif;
				acc[12 + ch] += y[3] * dif;
			}
		}
	}
}

/* ---- per-surfel outgoing radiance ---- */

typedef struct outgoing_ctx {
	bake *b;
	int gathered; /* 0: direct light only (before the first pass) */
} outgoing_ctx;

static void outgoing_run(void *vctx, uint32_t worker, uint64_t first, uint64_t end)
{
	(void)worker;
	outgoing_ctx *c = vctx;
	bake *b = c->b;
	const double inv_pi = 1.0 / KF_PI;
	for (uint64_t i = first; i < end; i++) {
		const float *al = b->s.albedo + i * 3, *em = b->s.emission + i * 3;
		const float *ed = b->edirect + i * 3;
		const double *g = b->egather + i * 4;
		float *lo = b->lout + i * 4;
		for (int ch = 0; ch < 3; ch++) {
			double e = ed[ch] + (c->gathered ? b->weight * g[ch] : 0.0);
			lo[ch] = (float)(em[ch] + al[ch] * inv_pi * e);
		}
		lo[3] = c->gathered ? (float)(kp_luminance(al) * inv_pi * b->weight * g[3]) : 0.0f;
	}
}

static int run_outgoing(bake *b, int gathered)
{
	outgoing_ctx c = { b, gathered };
	return kp_parallel_for(b->threads, b->s.count, 4096, outgoing_run, &c, b->cancel);
}

/* ---- the passes ---- */

/* Gathers every direction into egather (surfels) or shacc (points), building links per batch
 * unless they are cached. Returns 0, 1 cancelled, -1 error. */
static int pass(bake *b, int points, int cached, int *built, uint32_t batch, const char *stage,
	uint32_t d_begin, uint32_t d_end, kf_error *err)
{
	uint32_t S = b->s.count;
	for (uint32_t d0 = d_begin; d0 < d_end; d0 += batch) {
		uint32_t d1 = d0 + batch < d_end ? d0 + batch : d_end;
		/* cached links live at slot = direction, built during the first pass that runs */
		uint32_t slot0 = cached ? d0 : 0;
		if (!cached || !*built) {
			int rc = build_links(b, d0, d1 - d0, slot0, err);
			if (rc)
				return rc;
		}
		gather_ctx c = { b, d0, d1, slot0 };
		int rc = points
			? kp_parallel_for(b->threads, b->point_count, 64, gather_points_run, &c, b->cancel)
			: kp_parallel_for(b->threads, S, 2048, gather_surfels_run, &c, b->cancel);
		if (rc == 0 && !points && b->fog && b->fnod.count)
			rc = kp_parallel_for(b->threads, b->fnod.count, 64, gather_nodes_run, &c, b->cancel);
		if (rc)
			return rc;
		progress(b, stage, d1, b->n);
	}
	if (cached)
		*built = 1;
	return 0;
}

static void bounce_tail(bake *b)
{
	double gain[4];
	kp_bake_bounce_tail(b->s.count, b->s.area, b->lout, b->lprev[0], b->lprev[1], gain);
	/* the fog's S carries the same tail (the surfels and the fog are one system; its ratio is
	 * measured on the surfels): fnext holds the S before the last pass (fog_update) */
	if (b->fog)
		kp_fog_tail(b->fsrc, b->fnext, b->fnod.count, gain);
}

static void bake_free(bake *b)
{
	kp_surfels_free(&b->s);
	free(b->edirect);
	free(b->lout);
	free(b->lprev[0]);
	free(b->lprev[1]);
	free(b->egather);
	free(b->dirs);
	free(b->shacc);
	free(b->slinks);
	free(b->plinks);
	kp_fog_nodes_free(&b->fnod);
	free(b->fsrc);
	free(b->fnext);
	free(b->fgather);
	free(b->flinks);
}

/* The fog's nodes over its grid (fog.h kp_fog_nodes_make: the grid spans the region, which the
 * list grids cover) and S before any gather: the lights' single scattering. 0, 1 cancelled,
 * -1 error. */
static int fog_setup(bake *b, const kp_bvh *bvh, kf_error *err)
{
	int rc = kp_fog_nodes_make(b->scene, bvh, &b->fgrid, b->threads, b->cancel, &b->fnod, err);
	if (rc)
		return rc;
	uint32_t F = b->fnod.count;
	b->fsrc = kf_mallocarray(4 * (size_t)F, sizeof *b->fsrc);
	b->fnext = kf_calloc(4 * (size_t)F, sizeof *b->fnext);
	b->fgather = kf_calloc(4 * (size_t)F, sizeof *b->fgather);
	if (!b->fsrc || !b->fnext || !b->fgather)
		return kf_nomem(err, "a fog grid of %u nodes", F);
	memcpy(b->fsrc, b->fnod.light, sizeof(float) * 4 * F);
	return 0;
}

/* After a bounce pass: the next S = direct + the gathered fluence / (4 pi). */
static void fog_update(bake *b)
{
	double k = b->weight / (4.0 * KF_PI);
	for (size_t j = 0; j < (size_t)b->fnod.count; j++)
		for (int ch = 0; ch < 4; ch++)
			b->fnext[j * 4 + ch] = (float)(b->fnod.light[j * 4 + ch] + k * b->fgather[j * 4 + ch]);
	float *t = b->fsrc;
	b->fsrc = b->fnext;
	b->fnext = t;
}

static int cancelled(kf_error *err)
{
	return kf_fail(err, KF_ERR_CANCELLED, "bake cancelled");
}


/* ---- the steps kiln debug shares (bake_cpu.h) ---- */

/* The far surfels' ratio and extent (metres) of a bake with tuning tune over scene. */
static void far_settings(const kp_bake_scene *scene, const kp_bake_cpu_tuning *tune,
	double *far_ratio, double *far_extent)
{
	const kf_aabb *r = &scene->region;
	*far_ratio = tune->far_ratio > 0 ? tune->far_ratio : KP_BAKE_FAR_RATIO;
	*far_extent = tune->far_extent > 0 ? tune->far_extent : KP_BAKE_FAR_EXTENT;
	if (tune->far_ratio < 0 || tune->far_extent < 0)
		*far_ratio = *far_extent = 0;
	*far_extent *= kf_v3_len(kf_v3_sub(r->hi, r->lo));
}

void kp_bake_cpu_bounds(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_surfels *s, kf_aabb *out)
{
	*out = scene->region;
	for (uint32_t p = 0; p < point_count; p++)
		kf_aabb_add(out, kf_v3(points[p * 3], points[p * 3 + 1], points[p * 3 + 2]));
	for (uint32_t i = 0; i < s->count; i++) {
		const float *q = s->cell + (size_t)i * 3;
		/* > the footprint box's reach from its centre (1.23 h) */
		double h = 2.0 * fmax(s->half[(size_t)i * 2], s->half[(size_t)i * 2 + 1]);
		kf_aabb_add(out, kf_v3(q[0] - h, q[1] - h, q[2] - h));
		kf_aabb_add(out, kf_v3(q[0] + h, q[1] + h, q[2] + h));
	}
}

static double texel_of(double spacing, const kp_bake_cpu_tuning *tune)
{
	return spacing * (tune->texel_ratio > 0 ? tune->texel_ratio : KP_BAKE_TEXEL_RATIO);
}

static int grid_too_big(const kf_aabb *bounds, uint64_t max_texels, double texel, kf_error *err)
{
	return kf_fail(err, KF_ERR_LIMIT,
		"list grid of %llu texels (region %.1f m across at %.3f m texels): too many",
		(unsigned long long)max_texels, kf_v3_len(kf_v3_sub(bounds->hi, bounds->lo)), texel);
}

/* opt, or every default (zeros) when NULL; *tune the tuning given, or none (zeros). */
static const kp_bake_options *options_or_defaults(const kp_bake_options *opt,
	const kp_bake_cpu_tuning *tuning, kp_bake_cpu_tuning *tune)
{
	static const kp_bake_options defaults;
	memset(tune, 0, sizeof *tune);
	if (tuning)
		*tune = *tuning;
	return opt ? opt : &defaults;
}

int kp_bake_cpu_surfelize(const kp_bake_scene *scene, const kp_bake_options *opt,
	const kp_bake_cpu_tuning *tuning, kp_surfels *out, double *spacing, kf_error *err)
{
	memset(out, 0, sizeof *out);
	kp_bake_cpu_tuning tune;
	opt = options_or_defaults(opt, tuning, &tune);
	double sp;
	uint32_t rays, resolve_rays, bounces;
	if (kp_bake_settings(scene, NULL, 0, opt, &sp, &rays, &resolve_rays, &bounces, err))
		return -1;
	if (spacing)
		*spacing = sp;
	double far_ratio, far_extent;
	far_settings(scene, &tune, &far_ratio, &far_extent);
	int rc = kp_surfelize_far(scene, sp, far_ratio, far_extent, kp_threads_resolve(opt->threads),
		opt->cancel, out, err);
	return rc == 0 ? 0 : rc < 0 ? -1 : kf_fail(err, KF_ERR_CANCELLED, "bake cancelled");
}

int kp_bake_cpu_list_grid(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning, const kp_surfels *s,
	uint32_t k, kp_list_grid *g, uint32_t *rays_out, uint64_t *max_texels, kf_error *err)
{
	kp_bake_cpu_tuning tune;
	opt = options_or_defaults(opt, tuning, &tune);
	double spacing;
	uint32_t rays, resolve_rays, bounces;
	if (kp_bake_settings(scene, points, point_count, opt, &spacing, &rays, &resolve_rays, &bounces, err))
		return -1;
	if (rays_out)
		*rays_out = rays;
	if (k >= rays)
		return kf_fail(err, KF_ERR_SCHEMA, "direction %u: the bake has %u bounce directions "
			"(0 to %u)", k, rays, rays - 1);
	uint64_t seed = opt->seed ? opt->seed : 1; /* as kp_bake_cpu_tuned: seed 0 means 1 */
	double *dirs = kf_mallocarray(3 * (size_t)rays, sizeof *dirs);
	if (!dirs)
		return kf_nomem(err, "%u directions", rays);
	kp_directions(rays, seed, dirs);
	kf_aabb bounds;
	kp_bake_cpu_bounds(scene, points, point_count, s, &bounds);
	double texel = texel_of(spacing, &tune);
	uint64_t mt = kp_list_grid_max_texels(&bounds, texel);
	if (max_texels)
		*max_texels = mt;
	if (mt > (1ull << 31)) {
		free(dirs);
		return grid_too_big(&bounds, mt, texel, err);
	}
	kp_list_grid_init(g, dirs + (size_t)k * 3, &bounds, texel, seed, k);
	free(dirs);
	return 0;
}

/* What kp_bake_cpu_surfel_light_of keeps of a bake (NULL for a plain bake). */
typedef struct keep_light {
	kp_bake_cpu_surfel_light *out;
	const double *points;  /* the bake's points: they only widen the list grids' bounds */
	uint32_t point_count;
} keep_light;

static int bake_run(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning, float *sh_out,
	kp_bake_stats *stats, keep_light *keep, kf_error *err)
{
	double t_start = kp_now_seconds();
	kp_bake_cpu_tuning tune;
	opt = options_or_defaults(opt, tuning, &tune);
	if (!scene || (point_count && (!points || !sh_out)) || (scene->tri_count && !scene->tris) ||
		(scene->material_count && !scene->materials) || (scene->light_count && !scene->lights))
		return kf_fail(err, KF_ERR_INTERNAL, "kp_bake_cpu: missing scene, points or output");
	double spacing;
	uint32_t rays, resolve_rays, bounces;
	if (kp_bake_settings(scene, points, point_count, opt, &spacing, &rays, &resolve_rays, &bounces, err))
		return -1;

	bake b;
	memset(&b, 0, sizeof b);
	b.scene = scene;
	b.opt = opt;
	b.threads = kp_threads_resolve(opt->threads);
	b.cancel = opt->cancel;
	b.points = points;
	b.point_count = point_count;
	b.n = rays;
	b.weight = 4.0 * KF_PI / (2.0 * rays);
	b.texel = texel_of(spacing, &tune);
	b.plane_eps = spacing * (tune.plane_eps > 0 ? tune.plane_eps : KP_BAKE_PLANE_EPS);
	b.near_eps = spacing * KP_BAKE_NEAR_EPS;
	double shadow_offset = spacing * (tune.shadow_offset > 0 ? tune.shadow_offset : KP_BAKE_SHADOW_OFFSET);
	uint64_t budget = tune.link_budget ? tune.link_budget : DEFAULT_LINK_BUDGET;
	kp_bake_options opt_seeded = *opt; /* seed 0 means 1 (bake.h) */
	opt_seeded.seed = opt->seed ? opt->seed : 1;
	b.opt = &opt_seeded;

	/* 1. surfels: the region at the spacing, the geometry around it coarser with distance */
	double far_ratio, far_extent;
	far_settings(scene, &tune, &far_ratio, &far_extent);
	progress(&b, "surfels", 0, 1);
	int rc = kp_surfelize_far(scene, spacing, far_ratio, far_extent, b.threads, b.cancel, &b.s, err);
	if (rc) {
		bake_free(&b);
		return rc < 0 ? -1 : cancelled(err);
	}
	progress(&b, "surfels", 1, 1);
	uint32_t S = b.s.count;

	/* the list grids cover the region, the points and every surfel's footprint */
	if (keep)
		kp_bake_cpu_bounds(scene, keep->points, keep->point_count, &b.s, &b.bounds);
	else
		kp_bake_cpu_bounds(scene, points, point_count, &b.s, &b.bounds);
	b.fog = scene->fog_count > 0;
	if (b.fog) /* its nodes span the region, which the list grids cover */
		kp_fog_grid_init(&b.fgrid, &scene->region, spacing);
	b.max_texels = kp_list_grid_max_texels(&b.bounds, b.texel);
	if (b.max_texels > (1ull << 31)) {
		bake_free(&b);
		return grid_too_big(&b.bounds, b.max_texels, b.texel, err);
	}
	size_t sn = S ? S : 1;

	/* 2. direct light */
	progress(&b, "direct", 0, 1);
	b.edirect = kf_mallocarray(3 * sn, sizeof(float));
	b.lout = kf_mallocarray(4 * sn, sizeof(float));
	b.egather = kf_mallocarray(4 * sn, sizeof(double));
	b.dirs = kf_mallocarray(3 * (size_t)rays, sizeof(double));
	b.shacc = kf_calloc((size_t)(point_count ? point_count : 1) * 16, sizeof(double));
	if (!b.edirect || !b.lout || !b.egather || !b.dirs || !b.shacc) {
		bake_free(&b);
		return kf_nomem(err, "%u surfels, %u points", S, point_count);
	}
	memset(b.edirect, 0, sizeof(float) * 3 * sn);
	if ((scene->light_count && S) || b.fog) {
		kp_bvh bvh;
		if (kp_bvh_build(scene->tris, scene->tri_count, &bvh, err) ||
			kp_bvh_set_cutouts(&bvh, scene, err)) {
			kp_bvh_free(&bvh);
			bake_free(&b);
			return -1;
		}
		rc = scene->light_count && S ?
			kp_direct_light(scene, &bvh, &b.s, shadow_offset, b.threads, b.cancel, b.edirect) : 0;
		if (rc == 0 && b.fog)
			rc = fog_setup(&b, &bvh, err);
		kp_bvh_free(&bvh);
		if (rc) {
			bake_free(&b);
			return rc < 0 ? -1 : cancelled(err);
		}
	}
	if (run_outgoing(&b, 0)) {
		bake_free(&b);
		return cancelled(err);
	}
	if (tune.on_pass)
		tune.on_pass(tune.on_pass_user, "direct", 0, &b.s, b.lout);
	progress(&b, "direct", 1, 1);

	/* 3. directions and how the links are kept */
	kp_directions(rays, b.opt->seed, b.dirs);
	b.want_s = bounces > 0;
	b.want_p = point_count > 0;
	b.want_f = b.fog && bounces > 0;
	/* Three ways, by what fits the budget: every link kept (the points' with the first
	 * bounce pass's lists); the surfels' and fog nodes' kept (the bounce passes walk once)
	 * and the points' made in the resolve, a batch of directions at a time; or nothing kept,
	 * the lists rebuilt every pass a batch at a time. The same bytes each way. */
	uint64_t s_dir = 4ull * ((b.want_s ? S : 0) + (b.want_f ? 2ull * b.fnod.count : 0));
	uint64_t p_dir = 8ull * point_count;
	int cached = (s_dir + p_dir) * rays <= budget;
	int cache_s = cached || s_dir * rays <= budget;
	uint32_t batch, p_slots;
	if (cached) {
		batch = CACHED_BATCH;
		p_slots = rays;
	} else if (cache_s) {
		batch = CACHED_BATCH;
		uint64_t fit = p_dir ? (budget - s_dir * rays) / p_dir : rays;
		p_slots = fit < 1 ? 1 : fit > rays ? rays : (uint32_t)fit;
	} else {
		/* rebuild the lists every pass, a budget's worth of directions at a time */
		uint64_t most = 4ull * (S > 2ull * point_count ? S : 2ull * point_count) +
			(b.want_f ? 8ull * b.fnod.count : 0);
		uint64_t fit = most ? budget / most : rays;
		batch = fit < 1 ? 1 : fit > rays ? rays : (uint32_t)fit;
		p_slots = batch;
	}
	uint32_t s_slots = cache_s ? rays : batch;
	b.slinks = kf_mallocarray(b.want_s ? (size_t)s_slots * S : 1, sizeof(int32_t));
	b.plinks = kf_mallocarray(b.want_p ? (size_t)p_slots * 2 * point_count : 1, sizeof(int32_t));
	if (b.want_f)
		b.flinks = kf_mallocarray((size_t)s_slots * 2 * b.fnod.count, sizeof(int32_t));
	b.want_p = b.want_p && cached;
	if (!b.slinks || !b.plinks || (b.want_f && !b.flinks)) {
		bake_free(&b);
		return kf_nomem(err, "neighbour links");
	}
	int built = 0;

	/* 4. bounce passes (Jacobi: pass k reads only pass k - 1's outgoing radiance) */
	int tail = bounces >= 2 && !tune.no_tail;
	if (tail) {
		b.lprev[0] = kf_mallocarray(4 * sn, sizeof(float));
		b.lprev[1] = kf_mallocarray(4 * sn, sizeof(float));
		if (!b.lprev[0] || !b.lprev[1]) {
			bake_free(&b);
			return kf_nomem(err, "%u surfels", S);
		}
		memcpy(b.lprev[0], b.lout, sizeof(float) * 4 * sn);
	}
	for (uint32_t k = 1; k <= bounces; k++) {
		char stage[32];
		snprintf(stage, sizeof stage, "bounce %u", k);
		memset(b.egather, 0, sizeof(double) * 4 * sn);
		if (b.fog)
			memset(b.fgather, 0, sizeof(double) * 4 * b.fnod.count);
		if (!cache_s) {
			b.want_s = 1;
			b.want_p = 0;
			b.want_f = b.fog;
		}
		rc = pass(&b, 0, cache_s, &built, batch, stage, 0, rays, err);
		if (rc == 0 && tail) {
			float *t = b.lprev[1];
			b.lprev[1] = b.lprev[0];
			b.lprev[0] = t;
			memcpy(b.lprev[0], b.lout, sizeof(float) * 4 * sn);
		}
		if (rc == 0)
			rc = run_outgoing(&b, 1);
		if (rc == 0 && b.fog)
			fog_update(&b);
		if (rc) {
			bake_free(&b);
			return rc < 0 ? -1 : cancelled(err);
		}
		if (tune.on_pass)
			tune.on_pass(tune.on_pass_user, "bounce", k, &b.s, b.lout);
	}

	if (tail) {
		bounce_tail(&b);
		if (tune.on_pass)
			tune.on_pass(tune.on_pass_user, "tail", bounces, &b.s, b.lout);
	}

	/* 5. resolve at the points along resolve_rays directions (bake.h): the bounce passes'
	 * (their point links came with the surfel links when those are kept) and then the extra
	 * set, in lists of the point texels alone (kp_resolve_directions) */
	uint64_t gathered = resolve_rays;
	double gather_error = 0;
	if (point_count && kp_gather_rounds_apply(rays, resolve_rays, b.opt->target_error)) {
		/* in rounds, until the error estimate reaches the target (settings.h) */
		kp_gather_rounds gr;
		double *all = NULL;
		if (kp_gather_rounds_init(&gr, point_count, rays, resolve_rays, b.opt->target_error,
			b.opt->estimate_skip, err) != 0 ||
			!(all = kf_mallocarray(3 * (size_t)gr.max_dirs, sizeof(double))) ||
			kp_gather_rounds_directions(&gr, b.opt->seed, all, err) != 0) {
			if (all == NULL && gr.last)
				kf_nomem(err, "%u final gather directions", gr.max_dirs);
			free(all);
			kp_gather_rounds_free(&gr);
			bake_free(&b);
			return -1;
		}
		free(b.dirs);
		b.dirs = all;
		b.n = gr.max_dirs;
		if (!cached) {
			b.want_s = 0;
			b.want_f = 0;
			b.want_p = 1;
		}
		rc = pass(&b, 1, cached, &built, cached ? batch : p_slots, "resolve", 0, rays, err);
		bool stop = rc == 0 && kp_gather_rounds_end(&gr, rays, b.shacc, 16);
		b.want_s = 0;
		b.want_f = 0;
		b.want_p = 1;
		uint64_t fit = budget / (8ull * point_count), slots = p_slots;
		uint32_t pb = (uint32_t)(fit < 1 ? 1 : fit < slots ? fit : slots);
		while (rc == 0 && !stop) {
			uint32_t d0 = gr.dirs_done, n = kp_gather_rounds_next(&gr);
			rc = pass(&b, 1, 0, &built, pb, "resolve", d0, d0 + n, err);
			stop = rc == 0 && kp_gather_rounds_end(&gr, n, b.shacc, 16);
		}
		gathered = gr.dirs_done;
		gather_error = gr.error;
		kp_gather_rounds_free(&gr);
		if (rc) {
			bake_free(&b);
			return rc < 0 ? -1 : cancelled(err);
		}
		b.weight = 4.0 * KF_PI / (2.0 * (double)gathered);
		for (uint64_t i = 0; i < (uint64_t)point_count * 16; i++)
			sh_out[i] = (float)(b.shacc[i] * b.weight);
	} else if (point_count) {
		double *all = kf_mallocarray(3 * (size_t)resolve_rays, sizeof(double));
		if (!all) {
			bake_free(&b);
			return kf_nomem(err, "%u final gather directions", resolve_rays);
		}
		kp_resolve_directions(rays, resolve_rays, b.opt->seed, all);
		free(b.dirs);
		b.dirs = all;
		b.n = resolve_rays;
		uint32_t first = resolve_rays < rays ? resolve_rays : rays;
		bool same = resolve_rays >= rays; /* the first `rays` are the bounce directions */
		if (!cached || !same) {
			b.want_s = 0;
			b.want_f = 0;
			b.want_p = 1;
		}
		rc = pass(&b, 1, cached && same, &built, cached && same ? batch : p_slots, "resolve", 0, first, err);
		if (rc == 0 && resolve_rays > rays) {
			b.want_s = 0;
			b.want_f = 0;
			b.want_p = 1;
			/* the extra directions through the link slots from 0: cached slots hold the
			 * bounce directions, a batch of point links fits where they were */
			uint64_t fit = budget / (8ull * point_count), slots = p_slots;
			uint32_t pb = (uint32_t)(fit < 1 ? 1 : fit < slots ? fit : slots);
			rc = pass(&b, 1, 0, &built, pb, "resolve", rays, resolve_rays, err);
		}
		if (rc) {
			bake_free(&b);
			return rc < 0 ? -1 : cancelled(err);
		}
		b.weight = 4.0 * KF_PI / (2.0 * resolve_rays);
		for (uint64_t i = 0; i < (uint64_t)point_count * 16; i++)
			sh_out[i] = (float)(b.shacc[i] * b.weight);
	}
	progress(&b, "resolve", b.n, b.n);
	if (stats) {
		stats->surfels = S;
		stats->directions = rays;
		stats->points = point_count;
		stats->surfel_direction_updates = (uint64_t)S * rays * bounces;
		stats->links_kept = cached ? 2 : cache_s ? 1 : 0;
		stats->gather_directions = point_count ? gathered : 0;
		stats->gather_error = gather_error;
		stats->seconds = kp_now_seconds() - t_start;
	}
	if (keep) {
		kp_bake_cpu_surfel_light *o = keep->out;
		o->sky = kf_mallocarray(sn, sizeof *o->sky);
		if (!o->sky) {
			bake_free(&b);
			return kf_nomem(err, "the sky light of %u surfels", S);
		}
		/* the last pass's gather (the tail changes lout, not egather); none without a pass */
		for (uint32_t i = 0; i < S; i++)
			o->sky[i] = bounces ? (float)(b.weight * b.egather[(size_t)i * 4 + 3] / KF_PI) : 0.0f;
		o->passes = bounces;
		o->s = b.s;
		o->lout = b.lout;
		memset(&b.s, 0, sizeof b.s);
		b.lout = NULL;
	}
	bake_free(&b);
	return 0;
}

int kp_bake_cpu_tuned(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning, float *sh_out,
	kp_bake_stats *stats, kf_error *err)
{
	return bake_run(scene, points, point_count, opt, tuning, sh_out, stats, NULL, err);
}

int kp_bake_cpu_surfel_light_of(const kp_bake_scene *scene, const double *points,
	uint32_t point_count, const kp_bake_options *opt, const kp_bake_cpu_tuning *tuning,
	kp_bake_cpu_surfel_light *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (point_count && !points)
		return kf_fail(err, KF_ERR_INTERNAL, "kp_bake_cpu_surfel_light_of: missing points");
	/* nothing to resolve: the points only widen the bounds, through keep */
	keep_light keep = { out, points, point_count };
	int rc = bake_run(scene, NULL, 0, opt, tuning, NULL, NULL, &keep, err);
	if (rc)
		kp_bake_cpu_surfel_light_free(out);
	return rc;
}

void kp_bake_cpu_surfel_light_free(kp_bake_cpu_surfel_light *l)
{
	if (!l)
		return;
	kp_surfels_free(&l->s);
	free(l->lout);
	free(l->sky);
	memset(l, 0, sizeof *l);
}

int kp_bake_cpu(const kp_bake_scene *scene, const double *points, uint32_t point_count,
	const kp_bake_options *opt, float *sh_out, kp_bake_stats *stats, kf_error *err)
{
	return kp_bake_cpu_tuned(scene, points, point_count, opt, NULL, sh_out, stats, err);
}

void kp_bake_scene_free(kp_bake_scene *scene)
{
	if (!scene)
		return;
	free(scene->tris);
	free(scene->materials);
	free(scene->lights);
	free(scene->fogs);
	memset(scene, 0, sizeof *scene);
}
