/* lists.c - direction set, per-direction list build (counting sort by texel, then key sort
 * per list) and the neighbour links that the transfer and resolve stages gather through. */
#include "pipeline/bake/lists.h"

#include "formats/alloc.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline/bake/settings.h"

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

void kp_random_rotation(uint64_t seed, double r[9])
{
	/* Shoemake's uniform random unit quaternion */
	uint64_t st = seed;
	double u1 = unit01(&st), u2 = unit01(&st), u3 = unit01(&st);
	double a = sqrt(1 - u1), b = sqrt(u1);
	double qx = a * sin(2 * M_PI * u2), qy = a * cos(2 * M_PI * u2);
	double qz = b * sin(2 * M_PI * u3), qw = b * cos(2 * M_PI * u3);
	const double m[9] = {
		1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
		2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
		2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy),
	};
	memcpy(r, m, sizeof m);
}

/* Records of 3 doubles by their first: kp_directions' ranking (no two are equal). */
static int cmp_first(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

void kp_directions(uint32_t n, uint64_t seed, double *dirs)
{
	double r[9];
	kp_random_rotation(seed, r);
	const double golden_angle = M_PI * (3.0 - sqrt(5.0));
	/* the order: direction j is point i_j, the rank of frac(j (sqrt 5 - 1) / 2) among the n
	 * of them (a golden-ratio Kronecker sequence made a permutation), so the first L
	 * directions are spread over the heights as evenly as L points can be. In index order the
	 * points climb from the rim to the pole, and the first directions a pass runs would be
	 * unlike the rest (their lists cost up to 1.7x the mean), which the time-left estimate
	 * extrapolates (pipeline/bake/progress.h). dirs is the scratch space: (key, j) sorted, then
	 * each j's rank in its own third slot, read before its direction is written there. */
	const double g = 0.6180339887498949;
	for (uint32_t j = 0; j < n; j++) {
		double x = (double)j * g;
		dirs[(size_t)j * 3] = x - floor(x);
		dirs[(size_t)j * 3 + 1] = (double)j;
	}
	qsort(dirs, n, 3 * sizeof *dirs, cmp_first);
	for (uint32_t k = 0; k < n; k++) {
		uint32_t j = (uint32_t)dirs[(size_t)k * 3 + 1];
		dirs[(size_t)j * 3 + 2] = (double)k;
	}
	for (uint32_t j = 0; j < n; j++) {
		uint32_t i = (uint32_t)dirs[(size_t)j * 3 + 2];
		double z = (i + 0.5) / n;
		double rr = sqrt(fmax(0.0, 1 - z * z));
		double phi = golden_angle * i;
		double p[3] = { rr * cos(phi), rr * sin(phi), z };
		double *o = dirs + (size_t)j * 3;
		for (int k = 0; k < 3; k++)
			o[k] = r[k * 3] * p[0] + r[k * 3 + 1] * p[1] + r[k * 3 + 2] * p[2];
		double l = sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
		for (int k = 0; k < 3; k++)
			o[k] /= l;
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
	size_t tn = (size_t)(max_texels ? max_texels : 1);
	/* a footprint touches about 4 texels at the default texel size; build grows this */
	uint64_t keys = 4ull * sn;
	l->start = kf_mallocarray((size_t)(max_texels + 1), sizeof *l->start);
	l->keys = kf_mallocarray((size_t)keys, sizeof *l->keys);
	l->home = kf_mallocarray(sn, sizeof *l->home);
	l->box = kf_mallocarray(4 * sn, sizeof *l->box);
	l->reach = kf_mallocarray(tn, sizeof *l->reach);
	l->sreach = kf_mallocarray(sn, sizeof *l->sreach);
	l->skey = kf_mallocarray(sn, sizeof *l->skey);
	l->skey_sorted = kf_mallocarray(sn, sizeof *l->skey_sorted);
	l->skey_tmp = kf_mallocarray(sn, sizeof *l->skey_tmp);
	l->fbox = kf_mallocarray(6 * sn, sizeof *l->fbox);
	l->rec = kf_mallocarray(sn, sizeof *l->rec);
	l->rad = kf_mallocarray(sn, sizeof *l->rad);
	l->split_of = kf_mallocarray(tn, sizeof *l->split_of);
	if (!l->start || !l->keys || !l->home || !l->box || !l->reach || !l->sreach || !l->skey ||
		!l->skey_sorted || !l->skey_tmp || !l->fbox || !l->rec || !l->rad || !l->split_of) {
		kp_lists_free(l);
		return kf_nomem(err, "lists of %llu texels, %u surfels",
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
	free(l->skey);
	free(l->skey_sorted);
	free(l->skey_tmp);
	free(l->fbox);
	free(l->rec);
	free(l->rad);
	free(l->split_of);
	free(l->split);
	free(l->sub);
	free(l->sub_start);
	free(l->sub_reach);
	free(l->want);
	free(l->want_row);
	free(l->want_col);
	memset(l, 0, sizeof *l);
}

/* Monotone map of a float's order onto uint32 (sign flip trick). */
static inline uint32_t depth_key(float f)
{
	uint32_t b;
	memcpy(&b, &f, sizeof b);
	return (b & 0x80000000u) ? ~b : (b | 0x80000000u);
}

/* Texel of a projected position, or -1 outside the grid. */
static inline int64_t texel_at(const kp_list_grid *g, double pu, double pv)
{
	double fx = floor((pu - g->u0) / g->texel), fy = floor((pv - g->v0) / g->texel);
	if (!(fx >= 0 && fx < g->w && fy >= 0 && fy < g->h))
		return -1;
	return (int64_t)fy * g->w + (int64_t)fx;
}

/* The two half-edge vectors of surfel i's footprint box: its half extents along the sampling
 * plane's two axes, lifted onto the surfel's plane (moving along axis a by h changes the
 * dominant coordinate by -h n[a] / n[dom]). */
static inline void footprint_edges(const kp_surfels *s, uint32_t i, double ea[3], double eb[3])
{
	const float *n = s->normal + (size_t)i * 3;
	int dom = KP_SURFEL_AXIS(s->flags[i]), a1 = (dom + 1) % 3, a2 = (dom + 2) % 3;
	double h1 = s->half[(size_t)i * 2], h2 = s->half[(size_t)i * 2 + 1];
	ea[0] = ea[1] = ea[2] = eb[0] = eb[1] = eb[2] = 0;
	double nd = n[dom];
	ea[a1] = h1;
	eb[a2] = h2;
	if (nd != 0) {
		ea[dom] = -h1 * n[a1] / nd;
		eb[dom] = -h2 * n[a2] / nd;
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

/* Stable LSD radix sort of n unique 64-bit keys (11-bit digits): a total order, so the
 * result does not depend on the input order. */
static void radix_sort64(uint64_t *a, uint64_t *tmp, uint32_t n)
{
	enum { BITS = 11, RADIX = 1 << BITS };
	static const int passes = (64 + BITS - 1) / BITS;
	uint32_t count[RADIX];
	uint64_t *src = a, *dst = tmp;
	for (int p = 0; p < passes; p++) {
		int sh = p * BITS;
		memset(count, 0, sizeof count);
		for (uint32_t i = 0; i < n; i++)
			count[(src[i] >> sh) & (RADIX - 1)]++;
		if (count[(src[0] >> sh) & (RADIX - 1)] == n)
			continue; /* every key has this digit: the pass would not move anything */
		uint32_t sum = 0;
		for (uint32_t r = 0; r < RADIX; r++) {
			uint32_t c = count[r];
			count[r] = sum;
			sum += c;
		}
		for (uint32_t i = 0; i < n; i++)
			dst[count[(src[i] >> sh) & (RADIX - 1)]++] = src[i];
		uint64_t *t = src;
		src = dst;
		dst = t;
	}
	if (src != a)
		memcpy(a, src, sizeof *a * n);
}

/* Grows an array to hold need elements (kf_grow); 0, or -1 with *p and *cap unchanged. */
static int grow(void **p, uint64_t *cap, uint64_t need, size_t elem)
{
	void *q = kf_grow(*p, elem, need, cap);
	if (!q)
		return -1;
	*p = q;
	return 0;
}

/* Small-grid cell index along one axis of a position x (texel units), clamped. */
static inline int64_t cell_at(double x, double o, double c, uint32_t k)
{
	return clamp64((int64_t)floor((x - o) / c), 0, (int64_t)k - 1);
}

static inline int is_small(const double *fb)
{
	return fb[1] - fb[0] < KP_LIST_SMALL && fb[3] - fb[2] < KP_LIST_SMALL;
}

/* Splits texel t's list [b, e) (n_small small entries) into its big list and small grid. */
static int split_texel(kp_lists *l, uint64_t t, uint32_t b, uint32_t e, uint32_t n_small)
{
	uint64_t cap = l->split_cap;
	if (grow((void **)&l->split, &cap, (uint64_t)l->split_count + 1, sizeof *l->split))
		return -1;
	l->split_cap = (uint32_t)cap;
	kp_list_split *sp = &l->split[l->split_count];
	double u0 = INFINITY, u1 = -INFINITY, v0 = INFINITY, v1 = -INFINITY;
	float big_reach = 0;
	uint32_t n_big = 0;
	for (uint32_t m = b; m < e; m++) {
		uint32_t j = (uint32_t)l->keys[m] & 0x7fffffff;
		const double *fb = l->fbox + (size_t)j * 6;
		if (is_small(fb)) {
			u0 = fmin(u0, fb[0]); u1 = fmax(u1, fb[1]);
			v0 = fmin(v0, fb[2]); v1 = fmax(v1, fb[3]);
		} else {
			n_big++;
			if (l->sreach[j] > big_reach)
				big_reach = l->sreach[j];
		}
	}
	double kk = ceil(sqrt(n_small / KP_LIST_SMALL_PER_CELL));
	uint32_t k = kk < 1 ? 1 : kk > KP_LIST_SMALL_MAXK ? KP_LIST_SMALL_MAXK : (uint32_t)kk;
	sp->k = k;
	sp->u0 = u0;
	sp->v0 = v0;
	/* cell sizes never zero (a cluster of one point) */
	sp->cu = fmax((u1 - u0) / k, 1e-9);
	sp->cv = fmax((v1 - v0) / k, 1e-9);
	sp->big_reach = big_reach;
	uint64_t cells = (uint64_t)k * k;
	uint64_t ccap = l->cell_cap;
	if (grow((void **)&l->sub_start, &ccap, (uint64_t)l->cell_count + cells + 1, sizeof *l->sub_start))
		return -1;
	uint64_t rcap = l->cell_cap;
	if (grow((void **)&l->sub_reach, &rcap, (uint64_t)l->cell_count + cells + 1, sizeof *l->sub_reach))
		return -1;
	l->cell_cap = (uint32_t)(ccap < rcap ? ccap : rcap);
	sp->cell = l->cell_count;
	uint32_t *cs = l->sub_start + sp->cell;
	float *cr = l->sub_reach + sp->cell;
	memset(cs, 0, sizeof *cs * (size_t)(cells + 1));
	memset(cr, 0, sizeof *cr * (size_t)cells);
	/* count the small entries per cell, then fill in list (= key) order */
	uint64_t n_cell = 0;
	for (uint32_t m = b; m < e; m++) {
		uint32_t j = (uint32_t)l->keys[m] & 0x7fffffff;
		const double *fb = l->fbox + (size_t)j * 6;
		if (!is_small(fb))
			continue;
		int64_t x0 = cell_at(fb[0], u0, sp->cu, k), x1 = cell_at(fb[1], u0, sp->cu, k);
		int64_t y0 = cell_at(fb[2], v0, sp->cv, k), y1 = cell_at(fb[3], v0, sp->cv, k);
		for (int64_t y = y0; y <= y1; y++)
			for (int64_t x = x0; x <= x1; x++) {
				cs[y * k + x + 1]++;
				if (l->sreach[j] > cr[y * k + x])
					cr[y * k + x] = l->sreach[j];
			}
		n_cell += (uint64_t)(x1 - x0 + 1) * (uint64_t)(y1 - y0 + 1);
	}
	if (l->sub_count + n_big + n_cell > 0xffffffffull)
		return -1;
	if (grow((void **)&l->sub, &l->sub_cap, l->sub_count + n_big + n_cell, sizeof *l->sub))
		return -1;
	uint32_t base = (uint32_t)l->sub_count;
	sp->big_b = base;
	sp->big_e = base + n_big;
	uint32_t bi = base;
	cs[0] = base + n_big;
	for (uint64_t c = 0; c < cells; c++)
		cs[c + 1] += cs[c];
	for (uint32_t m = b; m < e; m++) {
		uint64_t key = l->keys[m];
		uint32_t j = (uint32_t)key & 0x7fffffff;
		const double *fb = l->fbox + (size_t)j * 6;
		if (!is_small(fb)) {
			l->sub[bi++] = key;
			continue;
		}
		int64_t x0 = cell_at(fb[0], u0, sp->cu, k), x1 = cell_at(fb[1], u0, sp->cu, k);
		int64_t y0 = cell_at(fb[2], v0, sp->cv, k), y1 = cell_at(fb[3], v0, sp->cv, k);
		for (int64_t y = y0; y <= y1; y++)
			for (int64_t x = x0; x <= x1; x++)
				l->sub[cs[y * k + x]++] = key;
	}
	for (uint64_t c = cells; c > 0; c--)
		cs[c] = cs[c - 1];
	cs[0] = base + n_big;
	l->sub_count = base + n_big + n_cell;
	l->cell_count += (uint32_t)cells + 1;
	l->split_of[t] = l->split_count++;
	return 0;
}

/* Runs body for each wanted texel t (kp_lists_build_for_points) of rows y0..y1, columns
 * x0..x1 of a box: a small box texel by texel, a big one through each row's sorted wanted
 * columns, so a far surfel's box of thousands of texels costs its rows, not its texels. */
#define FOR_WANTED(l, g, x0, y0, x1, y1, t, body)                                         \
	if (((uint64_t)(x1) - (x0) + 1) * ((uint64_t)(y1) - (y0) + 1) <= 16) {                \
		for (uint32_t y_ = (uint32_t)(y0); y_ <= (uint32_t)(y1); y_++)                      \
			for (uint32_t x_ = (uint32_t)(x0); x_ <= (uint32_t)(x1); x_++) {                  \
				uint64_t t = (uint64_t)y_ * (g)->w + x_;                                      \
				if ((l)->want[t]) { body; }                                                     \
			}                                                                                 \
	} else                                                                                  \
	for (uint32_t y_ = (uint32_t)(y0); y_ <= (uint32_t)(y1); y_++) {                      \
		uint32_t b_ = (l)->want_row[y_], e_ = (l)->want_row[y_ + 1];                        \
		while (b_ < e_) { /* first column >= x0 */                                          \
			uint32_t m_ = b_ + (e_ - b_) / 2;                                                 \
			if ((l)->want_col[m_] < (uint32_t)(x0)) b_ = m_ + 1; else e_ = m_;               \
		}                                                                                   \
		for (uint32_t k_ = b_; k_ < (l)->want_row[y_ + 1] && (l)->want_col[k_] <= (uint32_t)(x1); k_++) { \
			uint64_t t = (uint64_t)y_ * (g)->w + (l)->want_col[k_];                          \
			body;                                                                           \
		}                                                                                   \
	}

/* kp_lists_build; with want (one byte per texel, may be NULL: every texel; want_row and
 * want_col set with it), only the texels marked get lists, and only the surfels whose box
 * reaches one of them are sorted. */
static int lists_build(kp_lists *l, const kp_list_grid *g, const kp_surfels *s, const uint8_t *want)
{
	uint64_t nt = (uint64_t)g->w * g->h;
	if (!l->rec_ready) {
		for (uint32_t i = 0; i < s->count; i++) {
			kp_list_rec *r = &l->rec[i];
			for (int k = 0; k < 3; k++) {
				r->p[k] = s->cell[(size_t)i * 3 + k];
				r->n[k] = s->normal[(size_t)i * 3 + k];
			}
			r->half[0] = s->half[(size_t)i * 2];
			r->half[1] = s->half[(size_t)i * 2 + 1];
			r->axis = KP_SURFEL_AXIS(s->flags[i]);
			if (kp_surfel_bounded(s, i)) /* a partial footprint, or holes */
				r->axis |= KP_LIST_REC_PARTIAL;
			/* the footprint box's half-edges' lengths bound its projection's reach */
			double ea[3], eb[3];
			footprint_edges(s, i, ea, eb);
			l->rad[i] = (float)((sqrt(dot3(ea, ea)) + sqrt(dot3(eb, eb))) * (1 + 1e-6));
		}
		l->rec_ready = 1;
	}
	l->s = s;
	memset(l->start, 0, sizeof *l->start * (size_t)(nt + 1));
	const double *u = g->u, *v = g->v, *d = g->d;
	memset(l->reach, 0, sizeof *l->reach * (size_t)nt);
	/* a hair of slack so a footprint edge that float rounding puts on a texel border still
	 * lists the texel (the exact test at walk time decides) */
	double slack = 1e-4 * g->texel;
	uint64_t total = 0;
	for (uint32_t i = 0; i < s->count; i++) {
		const float *p = s->cell + (size_t)i * 3, *n = s->normal + (size_t)i * 3;
		double pd[3] = { p[0], p[1], p[2] };
		double pu = dot3(pd, u), pv = dot3(pd, v);
		if (want) {
			/* a quick look over the box the footprint's 3D extent bounds: nothing wanted
			 * there, nothing to compute */
			double r = l->rad[i] + slack;
			int64_t x0 = clamp64((int64_t)floor((pu - r - g->u0) / g->texel), 0, g->w - 1);
			int64_t x1 = clamp64((int64_t)floor((pu + r - g->u0) / g->texel), 0, g->w - 1);
			int64_t y0 = clamp64((int64_t)floor((pv - r - g->v0) / g->texel), 0, g->h - 1);
			int64_t y1 = clamp64((int64_t)floor((pv + r - g->v0) / g->texel), 0, g->h - 1);
			int any = 0;
			if ((x1 - x0 + 1) * (y1 - y0 + 1) <= 16) {
				for (int64_t y = y0; y <= y1 && !any; y++)
					for (int64_t x = x0; x <= x1 && !any; x++)
						any = want[y * g->w + x];
			} else {
				FOR_WANTED(l, g, x0, y0, x1, y1, tw, { (void)tw; any = 1; });
			}
			if (!any) {
				l->box[(size_t)i * 4] = UINT32_MAX;
				continue;
			}
		}
		double ea[3], eb[3];
		footprint_edges(s, i, ea, eb);
		double ru = fabs(dot3(ea, u)) + fabs(dot3(eb, u)) + slack;
		double rv = fabs(dot3(ea, v)) + fabs(dot3(eb, v)) + slack;
		double rd = fabs(dot3(ea, d)) + fabs(dot3(eb, d));
		/* rounded up so the float never under-states it */
		l->sreach[i] = (float)rd * (1 + 1e-6f) + 1e-7f;
		/* the ray origin: the footprint's centroid */
		const float *c = s->pos + (size_t)i * 3;
		double cd[3] = { c[0], c[1], c[2] };
		double cu = dot3(cd, u), cv = dot3(cd, v);
		int64_t t = texel_at(g, cu, cv);
		if (t < 0)
			t = 0; /* cannot happen for surfels inside the bounds; keep memory safe */
		l->home[i] = (uint32_t)t;
		double *fb = l->fbox + (size_t)i * 6;
		fb[0] = (pu - ru - g->u0) / g->texel;
		fb[1] = (pu + ru - g->u0) / g->texel;
		fb[2] = (pv - rv - g->v0) / g->texel;
		fb[3] = (pv + rv - g->v0) / g->texel;
		fb[4] = (cu - g->u0) / g->texel;
		fb[5] = (cv - g->v0) / g->texel;
		int64_t x0 = clamp64((int64_t)floor(fb[0]), 0, g->w - 1);
		int64_t x1 = clamp64((int64_t)floor(fb[1]), 0, g->w - 1);
		int64_t y0 = clamp64((int64_t)floor(fb[2]), 0, g->h - 1);
		int64_t y1 = clamp64((int64_t)floor(fb[3]), 0, g->h - 1);
		uint32_t *bx = l->box + (size_t)i * 4;
		bx[0] = (uint32_t)x0; bx[1] = (uint32_t)y0; bx[2] = (uint32_t)x1; bx[3] = (uint32_t)y1;
		if (want) {
			uint64_t here = 0;
			FOR_WANTED(l, g, x0, y0, x1, y1, tw, { l->start[tw + 1]++; here++; });
			total += here;
			if (!here)
				bx[0] = UINT32_MAX; /* reaches no wanted texel: left out */
		} else {
			for (int64_t y = y0; y <= y1; y++)
				for (int64_t x = x0; x <= x1; x++)
					l->start[y * g->w + x + 1]++;
			total += (uint64_t)(x1 - x0 + 1) * (uint64_t)(y1 - y0 + 1);
		}
		float depth = (float)(p[0] * d[0] + p[1] * d[1] + p[2] * d[2]);
		uint64_t facing = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) > 0;
		l->skey[i] = ((uint64_t)depth_key(depth) << 32) | (facing << 31) | i;
	}
	if (total > 0xffffffffull)
		return -1;
	if (total > l->key_cap) {
		uint64_t cap = total + total / 4;
		uint64_t *k = kf_reallocarray(l->keys, (size_t)cap, sizeof *k);
		if (!k)
			return -1;
		l->keys = k;
		l->key_cap = cap;
	}
	for (uint64_t t = 0; t < nt; t++)
		l->start[t + 1] += l->start[t];
	/* one sort of the surfels by key, then a scatter in that order: every texel's run comes
	 * out sorted (the same lists as sorting each run, without sorting long runs) */
	uint32_t kept = 0;
	for (uint32_t i = 0; i < s->count; i++)
		if (l->box[(size_t)i * 4] != UINT32_MAX)
			l->skey_sorted[kept++] = l->skey[i];
	if (kept)
		radix_sort64(l->skey_sorted, l->skey_tmp, kept);
	for (uint32_t q = 0; q < kept; q++) {
		uint64_t key = l->skey_sorted[q];
		uint32_t i = (uint32_t)key & 0x7fffffff;
		const uint32_t *bx = l->box + (size_t)i * 4;
		float rd = l->sreach[i];
		if (want) {
			FOR_WANTED(l, g, bx[0], bx[1], bx[2], bx[3], t, {
				l->keys[l->start[t]++] = key;
				if (rd > l->reach[t])
					l->reach[t] = rd;
			});
			continue;
		}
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
	/* split the texels crowded with small footprints */
	l->split_count = 0;
	l->sub_count = 0;
	l->cell_count = 0;
	for (uint64_t t = 0; t < nt; t++) {
		uint32_t b = l->start[t], e = l->start[t + 1];
		l->split_of[t] = UINT32_MAX;
		if (e - b <= KP_LIST_SPLIT_MIN)
			continue;
		uint32_t n_small = 0;
		for (uint32_t m = b; m < e; m++)
			n_small += is_small(l->fbox + (size_t)((uint32_t)l->keys[m] & 0x7fffffff) * 6);
		if (n_small >= KP_LIST_SPLIT_SMALL_MIN && split_texel(l, t, b, e, n_small))
			return -1;
	}
	return 0;
}

int kp_lists_build(kp_lists *l, const kp_list_grid *g, const kp_surfels *s)
{
	return lists_build(l, g, s, NULL);
}

int kp_lists_build_for_points(kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	const double *points, uint32_t count)
{
	uint64_t nt = (uint64_t)g->w * g->h;
	if (!l->want) {
		l->want = kf_calloc((size_t)(l->texel_cap ? l->texel_cap : 1), 1);
		if (!l->want)
			return -1;
	}
	uint32_t *row = kf_reallocarray(l->want_row, (size_t)g->h + 1, sizeof *row);
	uint32_t *col = kf_reallocarray(l->want_col, count ? count : 1, sizeof *col);
	if (row)
		l->want_row = row;
	if (col)
		l->want_col = col;
	if (!row || !col)
		return -1;
	memset(l->want, 0, (size_t)nt);
	for (uint32_t i = 0; i < count; i++) {
		const double *p = points + (size_t)i * 3;
		int64_t t = texel_at(g, dot3(p, g->u), dot3(p, g->v));
		if (t >= 0)
			l->want[t] = 1;
	}
	/* each row's wanted columns, ascending */
	uint32_t n = 0;
	for (uint32_t y = 0; y < g->h; y++) {
		row[y] = n;
		const uint8_t *wr = l->want + (size_t)y * g->w;
		for (uint32_t x = 0; x < g->w; x++)
			if (wr[x])
				col[n++] = x;
	}
	row[g->h] = n;
	return lists_build(l, g, s, l->want);
}

enum { IDX_MASK = 0x7fffffff, FACING_BIT = 0x80000000u };

/* The best hit of one walk: nearest t; at one t the side facing the ray's origin; then the
 * entry met first in walk order (the smaller key when walking towards deeper keys). */
typedef struct hit {
	double t;
	int faces;
	uint64_t key;
	int32_t link;
} hit;

/* Whether a is a better hit than b for a walk of direction step. */
static inline int hit_better(const hit *a, const hit *b, int step)
{
	if (a->t != b->t)
		return a->t < b->t;
	if (a->faces != b->faces)
		return a->faces;
	return step > 0 ? a->key < b->key : a->key > b->key;
}

/* What a walk is asked: the ray o + t w (w = step * d), the receiver skipped (self; UINT32_MAX
 * for a point) and its surface (UINT32_MAX for a point), and the near thresholds. */
typedef struct walk {
	const double *o, *w;
	double od;
	int step;
	uint64_t q;
	uint32_t self, self_surface;
	double near_eps, plane_eps;
} walk;

/* The first footprint hit by the ray, t > near_eps, among the sorted keys [b, e) of one list,
 * starting the walk at entry k0 and stepping `step` (+1 when w = +d: deeper keys). Folds into
 * *best.
 *
 * The list is sorted by cell centre depth, but a tilted footprint reaches `reach` metres either
 * side of its centre along d: the walk starts that far behind o's depth and stops once a
 * centre lies further than the best hit plus reach. Ties at one distance (a two-sided pair:
 * one place, opposite normals, exactly the same t) go to the side facing the ray's origin. */
static void first_hit(const kp_lists *l, const uint64_t *keys, uint32_t b, uint32_t e, double reach,
	const walk *wk, int64_t k0, hit *best)
{
	const kp_list_rec *rec = l->rec;
	const double *o = wk->o, *dd = wk->w; /* w = step * d */
	double od = wk->od;
	int step = wk->step;
	int64_t m = k0;
	/* back up over entries whose centres lie within reach behind the origin */
	while (m - step >= (int64_t)b && m - step < (int64_t)e) {
		const float *pj = rec[(uint32_t)keys[m - step] & IDX_MASK].p;
		double tc = (pj[0] * dd[0] + pj[1] * dd[1] + pj[2] * dd[2]) - od;
		if (tc < -reach)
			break;
		m -= step;
	}
	hit h = { INFINITY, 0, 0, KP_LINK_SKY };
	for (; m >= (int64_t)b && m < (int64_t)e; m += step) {
		uint64_t key = keys[m];
		uint32_t j = (uint32_t)key & IDX_MASK;
		if (j == wk->self)
			continue;
		const kp_list_rec *r = &rec[j];
		const float *pj = r->p, *nj = r->n;
		double dp[3] = { pj[0] - o[0], pj[1] - o[1], pj[2] - o[2] };
		double tc = dp[0] * dd[0] + dp[1] * dd[1] + dp[2] * dd[2];
		if (tc - reach > h.t)
			break;
		double den = nj[0] * dd[0] + nj[1] * dd[1] + nj[2] * dd[2];
		if (den == 0)
			continue; /* the ray runs along j's plane: no area faces it */
		double t = (nj[0] * dp[0] + nj[1] * dp[1] + nj[2] * dp[2]) / den;
		if (!(t > wk->near_eps))
			continue; /* behind the origin, or rounding at it */
		int faces = den < 0;
		if (t > h.t || (t == h.t && !(faces && !h.faces)))
			continue;
		if (t <= wk->plane_eps && l->s->surface[j] == wk->self_surface)
			continue; /* the receiver's own surface, a hair off by rounding */
		int dom = (int)(r->axis & 3), a1 = (dom + 1) % 3, a2 = (dom + 2) % 3;
		double q1 = o[a1] + t * dd[a1] - pj[a1], q2 = o[a2] + t * dd[a2] - pj[a2];
		/* the box a few float ulps of its place wider (KP_FOOTPRINT_SLACK): two neighbouring
		 * footprints of one surface meet at a border that their rounded centres and half
		 * extents put up to an ulp apart, and a ray through that gap left a closed room */
		double h1 = r->half[0], h2 = r->half[1];
		double wid = KP_FOOTPRINT_SLACK * fmax(fmax(fabs(pj[0]), fabs(pj[1])), fabs(pj[2]));
		if (fabs(q1) > h1 + wid || fabs(q2) > h2 + wid)
			continue; /* through j's texel but beside its footprint's box */
		if ((r->axis & KP_LIST_REC_PARTIAL) &&
			!kp_surfel_covers(l->s, j, fmin(fmax(q1, -h1), h1), fmin(fmax(q2, -h2), h2)))
			continue; /* in its cell but off its surface */
		h.t = t;
		h.faces = faces;
		h.key = key;
		h.link = faces ? (int32_t)j : KP_LINK_BLACK;
	}
	if (h.link != KP_LINK_SKY && (best->link == KP_LINK_SKY || hit_better(&h, best, step)))
		*best = h;
}

/* First index in keys[b, e) with key >= q (e if none). */
static inline uint32_t lower_bound(const uint64_t *keys, uint32_t b, uint32_t e, uint64_t q)
{
	while (b < e) {
		uint32_t mid = b + (e - b) / 2;
		if (keys[mid] < q)
			b = mid + 1;
		else
			e = mid;
	}
	return b;
}

/* Walks one sorted list from query key wk->q (a depth key above every entry at the origin's
 * depth) in direction step: the walk starts at the first entry not before q in walk order. */
static void walk_list(const kp_lists *l, const uint64_t *keys, uint32_t b, uint32_t e, double reach,
	const walk *wk, hit *best)
{
	if (b == e)
		return;
	uint32_t lo = lower_bound(keys, b, e, wk->q);
	int64_t k0;
	if (wk->step > 0)
		k0 = lo < e ? lo : (int64_t)e - 1;
	else /* the last entry <= q */
		k0 = lo < e && keys[lo] == wk->q ? lo : lo > b ? (int64_t)lo - 1 : lo;
	first_hit(l, keys, b, e, reach, wk, k0, best);
}

/* What the ray from wk->o (at fu, fv in texel units, in texel t) hits. */
static int32_t trace(const kp_lists *l, uint64_t t, double fu, double fv, const walk *wk)
{
	hit best = { INFINITY, 0, 0, KP_LINK_SKY };
	uint32_t si = l->split_of[t];
	if (si == UINT32_MAX) {
		walk_list(l, l->keys, l->start[t], l->start[t + 1], l->reach[t], wk, &best);
		return best.link;
	}
	const kp_list_split *sp = &l->split[si];
	walk_list(l, l->sub, sp->big_b, sp->big_e, sp->big_reach, wk, &best);
	/* a small entry that the ray passes through has the ray's texel position in its box,
	 * and every small box lies inside the grid's union box */
	double u1 = sp->u0 + sp->cu * sp->k, v1 = sp->v0 + sp->cv * sp->k;
	if (fu >= sp->u0 && fv >= sp->v0 && fu <= u1 && fv <= v1) {
		int64_t x = cell_at(fu, sp->u0, sp->cu, sp->k), y = cell_at(fv, sp->v0, sp->cv, sp->k);
		uint32_t c = sp->cell + (uint32_t)(y * sp->k + x);
		walk_list(l, l->sub, l->sub_start[c], l->sub_start[c + 1], l->sub_reach[c], wk, &best);
	}
	return best.link;
}

/* A point's query key: above every list entry at its depth. */
static inline uint64_t point_key(double depth)
{
	return ((uint64_t)depth_key((float)depth) << 32) | 0xffffffffull;
}

void kp_lists_link_surfels(const kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	double near_eps, double plane_eps, int32_t *out)
{
	const double *d = g->d;
	for (uint32_t i = 0; i < s->count; i++) {
		const float *ni = l->rec[i].n, *pi = s->pos + (size_t)i * 3;
		double nd = ni[0] * d[0] + ni[1] * d[1] + ni[2] * d[2];
		if (nd == 0) {
			out[i] = KP_LINK_BLACK;
			continue;
		}
		int step = nd > 0 ? 1 : -1;
		double o[3] = { pi[0], pi[1], pi[2] };
		double w[3] = { step * d[0], step * d[1], step * d[2] };
		double od = dot3(o, d);
		walk wk = { o, w, step * od, step, point_key(od), i, s->surface[i], near_eps, plane_eps };
		const double *fb = l->fbox + (size_t)i * 6;
		out[i] = trace(l, l->home[i], fb[4], fb[5], &wk);
	}
}

void kp_lists_link_points(const kp_lists *l, const kp_list_grid *g, const kp_surfels *s,
	const double *points, uint32_t count, double near_eps, int32_t *out)
{
	(void)s;
	const double *u = g->u, *v = g->v, *d = g->d;
	for (uint32_t i = 0; i < count; i++) {
		const double *p = points + (size_t)i * 3;
		double pu = dot3(p, u), pv = dot3(p, v);
		int64_t t = texel_at(g, pu, pv);
		out[2 * i] = out[2 * i + 1] = KP_LINK_SKY;
		if (t < 0)
			continue;
		double od = dot3(p, d);
		uint64_t pk = point_key(od);
		double fu = (pu - g->u0) / g->texel, fv = (pv - g->v0) / g->texel;
		double wp[3] = { d[0], d[1], d[2] }, wm[3] = { -d[0], -d[1], -d[2] };
		walk fw = { p, wp, od, 1, pk, UINT32_MAX, UINT32_MAX, near_eps, 0 };
		walk bw = { p, wm, -od, -1, pk, UINT32_MAX, UINT32_MAX, near_eps, 0 };
		out[2 * i] = trace(l, (uint64_t)t, fu, fv, &fw);
		out[2 * i + 1] = trace(l, (uint64_t)t, fu, fv, &bw);
	}
}
