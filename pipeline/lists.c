/* lists.c - direction set, per-direction list build (counting sort by texel, then key sort
 * per list) and the neighbour links that the transfer and resolve stages gather through. */
#include "lists.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static uint64_t splitmix64(uint64_t *s)
{
	uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
	z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
	z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
	return z ^ (z >> 31);
}

/* Uniform in [0, 1) with 53 bits. */
static double unit01(uint64_t *s)
{
	return (double)(splitmix64(s) >> 11) * (1.0 / 9007199254740992.0);
}

void kp_directions(uint32_t n, uint64_t seed, double *dirs)
{
	/* Shoemake's uniform random unit quaternion */
	uint64_t st = seed;
	double u1 = unit01(&st), u2 = unit01(&st), u3 = unit01(&st);
	double a = sqrt(1 - u1), b = sqrt(u1);
	double qx = a * sin(2 * M_PI * u2), qy = a * cos(2 * M_PI * u2);
	double qz = b * sin(2 * M_PI * u3), qw = b * cos(2 * M_PI * u3);
	double r[9] = {
		1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
		2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
		2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy),
	};
	const double golden_angle = M_PI * (3.0 - sqrt(5.0));
	for (uint32_t i = 0; i < n; i++) {
		double z = (i + 0.5) / n;
		double rr = sqrt(fmax(0.0, 1 - z * z));
		double phi = golden_angle * i;
		double p[3] = { rr * cos(phi), rr * sin(phi), z };
		for (int k = 0; k < 3; k++)
			dirs[i * 3 + k] = r[k * 3] * p[0] + r[k * 3 + 1] * p[1] + r[k * 3 + 2] * p[2];
		double l = sqrt(dirs[i * 3] * dirs[i * 3] + dirs[i * 3 + 1] * dirs[i * 3 + 1] +
			dirs[i * 3 + 2] * dirs[i * 3 + 2]);
		for (int k = 0; k < 3; k++)
			dirs[i * 3 + k] /= l;
	}
}

uint64_t kp_list_grid_max_texels(const kf_aabb *b, double texel)
{
	double dx = b->hi.x - b->lo.x, dy = b->hi.y - b->lo.y, dz = b->hi.z - b->lo.z;
	double diam = sqrt(dx * dx + dy * dy + dz * dz);
	double side = floor(diam / texel) + 2;
	return (uint64_t)side * (uint64_t)side;
}

void kp_list_grid_init(kp_list_grid *g, const double d[3], const kf_aabb *b, double texel,
	uint64_t seed, uint32_t dir_index)
{
	for (int k = 0; k < 3; k++)
		g->d[k] = d[k];
	/* u: perpendicular to d and to the world axis d is least aligned with */
	int ax = 0;
	if (fabs(d[1]) < fabs(d[ax])) ax = 1;
	if (fabs(d[2]) < fabs(d[ax])) ax = 2;
	double e[3] = { 0, 0, 0 };
	e[ax] = 1;
	double u[3] = { d[1] * e[2] - d[2] * e[1], d[2] * e[0] - d[0] * e[2], d[0] * e[1] - d[1] * e[0] };
	double ul = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
	for (int k = 0; k < 3; k++)
		g->u[k] = u[k] / ul;
	g->v[0] = d[1] * g->u[2] - d[2] * g->u[1];
	g->v[1] = d[2] * g->u[0] - d[0] * g->u[2];
	g->v[2] = d[0] * g->u[1] - d[1] * g->u[0];
	double umin = INFINITY, umax = -INFINITY, vmin = INFINITY, vmax = -INFINITY;
	for (int i = 0; i < 8; i++) {
		double p[3] = { i & 1 ? b->hi.x : b->lo.x, i & 2 ? b->hi.y : b->lo.y, i & 4 ? b->hi.z : b->lo.z };
		double pu = p[0] * g->u[0] + p[1] * g->u[1] + p[2] * g->u[2];
		double pv = p[0] * g->v[0] + p[1] * g->v[1] + p[2] * g->v[2];
		umin = fmin(umin, pu); umax = fmax(umax, pu);
		vmin = fmin(vmin, pv); vmax = fmax(vmax, pv);
	}
	uint64_t st = seed ^ (0xD1B54A32D192ED03ull * (dir_index + 1ull));
	g->texel = texel;
	g->u0 = umin - unit01(&st) * texel;
	g->v0 = vmin - unit01(&st) * texel;
	g->w = (uint32_t)floor((umax - g->u0) / texel) + 1;
	g->h = (uint32_t)floor((vmax - g->v0) / texel) + 1;
}

