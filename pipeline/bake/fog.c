/* fog.c - optical depth in closed form, the fog grid and a segment's transfer (fog.h). */
#include "pipeline/bake/fog.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "formats/shmath.h"
#include "formats/alloc.h"
#include "pipeline/bake/bake_threads.h"
#include "pipeline/bake/direct.h"
#include "pipeline/bake/lists.h"
#include "pipeline/bake/surfel.h"
#include "pipeline/common/map.h"

/* The part [*a, *b] of [t0, t1] inside medium f along o + t w; false when none. */
static bool medium_interval(const kp_bake_fog *f, const double o[3], const double w[3],
	double t0, double t1, double *a, double *b)
{
	double lo = t0, hi = t1;
	if (f->bounded) {
		const double *m = f->to_box;
		for (int k = 0; k < 3; k++) {
			double lp = m[4 * k] * o[0] + m[4 * k + 1] * o[1] + m[4 * k + 2] * o[2] + m[4 * k + 3];
			double lw = m[4 * k] * w[0] + m[4 * k + 1] * w[1] + m[4 * k + 2] * w[2];
			if (lw == 0) {
				if (!(lp >= -1 && lp <= 1))
					return false;
				continue;
			}
			double ta = (-1 - lp) / lw, tb = (1 - lp) / lw;
			if (ta > tb) {
				double t = ta;
				ta = tb;
				tb = t;
			}
			if (ta > lo)
				lo = ta;
			if (tb < hi)
				hi = tb;
		}
	}
	*a = lo;
	*b = hi;
	return lo < hi;
}

/* One medium's optical depth over [a, b] (a < b, b may be INFINITY). */
static double medium_depth(const kp_bake_fog *f, const double o[3], const double w[3], double a,
	double b)
{
	if (!(f->sigma_t > 0))
		return 0;
	if (!(f->height > 0))
		return isinf(b) ? INFINITY : f->sigma_t * (b - a);
	/* sigma exp(-(y(t) - y0) / H), y(t) = o.y + t w.y */
	double k = w[1] / f->height;
	if (isinf(b)) { /* to the sky: finite only upward, sigma e(a) / k */
		if (!(k > 0))
			return INFINITY;
		return f->sigma_t * exp(-(o[1] + a * w[1] - f->y0) / f->height) / k;
	}
	/* from the lower end, so no exponential overflows where the depth is finite:
	 * sigma e(y_lo) (1 - exp(-|k| len)) / |k| */
	double len = b - a, ak = fabs(k), x = ak * len;
	double ylo = fmin(o[1] + a * w[1], o[1] + b * w[1]);
	double factor = x < 1e-12 ? len : -expm1(-x) / ak;
	return f->sigma_t * exp(-(ylo - f->y0) / f->height) * factor;
}

double kp_fog_optical_depth(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double t0, double t1)
{
	double tau = 0;
	for (uint32_t m = 0; m < n; m++) {
		double a, b;
		if (medium_interval(&f[m], o, w, t0, t1, &a, &b))
			tau += medium_depth(&f[m], o, w, a, b);
	}
	return tau;
}

double kp_fog_transmittance(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double t0, double t1)
{
	return exp(-kp_fog_optical_depth(f, n, o, w, t0, t1));
}

void kp_fog_grid_init(kp_fog_grid *g, const kf_aabb *bounds, double spacing)
{
	memset(g, 0, sizeof *g);
	const double blo[3] = { bounds->lo.x, bounds->lo.y, bounds->lo.z };
	const double bhi[3] = { bounds->hi.x, bounds->hi.y, bounds->hi.z };
	double e[3], longest = 0;
	for (int k = 0; k < 3; k++) {
		e[k] = bhi[k] - blo[k];
		if (!(e[k] > 0))
			e[k] = 0;
		longest = fmax(longest, e[k]);
	}
	double h = fmax(longest / KP_FOG_GRID_CELLS, KP_FOG_CELL_SPACINGS * spacing);
	if (!(h > 0))
		h = 1;
	g->h = h;
	g->count = 1;
	for (int k = 0; k < 3; k++) {
		g->n[k] = (uint32_t)ceil(e[k] / h) + 1;
		g->lo[k] = blo[k];
		g->d[k] = g->n[k] > 1 ? e[k] / (g->n[k] - 1) : 0;
		g->count *= g->n[k];
	}
}

