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
	l->start = malloc(sizeof *l->start * (size_t)(max_texels + 1));
	l->keys = malloc(sizeof *l->keys * (size_t)(surfels ? surfels : 1));
	l->texel_of = malloc(sizeof *l->texel_of * (size_t)(surfels ? surfels : 1));
	if (!l->start || !l->keys || !l->texel_of) {
		kp_lists_free(l);
		return kf_fail(err, KF_ERR_LIMIT, "out of memory for lists of %llu texels, %u surfels",
			(unsigned long long)max_texels, surfels);
	}
	l->texel_cap = max_texels;
	l->surfel_cap = surfels;
	return 0;
}

void kp_lists_free(kp_lists *l)
{
	free(l->start);
	free(l->keys);
	free(l->texel_of);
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

void kp_lists_build(kp_lists *l, const kp_list_grid *g, const kp_surfels *s)
{
	uint64_t nt = (uint64_t)g->w * g->h;
	memset(l->start, 0, sizeof *l->start * (size_t)(nt + 1));
	const double *u = g->u, *v = g->v, *d = g->d;
	for (uint32_t i = 0; i < s->count; i++) {
		const float *p = s->pos + (size_t)i * 3;
		int64_t t = texel_at(g, p[0] * u[0] + p[1] * u[1] + p[2] * u[2],
			p[0] * v[0] + p[1] * v[1] + p[2] * v[2]);
		if (t < 0)
			t = 0; /* cannot happen for surfels inside the bounds; keep memory safe */
		l->texel_of[i] = (uint32_t)t;
		l->start[t + 1]++;
	}
	for (uint64_t t = 0; t < nt; t++)
		l->start[t + 1] += l->start[t];
	for (uint32_t i = 0; i < s->count; i++) {
		const float *p = s->pos + (size_t)i * 3, *n = s->normal + (size_t)i * 3;
		float depth = (float)(p[0] * d[0] + p[1] * d[1] + p[2] * d[2]);
		uint64_t facing = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) > 0;
		uint64_t key = ((uint64_t)depth_key(depth) << 32) | (facing << 31) | i;
		l->keys[l->start[l->texel_of[i]]++] = key;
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
}

enum { IDX_MASK = 0x7fffffff, FACING_BIT = 0x80000000u };

/* Whether a ray from p towards a list neighbour j (dp = p_j - p) can cross j's plane ahead of
 * p: p must lie in front of j's plane if j faces it, behind it if j shows its back, by more
 * than eps. A neighbour failing this shares the texel only by aliasing: at a concave corner
 * the other wall's last surfels sit deeper in the list of a floor surfel looking away from
 * that wall, and taking them as back faces darkens every corner by a texel-wide strip. */
static inline int reaches(const float nj[3], const double dp[3], int faces, double eps)
{
	double hj = -(nj[0] * dp[0] + nj[1] * dp[1] + nj[2] * dp[2]); /* p's height over j's plane */
	return faces ? hj > eps : hj < -eps;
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
			const float *pi = s->pos + (size_t)i * 3, *ni = s->normal + (size_t)i * 3;
			double nd = ni[0] * d[0] + ni[1] * d[1] + ni[2] * d[2];
			int32_t link = KP_LINK_SKY;
			if (nd == 0) {
				link = KP_LINK_BLACK;
			} else {
				/* deeper (+d) when the normal faces +d; the neighbour faces back when its own
				 * n.d has the other sign */
				int step = nd > 0 ? 1 : -1;
				uint32_t want_facing = nd > 0 ? 0 : FACING_BIT;
				for (int64_t m = (int64_t)k + step; m >= (int64_t)b && m < (int64_t)e; m += step) {
					uint32_t lo = (uint32_t)l->keys[m];
					uint32_t j = lo & IDX_MASK;
					const float *pj = s->pos + (size_t)j * 3;
					double dp[3] = { (double)pj[0] - pi[0], (double)pj[1] - pi[1], (double)pj[2] - pi[2] };
					double h = ni[0] * dp[0] + ni[1] * dp[1] + ni[2] * dp[2];
					if (!(h > plane_eps))
						continue; /* on (or behind) the surfel's own plane: aliasing, not a hit */
					int faces = (lo & FACING_BIT) == want_facing;
					if (!reaches(s->normal + (size_t)j * 3, dp, faces, plane_eps))
						continue;
					link = faces ? (int32_t)j : KP_LINK_BLACK;
					break;
				}
			}
			out[i] = link;
		}
	}
}

static inline int point_reaches(const kp_surfels *s, uint32_t j, const double p[3], int faces,
	double eps)
{
	const float *pj = s->pos + (size_t)j * 3;
	double dp[3] = { pj[0] - p[0], pj[1] - p[1], pj[2] - p[2] };
	return reaches(s->normal + (size_t)j * 3, dp, faces, eps);
}

void kp_lists_link_points(const kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	const double *points, uint32_t count, double plane_eps, int32_t *out)
{
	const double *u = g->u, *v = g->v, *d = g->d;
	for (uint32_t i = 0; i < count; i++) {
		const double *p = points + (size_t)i * 3;
		int64_t t = texel_at(g, p[0] * u[0] + p[1] * u[1] + p[2] * u[2],
			p[0] * v[0] + p[1] * v[1] + p[2] * v[2]);
		out[2 * i] = out[2 * i + 1] = KP_LINK_SKY;
		if (t < 0)
			continue;
		float depth = (float)(p[0] * d[0] + p[1] * d[1] + p[2] * d[2]);
		uint64_t pk = ((uint64_t)depth_key(depth) << 32) | 0xffffffffull;
		uint32_t lo = l->start[t], hi = l->start[t + 1], b = lo, e = hi;
		while (lo < hi) { /* first key above the point's: surfels at its depth count as behind */
			uint32_t mid = lo + (hi - lo) / 2;
			if (l->keys[mid] <= pk)
				lo = mid + 1;
			else
				hi = mid;
		}
		/* deeper neighbours face the point when their n.d <= 0, shallower ones when > 0 */
		for (uint32_t m = lo; m < e; m++) {
			uint32_t k = (uint32_t)l->keys[m], j = k & IDX_MASK;
			int faces = !(k & FACING_BIT);
			if (!point_reaches(s, j, p, faces, plane_eps))
				continue;
			out[2 * i] = faces ? (int32_t)j : KP_LINK_BLACK;
			break;
		}
		for (uint32_t m = lo; m > b; m--) {
			uint32_t k = (uint32_t)l->keys[m - 1], j = k & IDX_MASK;
			int faces = (k & FACING_BIT) != 0;
			if (!point_reaches(s, j, p, faces, plane_eps))
				continue;
			out[2 * i + 1] = faces ? (int32_t)j : KP_LINK_BLACK;
			break;
		}
	}
}