int kp_lists_alloc(kp_lists *l, uint64_t max_texels, uint32_t surfels, kf_error *err)
{
	memset(l, 0, sizeof *l);
	size_t sn = surfels ? surfels : 1;
	/* a footprint touches about 4 texels at the default texel size; build grows this */
	uint64_t keys = 4ull * sn;
	l->start = malloc(sizeof *l->start * (size_t)(max_texels + 1));
	l->keys = malloc(sizeof *l->keys * (size_t)keys);
	l->home = malloc(sizeof *l->home * sn);
	l->box = malloc(sizeof *l->box * 4 * sn);
	l->reach = malloc(sizeof *l->reach * (size_t)(max_texels ? max_texels : 1));
	l->sreach = malloc(sizeof *l->sreach * sn);
	if (!l->start || !l->keys || !l->home || !l->box || !l->reach || !l->sreach) {
		kp_lists_free(l);
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for lists of %llu texels, %u surfels",
			(unsigned long long)max_texels, surfels);
	}
	l->texel_cap = max_texels;
	l->key_cap = keys;
	l->surfel_cap = surfels;
	return 0;
}

void kp_lists_free(kp_lists *l)
{
	free(l->start);
	free(l->keys);
	free(l->home);
	free(l->box);
	free(l->reach);
	free(l->sreach);
	memset(l, 0, sizeof *l);
}

/* Monotone map of a float's order onto uint32 (sign flip trick). */
static inline uint32_t depth_key(float f)
{
	uint32_t b;
	memcpy(&b, &f, sizeof b);
	return (b & 0x80000000u) ? ~b : (b | 0x80000000u);
}

static int cmp_u64(const void *a, const void *b)
{
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

/* Texel of a projected position, or -1 outside the grid. */
static inline int64_t texel_at(const kp_list_grid *g, double pu, double pv)
{
	double fx = floor((pu - g->u0) / g->texel), fy = floor((pv - g->v0) / g->texel);
	if (!(fx >= 0 && fx < g->w && fy >= 0 && fy < g->h))
		return -1;
	return (int64_t)fy * g->w + (int64_t)fx;
}

/* The two half-edge vectors of surfel i's footprint: the sampling cell's half-edges along the
 * plane's two axes, lifted onto the surfel's plane (moving along axis a by h changes the
 * dominant coordinate by -h n[a] / n[dom]). */
static inline void footprint_edges(const kp_surfels *s, uint32_t i, double ea[3], double eb[3])
{
	const float *n = s->normal + (size_t)i * 3;
	int dom = KP_SURFEL_AXIS(s->flags[i]), a1 = (dom + 1) % 3, a2 = (dom + 2) % 3;
	double h = s->half[i];
	ea[0] = ea[1] = ea[2] = eb[0] = eb[1] = eb[2] = 0;
	double nd = n[dom];
	ea[a1] = h;
	eb[a2] = h;
	if (nd != 0) {
		ea[dom] = -h * n[a1] / nd;
		eb[dom] = -h * n[a2] / nd;
	}
}

static inline double dot3(const double a[3], const double b[3])
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline int64_t clamp64(int64_t x, int64_t lo, int64_t hi)
{
	return x < lo ? lo : x > hi ? hi : x;
}

int kp_lists_build(kp_lists *l, const kp_list_grid *g, const kp_surfels *s)
{
	uint64_t nt = (uint64_t)g->w * g->h;
	memset(l->start, 0, sizeof *l->start * (size_t)(nt + 1));
	const double *u = g->u, *v = g->v, *d = g->d;
	memset(l->reach, 0, sizeof *l->reach * (size_t)nt);
	/* a hair of slack so a footprint edge that float rounding puts on a texel border still
	 * lists the texel (the exact test at walk time decides) */
	double slack = 1e-4 * g->texel;
	uint64_t total = 0;
	for (uint32_t i = 0; i < s->count; i++) {
		const float *p = s->pos + (size_t)i * 3;
		double pd[3] = { p[0], p[1], p[2] };
		double pu = dot3(pd, u), pv = dot3(pd, v);
		double ea[3], eb[3];
		footprint_edges(s, i, ea, eb);
		double ru = fabs(dot3(ea, u)) + fabs(dot3(eb, u)) + slack;
		double rv = fabs(dot3(ea, v)) + fabs(dot3(eb, v)) + slack;
		/* rounded up so the float never under-states it */
		l->sreach[i] = (float)(fabs(dot3(ea, d)) + fabs(dot3(eb, d))) * (1 + 1e-6f) + 1e-7f;
		int64_t t = texel_at(g, pu, pv);
		if (t < 0)
			t = 0; /* cannot happen for surfels inside the bounds; keep memory safe */
		l->home[i] = (uint32_t)t;
		int64_t x0 = clamp64((int64_t)floor((pu - ru - g->u0) / g->texel), 0, g->w - 1);
		int64_t x1 = clamp64((int64_t)floor((pu + ru - g->u0) / g->texel), 0, g->w - 1);
		int64_t y0 = clamp64((int64_t)floor((pv - rv - g->v0) / g->texel), 0, g->h - 1);
		int64_t y1 = clamp64((int64_t)floor((pv + rv - g->v0) / g->texel), 0, g->h - 1);
		uint32_t *bx = l->box + (size_t)i * 4;
		bx[0] = (uint32_t)x0; bx[1] = (uint32_t)y0; bx[2] = (uint32_t)x1; bx[3] = (uint32_t)y1;
		for (int64_t y = y0; y <= y1; y++)
			for (int64_t x = x0; x <= x1; x++)
				l->start[y * g->w + x + 1]++;
		total += (uint64_t)(x1 - x0 + 1) * (uint64_t)(y1 - y0 + 1);
	}
	if (total > 0xffffffffull)
		return -1;
	if (total > l->key_cap) {
		uint64_t cap = total + total / 4;
		uint64_t *k = realloc(l->keys, sizeof *k * (size_t)cap);
		if (!k)
			return -1;
		l->keys = k;
		l->key_cap = cap;
	}
	for (uint64_t t = 0; t < nt; t++)
		l->start[t + 1] += l->start[t];
	for (uint32_t i = 0; i < s->count; i++) {
		const float *p = s->pos + (size_t)i * 3, *n = s->normal + (size_t)i * 3;
		float depth = (float)(p[0] * d[0] + p[1] * d[1] + p[2] * d[2]);
		uint64_t facing = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) > 0;
		uint64_t key = ((uint64_t)depth_key(depth) << 32) | (facing << 31) | i;
		const uint32_t *bx = l->box + (size_t)i * 4;
		float rd = l->sreach[i];
		for (uint32_t y = bx[1]; y <= bx[3]; y++)
			for (uint32_t x = bx[0]; x <= bx[2]; x++) {
				uint64_t t = (uint64_t)y * g->w + x;
				l->keys[l->start[t]++] = key;
				if (rd > l->reach[t])
					l->reach[t] = rd;
			}
	}
	/* the scatter advanced every start to its list's end: shift back */
	for (uint64_t t = nt; t > 0; t--)
		l->start[t] = l->start[t - 1];
	l->start[0] = 0;
	for (uint64_t t = 0; t < nt; t++) {
		uint64_t *k = l->keys + l->start[t];
		uint32_t n = l->start[t + 1] - l->start[t];
		if (n < 2)
			continue;
		if (n > 32) {
			qsort(k, n, sizeof *k, cmp_u64);
			continue;
		}
		for (uint32_t i = 1; i < n; i++) { /* lists are short: insertion sort */
			uint64_t x = k[i];
			uint32_t j = i;
			while (j > 0 && k[j - 1] > x) {
				k[j] = k[j - 1];
				j--;
			}
			k[j] = x;
		}
	}
	return 0;
}