void kp_fog_grid_node(const kp_fog_grid *g, uint64_t j, double p[3])
{
	uint64_t i = j % g->n[0], r = j / g->n[0];
	uint64_t jy = r % g->n[1], k = r / g->n[1];
	p[0] = g->lo[0] + (double)i * g->d[0];
	p[1] = g->lo[1] + (double)jy * g->d[1];
	p[2] = g->lo[2] + (double)k * g->d[2];
}

/* Node index of corner c (bit 0 x, 1 y, 2 z) of the cell at (x, y, z); UINT64_MAX past the
 * grid. */
static inline uint64_t corner(const kp_fog_grid *g, uint32_t x, uint32_t y, uint32_t z, int c)
{
	uint32_t ix = x + (c & 1), iy = y + (c >> 1 & 1), iz = z + (c >> 2 & 1);
	if (ix >= g->n[0] || iy >= g->n[1] || iz >= g->n[2])
		return UINT64_MAX;
	return ((uint64_t)iz * g->n[1] + iy) * g->n[0] + ix;
}

/* S at p: trilinear over the cell's nodes with the fewest backs (fog.h), clamped to the grid;
 * where p lies on a face, an edge or a node of the cell that none of them touch (a weight of
 * 0 each), their plain mean. */
static void sample(const kp_fog_grid *g, const float *src, const uint8_t *backs, const double p[3],
	double s[4])
{
	uint32_t i0[3];
	double f[3];
	for (int k = 0; k < 3; k++) {
		double top = (double)(g->n[k] - 1);
		double x = g->d[k] > 0 ? (p[k] - g->lo[k]) / g->d[k] : 0;
		x = x > 0 ? (x < top ? x : top) : 0;
		uint32_t i = (uint32_t)x;
		if (g->n[k] >= 2 && i > g->n[k] - 2)
			i = g->n[k] - 2;
		i0[k] = i;
		f[k] = g->n[k] >= 2 ? x - i : 0;
	}
	/* two passes over the 8 corners, scalars only (no per-call arrays: this is the fog's
	 * innermost loop) */
	uint32_t fewest = UINT32_MAX;
	if (backs)
		for (int c = 0; c < 8; c++) {
			uint64_t j = corner(g, i0[0], i0[1], i0[2], c);
			if (j != UINT64_MAX && backs[j] < fewest)
				fewest = backs[j];
		}
	s[0] = s[1] = s[2] = s[3] = 0;
	double wsum = 0, m0 = 0, m1 = 0, m2 = 0, m3 = 0, count = 0;
	for (int c = 0; c < 8; c++) {
		uint64_t j = corner(g, i0[0], i0[1], i0[2], c);
		if (j == UINT64_MAX || (backs && backs[j] != fewest))
			continue;
		double wt = (c & 1 ? f[0] : 1 - f[0]) * (c & 2 ? f[1] : 1 - f[1]) * (c & 4 ? f[2] : 1 - f[2]);
		if (!(wt > 0))
			wt = 0;
		const float *v = src + j * 4;
		for (int ch = 0; ch < 4; ch++)
			s[ch] += wt * v[ch];
		m0 += v[0];
		m1 += v[1];
		m2 += v[2];
		m3 += v[3];
		wsum += wt;
		count += 1;
	}
	if (wsum > 0) {
		for (int ch = 0; ch < 4; ch++)
			s[ch] /= wsum;
	} else if (count > 0) {
		s[0] = m0 / count;
		s[1] = m1 / count;
		s[2] = m2 / count;
		s[3] = m3 / count;
	}
}

/* Which nodes a tap can read (sample): those among the fewest backs of some cell of theirs. */
static void mark_read(const kp_fog_grid *g, const uint8_t *backs, uint8_t *read)
{
	memset(read, 0, (size_t)g->count);
	uint32_t m[3];
	for (int k = 0; k < 3; k++)
		m[k] = g->n[k] >= 2 ? g->n[k] - 1 : 1;
	for (uint32_t z = 0; z < m[2]; z++)
		for (uint32_t y = 0; y < m[1]; y++)
			for (uint32_t x = 0; x < m[0]; x++) {
				uint32_t fewest = UINT32_MAX;
				for (int c = 0; c < 8; c++) {
					uint64_t j = corner(g, x, y, z, c);
					if (j != UINT64_MAX && backs[j] < fewest)
						fewest = backs[j];
				}
				for (int c = 0; c < 8; c++) {
					uint64_t j = corner(g, x, y, z, c);
					if (j != UINT64_MAX && backs[j] == fewest)
						read[j] = 1;
				}
			}
}

double kp_fog_box_exit(const double lo[3], const double hi[3], const double o[3], const double w[3])
{
	double a = 0, e = INFINITY;
	for (int k = 0; k < 3; k++) {
		if (w[k] == 0) {
			if (!(o[k] >= lo[k] && o[k] <= hi[k]))
				return 0;
			continue;
		}
		double ta = (lo[k] - o[k]) / w[k], tb = (hi[k] - o[k]) / w[k];
		a = fmax(a, fmin(ta, tb));
		e = fmin(e, fmax(ta, tb));
	}
	return a < e ? e : 0;
}

/* Where o + t w leaves the grid's box. */
static double grid_exit(const kp_fog_grid *g, const double o[3], const double w[3])
{
	double hi[3];
	for (int k = 0; k < 3; k++)
		hi[k] = g->lo[k] + (g->n[k] - 1) * g->d[k];
	return kp_fog_box_exit(g->lo, hi, o, w);
}

/* One piece [a, b] of a segment: scales *T by its transmittance and sets wt (4 channels) to
 * what it scatters per unit S: albedo x the transmittance it takes away. false when it takes
 * none. */
static inline bool piece(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3], double a,
	double b, double *T, double wt[4])
{
	double tau = 0, at[4] = { 0, 0, 0, 0 }, inf_alb[4] = { 0, 0, 0, 0 };
	bool infinite = false;
	for (uint32_t m = 0; m < n; m++) {
		double ma, mb;
		if (!medium_interval(&f[m], o, w, a, b, &ma, &mb))
			continue;
		double d = medium_depth(&f[m], o, w, ma, mb);
		if (!(d > 0))
			continue;
		double al[4] = { f[m].albedo[0], f[m].albedo[1], f[m].albedo[2], kp_luminance(f[m].albedo) };
		if (isinf(d)) {
			if (!infinite)
				memcpy(inf_alb, al, sizeof al);
			infinite = true;
			continue;
		}
		tau += d;
		for (int ch = 0; ch < 4; ch++)
			at[ch] += al[ch] * d;
	}
	if (!infinite && !(tau > 0))
		return false;
	double Tn = infinite ? 0 : *T * exp(-tau), gone = *T - Tn;
	*T = Tn;
	if (!(gone > 0))
		return false;
	for (int ch = 0; ch < 4; ch++)
		wt[ch] = (infinite ? inf_alb[ch] : at[ch] / tau) * gone;
	return true;
}

static inline uint32_t pieces(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double len, double cap, double step, double u, double tap[KP_FOG_TAPS + 1],
	double wt[KP_FOG_TAPS + 1][4], double *T)
{
	double len0 = len > 0 ? len : 0;
	cap = fmin(len0, cap > 0 ? cap : 0);
	*T = 1;
	uint32_t K = 0, out = 0;
	if (cap > 0) {
		double c = ceil(cap / step);
		K = c < 1 ? 1 : c > KP_FOG_TAPS ? KP_FOG_TAPS : (uint32_t)c;
	}
	for (uint32_t k = 0; k < K; k++) {
		double a = cap * k / K, b = cap * (k + 1) / K;
		if (piece(f, n, o, w, a, b, T, wt[out]))
			tap[out++] = a + u * (b - a);
	}
	if (cap < len0 && piece(f, n, o, w, cap, len0, T, wt[out]))
		tap[out++] = isinf(len0) ? cap : cap + u * (len0 - cap);
	return out;
}