enum { IDX_MASK = 0x7fffffff, FACING_BIT = 0x80000000u };

/* The first footprint hit by the ray o + t w, t > eps, among list entries [b, e) of one
 * texel, starting the walk at entry k0 and stepping `step` (+1 when w = +d: deeper keys).
 * the walk is over texel's list; `self` is skipped (the receiver; UINT32_MAX for a point). Returns the link.
 *
 * The list is sorted by centre depth, but a tilted footprint reaches `reach` metres either
 * side of its centre along d: the walk starts that far behind o's depth and stops once a
 * centre lies further than the best hit plus reach. Ties at one distance (a two-sided pair:
 * one place, opposite normals, exactly the same t) go to the side facing the ray's origin. */
static int32_t first_hit(const kp_lists *l, const kp_surfels *s, const double o[3],
	const double w[3], double od, int step, uint64_t texel, int64_t k0, uint32_t self,
	double eps)
{
	const double *dd = w; /* w = step * d */
	double reach = l->reach[texel];
	uint32_t b = l->start[texel], e = l->start[texel + 1];
	int64_t m = k0;
	/* back up over entries whose centres lie within reach behind the origin */
	while (m - step >= (int64_t)b && m - step < (int64_t)e) {
		uint32_t j = (uint32_t)l->keys[m - step] & IDX_MASK;
		const float *pj = s->pos + (size_t)j * 3;
		double tc = (pj[0] * dd[0] + pj[1] * dd[1] + pj[2] * dd[2]) - od;
		if (tc < -reach)
			break;
		m -= step;
	}
	double best_t = INFINITY;
	int32_t best = KP_LINK_SKY;
	int best_faces = 0;
	for (; m >= (int64_t)b && m < (int64_t)e; m += step) {
		uint32_t j = (uint32_t)l->keys[m] & IDX_MASK;
		if (j == self)
			continue;
		const float *pj = s->pos + (size_t)j * 3, *nj = s->normal + (size_t)j * 3;
		double dp[3] = { pj[0] - o[0], pj[1] - o[1], pj[2] - o[2] };
		double tc = dp[0] * dd[0] + dp[1] * dd[1] + dp[2] * dd[2];
		if (tc - reach > best_t)
			break;
		double den = nj[0] * dd[0] + nj[1] * dd[1] + nj[2] * dd[2];
		if (den == 0)
			continue; /* the ray runs along j's plane: no area faces it */
		double t = (nj[0] * dp[0] + nj[1] * dp[1] + nj[2] * dp[2]) / den;
		if (!(t > eps))
			continue; /* behind the origin, or the receiver's own surface */
		int faces = den < 0;
		if (t > best_t || (t == best_t && !(faces && !best_faces)))
			continue;
		int dom = KP_SURFEL_AXIS(s->flags[j]), a1 = (dom + 1) % 3, a2 = (dom + 2) % 3;
		double h = s->half[j];
		double q1 = o[a1] + t * dd[a1] - pj[a1], q2 = o[a2] + t * dd[a2] - pj[a2];
		if (fabs(q1) > h || fabs(q2) > h)
			continue; /* through j's texel but beside its footprint */
		best_t = t;
		best_faces = faces;
		best = faces ? (int32_t)j : KP_LINK_BLACK;
	}
	return best;
}