uint32_t kp_fog_pieces(const kp_bake_fog *f, uint32_t n, const double o[3], const double w[3],
	double len, double cap, double step, double u, double tap[KP_FOG_TAPS + 1],
	double wt[KP_FOG_TAPS + 1][4], double *T)
{
	return pieces(f, n, o, w, len, cap, step, u, tap, wt, T);
}

void kp_fog_segment(const kp_bake_fog *f, uint32_t n, const kp_fog_grid *g, const float *src,
	const uint8_t *backs, const double o[3], const double w[3], double len, double u,
	const float end[4], float out[4])
{
	double tap[KP_FOG_TAPS + 1], wt[KP_FOG_TAPS + 1][4], T, acc[4] = { 0, 0, 0, 0 };
	uint32_t np = pieces(f, n, o, w, len, grid_exit(g, o, w), g->h, u, tap, wt, &T);
	for (uint32_t k = 0; k < np; k++) {
		double p[3] = { o[0] + tap[k] * w[0], o[1] + tap[k] * w[1], o[2] + tap[k] * w[2] }, s[4];
		sample(g, src, backs, p, s);
		for (int ch = 0; ch < 4; ch++)
			acc[ch] += wt[k][ch] * s[ch];
	}
	for (int ch = 0; ch < 4; ch++)
		out[ch] = (float)(T * end[ch] + acc[ch]);
}

double kp_fog_jitter(uint64_t seed, uint64_t i, uint32_t d)
{
	uint64_t x = kp_mix64(seed ^ (i * 0x9E3779B97F4A7C15ull) ^ ((uint64_t)d * 0xD1B54A32D192ED03ull));
	return (double)(x >> 11) * 0x1.0p-53;
}

/* ---- the lights at the nodes ---- */

typedef struct light_ctx {
	const kp_bake_scene *scene;
	const kp_bvh *bvh;
	const double *nodes;
	const uint8_t *read;
	double min_dist;
	float *out;
} light_ctx;

static void light_run(void *vctx, uint32_t worker, uint64_t first, uint64_t end)
{
	(void)worker;
	light_ctx *c = vctx;
	const double inv4pi = 1.0 / (4.0 * KF_PI);
	for (uint64_t j = first; j < end; j++) {
		float *o = c->out + j * 4;
		o[0] = o[1] = o[2] = o[3] = 0;
		if (!c->read[j])
			continue; /* no tap reads it */
		double e[3];
		kp_direct_medium(c->scene, c->bvh, c->nodes + j * 3, c->min_dist, e);
		for (int ch = 0; ch < 3; ch++)
			o[ch] = (float)(e[ch] * inv4pi);
	}
}

static int node_light(const kp_bake_scene *scene, const kp_bvh *bvh, const double *nodes,
	const uint8_t *read, uint64_t count, double h, uint32_t threads,
	volatile sig_atomic_t *cancel, float *out)
{
	light_ctx c = { scene, bvh, nodes, read, 0.5 * h, out };
	return kp_parallel_for(threads, count, 64, light_run, &c, cancel);
}

/* ---- how many of a node's rays meet a back face ---- */

typedef struct valid_ctx {
	const kp_bake_scene *scene;
	const kp_bvh *bvh;
	const double *nodes;
	const double *dirs; /* KP_FOG_VALIDITY_RAYS / 2, each with its opposite */
	uint8_t *backs;
} valid_ctx;