void kp_lists_link_surfels(const kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	double plane_eps, int32_t *out)
{
	uint64_t nt = (uint64_t)g->w * g->h;
	const double *d = g->d;
	for (uint64_t t = 0; t < nt; t++) {
		uint32_t b = l->start[t], e = l->start[t + 1];
		for (uint32_t k = b; k < e; k++) {
			uint32_t i = (uint32_t)l->keys[k] & IDX_MASK;
			if (l->home[i] != t)
				continue; /* linked from the texel its centre lies in */
			const float *pi = s->pos + (size_t)i * 3, *ni = s->normal + (size_t)i * 3;
			double nd = ni[0] * d[0] + ni[1] * d[1] + ni[2] * d[2];
			if (nd == 0) {
				out[i] = KP_LINK_BLACK;
				continue;
			}
			int step = nd > 0 ? 1 : -1;
			double o[3] = { pi[0], pi[1], pi[2] };
			double w[3] = { step * d[0], step * d[1], step * d[2] };
			out[i] = first_hit(l, s, o, w, dot3(o, w), step, t, k, i, plane_eps);
		}
	}
}

void kp_lists_link_points(const kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	const double *points, uint32_t count, double plane_eps, int32_t *out)
{
	const double *u = g->u, *v = g->v, *d = g->d;
	for (uint32_t i = 0; i < count; i++) {
		const double *p = points + (size_t)i * 3;
		int64_t t = texel_at(g, dot3(p, u), dot3(p, v));
		out[2 * i] = out[2 * i + 1] = KP_LINK_SKY;
		if (t < 0)
			continue;
		float depth = (float)dot3(p, d);
		uint64_t pk = ((uint64_t)depth_key(depth) << 32) | 0xffffffffull;
		uint32_t lo = l->start[t], hi = l->start[t + 1], b = lo, e = hi;
		while (lo < hi) { /* first key above the point's */
			uint32_t mid = lo + (hi - lo) / 2;
			if (l->keys[mid] <= pk)
				lo = mid + 1;
			else
				hi = mid;
		}
		double wp[3] = { d[0], d[1], d[2] }, wm[3] = { -d[0], -d[1], -d[2] };
		double od = dot3(p, d);
		if (lo < e)
			out[2 * i] = first_hit(l, s, p, wp, od, 1, (uint64_t)t, lo, UINT32_MAX, plane_eps);
		else if (lo > b)
			out[2 * i] = first_hit(l, s, p, wp, od, 1, (uint64_t)t, (int64_t)e - 1, UINT32_MAX, plane_eps);
		if (lo > b)
			out[2 * i + 1] = first_hit(l, s, p, wm, -od, -1, (uint64_t)t, (int64_t)lo - 1, UINT32_MAX,
				plane_eps);
		else if (lo < e)
			out[2 * i + 1] = first_hit(l, s, p, wm, -od, -1, (uint64_t)t, lo, UINT32_MAX, plane_eps);
	}
}