/* Whether the ray along d hits the back of a one-sided triangle first. */
static bool sees_back(const valid_ctx *c, const float o[3], const double d[3])
{
	float df[3] = { (float)d[0], (float)d[1], (float)d[2] };
	uint32_t t;
	kp_bvh_closest(c->bvh, o, df, INFINITY, &t);
	if (t == UINT32_MAX)
		return false;
	const kp_bake_tri *tr = &c->scene->tris[t];
	if ((tr->flags & KP_TRI_TWO_SIDED) ||
		(tr->material < c->scene->material_count && c->scene->materials[tr->material].double_sided))
		return false;
	double e1[3], e2[3], ng[3], ns = 0, dn = 0;
	for (int k = 0; k < 3; k++) {
		e1[k] = tr->p[1][k] - tr->p[0][k];
		e2[k] = tr->p[2][k] - tr->p[0][k];
	}
	ng[0] = e1[1] * e2[2] - e1[2] * e2[1];
	ng[1] = e1[2] * e2[0] - e1[0] * e2[2];
	ng[2] = e1[0] * e2[1] - e1[1] * e2[0];
	for (int k = 0; k < 3; k++) {
		ns += ng[k] * (tr->n[0][k] + tr->n[1][k] + tr->n[2][k]);
		dn += ng[k] * d[k];
	}
	return ns < 0 ? dn < 0 : dn > 0; /* the ray travels along the front's normal: a back */
}

static void valid_run(void *vctx, uint32_t worker, uint64_t first, uint64_t end)
{
	(void)worker;
	valid_ctx *c = vctx;
	for (uint64_t j = first; j < end; j++) {
		const double *p = c->nodes + j * 3;
		float o[3] = { (float)p[0], (float)p[1], (float)p[2] };
		uint32_t backs = 0;
		for (uint32_t r = 0; r < KP_FOG_VALIDITY_RAYS / 2; r++) {
			const double *d = c->dirs + r * 3;
			double m[3] = { -d[0], -d[1], -d[2] };
			backs += sees_back(c, o, d) + sees_back(c, o, m);
		}
		c->backs[j] = (uint8_t)backs;
	}
}

static int node_validity(const kp_bake_scene *scene, const kp_bvh *bvh, const double *nodes,
	uint64_t count, uint32_t threads, volatile sig_atomic_t *cancel, uint8_t *backs)
{
	double dirs[KP_FOG_VALIDITY_RAYS / 2 * 3];
	kp_directions(KP_FOG_VALIDITY_RAYS / 2, 1, dirs);
	if (scene->tri_count == 0) {
		memset(backs, 0, count);
		return 0;
	}
	valid_ctx c = { scene, bvh, nodes, dirs, backs };
	return kp_parallel_for(threads, count, 64, valid_run, &c, cancel);
}

int kp_fog_nodes_make(const kp_bake_scene *scene, const kp_bvh *bvh, const kp_fog_grid *g,
	uint32_t threads, volatile sig_atomic_t *cancel, kp_fog_nodes *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (g->count > KP_FOG_MAX_NODES)
		return kf_fail(err, KF_ERR_LIMIT, "fog grid of %llu nodes: too many (at most %u)",
			(unsigned long long)g->count, (unsigned)KP_FOG_MAX_NODES);
	uint32_t F = out->count = (uint32_t)g->count;
	out->pos = kf_mallocarray(3 * (size_t)F, sizeof *out->pos);
	out->backs = kf_malloc(F);
	out->read = kf_malloc(F);
	out->light = kf_calloc(4 * (size_t)F, sizeof *out->light);
	if (!out->pos || !out->backs || !out->read || !out->light)
		return kf_nomem(err, "a fog grid of %u nodes", F);
	for (uint32_t j = 0; j < F; j++)
		kp_fog_grid_node(g, j, out->pos + (size_t)j * 3);
	if (node_validity(scene, bvh, out->pos, F, threads, cancel, out->backs))
		return 1;
	mark_read(g, out->backs, out->read);
	if (node_light(scene, bvh, out->pos, out->read, F, g->h, threads, cancel, out->light))
		return 1;
	return 0;
}

void kp_fog_nodes_free(kp_fog_nodes *n)
{
	free(n->pos);
	free(n->backs);
	free(n->read);
	free(n->light);
	memset(n, 0, sizeof *n);
}

void kp_fog_tail(float *src, const float *prev, uint32_t n, const double gain[4])
{
	for (size_t j = 0; j < (size_t)n * 4; j++) {
		double d1 = (double)src[j] - prev[j];
		if (d1 > 0)
			src[j] = (float)(src[j] + gain[j % 4] * d1);
	}
}
