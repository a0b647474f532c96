/* surfel.c - triangles to surfels: weld, join coplanar neighbours into surfaces, cut each
 * surface by the grid of its sampling plane (surfel.h).
 *
 * The seed hijacks the GPU rasterizer ("it simply samples triangles on a regular grid for
 * us"). A rasterizer samples each triangle on its own: a cell that two triangles of one wall
 * share is covered half by each, and a footprint built from one triangle's samples either
 * stops at its edge (the gap between the two is a seam the light leaks through: a closed room
 * of 16 x 16 quads a face saw 10% sky) or reaches past it (and then past every open edge too:
 * windows narrow). So kiln cuts surfaces, not triangles: every cell a surface overlaps is one
 * surfel whose footprint is exactly the surface's part of the cell, computed by clipping the
 * cell square against each triangle in double.
 *
 * Stages: per-triangle setup (normal, sampling axis); welding (hashed quantized positions);
 * surfaces (union-find over shared edges of coplanar neighbours; duplicates dropped; edges
 * shared by no other triangle of the surface are its open edges); per surface in parallel:
 * the pieces (cell x triangle), sorted by cell, merged into surfels. Two passes (count, fill)
 * over the surfaces keep the output in surface order whatever the thread count. */
#include "pipeline/bake/surfel.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "pipeline/bake/bake_threads.h"

/* |coordinate| <= 2^22 spacings: cell indices and products of coordinates stay exact enough
 * in double, and float cell centres are within 2^-2 cells. */
static const double COORD_LIMIT_CELLS = 4194304.0;

static float srgb_lut[256];
static pthread_once_t srgb_once = PTHREAD_ONCE_INIT;

static void srgb_init(void)
{
	for (int i = 0; i < 256; i++) {
		double c = i / 255.0;
		srgb_lut[i] = (float)(c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4));
	}
}

/* Texel index i (may be out of [0, n)) under a wrap mode. */
static uint32_t wrap_index(int64_t i, uint32_t n, int32_t mode)
{
	int64_t m = (int64_t)n;
	if (mode == 33071) /* clamp to edge */
		return (uint32_t)(i < 0 ? 0 : i >= m ? m - 1 : i);
	if (mode == 33648) { /* mirrored repeat: 0..n-1, n-1..0, ... */
		int64_t p = ((i % (2 * m)) + 2 * m) % (2 * m);
		return (uint32_t)(p < m ? p : 2 * m - 1 - p);
	}
	return (uint32_t)((i % m + m) % m);
}

void kp_image_sample(const kf_image *img, double u, double v, float out[4])
{
	kp_image_sample_wrap(img, u, v, 10497, 10497, out);
}

void kp_image_sample_wrap(const kf_image *img, double u, double v, int32_t wrap_s, int32_t wrap_t,
	float out[4])
{
	if (!img || !img->rgba || img->width == 0 || img->height == 0 || !isfinite(u) || !isfinite(v)) {
		out[0] = out[1] = out[2] = out[3] = 1.0f;
		return;
	}
	pthread_once(&srgb_once, srgb_init);
	uint32_t w = img->width, h = img->height;
	/* texel centres at (i + 0.5) / w; the bilinear pair's indices wrapped by the sampler's
	 * modes (repeat first reduces u to [0, 1) so that far-out uvs keep their precision) */
	if (wrap_s != 33071 && wrap_s != 33648)
		u -= floor(u);
	if (wrap_t != 33071 && wrap_t != 33648)
		v -= floor(v);
	if (fabs(u) > 1e9 || fabs(v) > 1e9) { /* clamp and mirror far out: the edge texels */
		u = u > 0 ? 1e9 : -1e9;
		v = v > 0 ? 1e9 : -1e9;
	}
	double x = u * w - 0.5, y = v * h - 0.5;
	double fx0 = floor(x), fy0 = floor(y);
	double fx = x - fx0, fy = y - fy0;
	int64_t x0 = (int64_t)fx0, y0 = (int64_t)fy0;
	uint32_t xs[2] = { wrap_index(x0, w, wrap_s), wrap_index(x0 + 1, w, wrap_s) };
	uint32_t ys[2] = { wrap_index(y0, h, wrap_t), wrap_index(y0 + 1, h, wrap_t) };
	double wx[2] = { 1 - fx, fx }, wy[2] = { 1 - fy, fy };
	double acc[4] = { 0, 0, 0, 0 };
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			const uint8_t *t = img->rgba + ((size_t)ys[j] * w + xs[i]) * 4;
			double k = wx[i] * wy[j];
			acc[0] += k * srgb_lut[t[0]];
			acc[1] += k * srgb_lut[t[1]];
			acc[2] += k * srgb_lut[t[2]];
			acc[3] += k * (t[3] / 255.0);
		}
	for (int c = 0; c < 4; c++)
		out[c] = (float)acc[c];
}

void kp_surfels_free(kp_surfels *s)
{
	free(s->pos);
	free(s->cell);
	free(s->normal);
	free(s->albedo);
	free(s->emission);
	free(s->area);
	free(s->half);
	free(s->tri);
	free(s->surface);
	free(s->fp_first);
	free(s->fp_count);
	free(s->fp);
	free(s->flags);
	free(s->mask_of);
	free(s->masks);
	memset(s, 0, sizeof *s);
}

static int64_t floor_div(int64_t a, int64_t b)
{
	int64_t q = a / b;
	return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

/* ---- far cells: where surfels are kept and how coarse ---- */

/* Where and how coarsely surfels are kept: inside `keep` (the region, or the region grown
 * for far geometry); a grid cell whose nearest point lies r metres from the region (in the
 * sampling plane's two axes, so every triangle of a surface picks the same cells) may be
 * merged into cells of up to far_ratio * r (powers of two of the spacing, at most 2^MAX_LOD):
 * far geometry still occludes and reflects what leaves the region, at a cost that grows with
 * the log of its extent rather than its area. far_ratio 0: every cell at the spacing. */
typedef struct lod {
	kf_aabb keep, region;
	double far_ratio, spacing;
} lod;

enum { MAX_LOD = KP_SURFEL_MAX_LOD };

/* The coarsest level a level-`level` cell (ix, iy) of the (ax, ay) plane may be merged into. */
static int cell_lod(const lod *lo, int ax, int ay, int level, int64_t ix, int64_t iy)
{
	if (!(lo->far_ratio > 0))
		return 0;
	const double *rl = &lo->region.lo.x, *rh = &lo->region.hi.x;
	double size = lo->spacing * (double)(1 << level);
	double x0 = ix * size, y0 = iy * size;
	double dx = fmax(0.0, fmax(rl[ax] - (x0 + size), x0 - rh[ax]));
	double dy = fmax(0.0, fmax(rl[ay] - (y0 + size), y0 - rh[ay]));
	double want = lo->far_ratio * sqrt(dx * dx + dy * dy) / lo->spacing;
	int l = 0;
	while (l < MAX_LOD && want >= (double)(2 << l))
		l++;
	return l;
}

static bool cell_far(const lod *lo, int ax, int ay, int level, int64_t ix, int64_t iy)
{
	return cell_lod(lo, ax, ay, level, ix, iy) >= level;
}

/* Whether the level-`level` cell (ix, iy) is a leaf of the cell tree: coarse enough for its
 * distance, and no coarser ancestor is (each plane point lies in exactly one leaf). */
static bool cell_is_leaf(const lod *lo, int ax, int ay, int level, int64_t ix, int64_t iy)
{
	if (!(lo->far_ratio > 0))
		return level == 0;
	if (cell_lod(lo, ax, ay, level, ix, iy) < level)
		return false;
	for (int up = level + 1; up <= MAX_LOD; up++) {
		int64_t div = (int64_t)1 << (up - level);
		if (cell_lod(lo, ax, ay, up, floor_div(ix, div), floor_div(iy, div)) >= up)
			return false;
	}
	return true;
}

/* The leaf cells of row iy of level L within columns [c0, c1], as at most two runs in column
 * order; returns how many. By cell_is_leaf, at O(log) calls per row instead of one per cell:
 * a cell's distance from the region is quasi-convex along a row (max(0, lo - x1, x0 - hi) of
 * monotone terms), smallest at the column holding the region's centre, so "coarse enough" is
 * false on one interval and "no ancestor coarse enough" true on one interval, and each side
 * of that column is a pair of binary searches. */
static int leaf_runs(const lod *lo, int ax, int ay, int L, int64_t iy, int64_t c0, int64_t c1,
	int64_t run[2][2])
{
	if (c0 > c1)
		return 0;
	if (!(lo->far_ratio > 0)) {
		if (L > 0)
			return 0;
		run[0][0] = c0;
		run[0][1] = c1;
		return 1;
	}
	if (L > 0 && !cell_far(lo, ax, ay, L, c0, iy) && !cell_far(lo, ax, ay, L, c1, iy))
		return 0; /* near at both ends: near all along (quasi-convex) */
	if (L == 0 && cell_is_leaf(lo, ax, ay, 0, c0, iy) && cell_is_leaf(lo, ax, ay, 0, c1, iy)) {
		run[0][0] = c0; /* the leaf set is one interval */
		run[0][1] = c1;
		return 1;
	}
	const double *rl = &lo->region.lo.x, *rh = &lo->region.hi.x;
	double size = lo->spacing * (double)(1 << L);
	int64_t m = (int64_t)floor(0.5 * (rl[ax] + rh[ax]) / size);
	int nr = 0;
	int64_t a0 = c0, a1 = c1 < m - 1 ? c1 : m - 1;
	if (a0 <= a1 && cell_far(lo, ax, ay, L, a0, iy)) {
		/* left of the centre: far on [a0, a], then a leaf from the first ancestor-free cell */
		int64_t l = a0, h = a1;
		while (l < h) {
			int64_t mid = l + (h - l + 1) / 2;
			if (cell_far(lo, ax, ay, L, mid, iy)) l = mid; else h = mid - 1;
		}
		int64_t a = l;
		if (cell_is_leaf(lo, ax, ay, L, a, iy)) {
			l = a0;
			h = a;
			while (l < h) {
				int64_t mid = l + (h - l) / 2;
				if (cell_is_leaf(lo, ax, ay, L, mid, iy)) h = mid; else l = mid + 1;
			}
			run[nr][0] = l;
			run[nr++][1] = a;
		}
	}
	a0 = c0 > m ? c0 : m;
	a1 = c1;
	if (a0 <= a1 && cell_far(lo, ax, ay, L, a1, iy)) {
		int64_t l = a0, h = a1;
		while (l < h) {
			int64_t mid = l + (h - l) / 2;
			if (cell_far(lo, ax, ay, L, mid, iy)) h = mid; else l = mid + 1;
		}
		int64_t a = l;
		if (cell_is_leaf(lo, ax, ay, L, a, iy)) {
			l = a;
			h = a1;
			while (l < h) {
				int64_t mid = l + (h - l + 1) / 2;
				if (cell_is_leaf(lo, ax, ay, L, mid, iy)) l = mid; else h = mid - 1;
			}
			run[nr][0] = a;
			run[nr++][1] = l;
		}
	}
	return nr;
}

/* ---- triangles, welding, surfaces ---- */

typedef struct tinfo {
	double ng[3];     /* unit geometric normal on the vertex normals' side */
	double area;      /* world m^2 */
	int dom;          /* the normal's largest component: the sampling plane's normal axis */
	bool two_sided, valid;
	uint8_t open;     /* bit k: edge (k, k + 1) is shared by no other triangle of its surface */
} tinfo;

static void tri_setup(const kp_bake_scene *scene, const kp_bake_tri *t, tinfo *s)
{
	const float (*p)[3] = t->p;
	double e1[3], e2[3], c[3];
	for (int i = 0; i < 3; i++) {
		e1[i] = (double)p[1][i] - p[0][i];
		e2[i] = (double)p[2][i] - p[0][i];
	}
	c[0] = e1[1] * e2[2] - e1[2] * e2[1];
	c[1] = e1[2] * e2[0] - e1[0] * e2[2];
	c[2] = e1[0] * e2[1] - e1[1] * e2[0];
	double len = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
	s->area = 0.5 * len;
	/* the front is where the vertex normals point (bake.h); the geometric normal gives the
	 * plane, which keeps one surface's surfels coplanar and a two-sided pair exactly opposite */
	double side = 0;
	for (int v = 0; v < 3; v++)
		side += c[0] * t->n[v][0] + c[1] * t->n[v][1] + c[2] * t->n[v][2];
	double sgn = side < 0 ? -1.0 : 1.0;
	for (int i = 0; i < 3; i++)
		s->ng[i] = len > 0 ? sgn * c[i] / len : 0;
	int dom = 0;
	if (fabs(c[1]) > fabs(c[dom])) dom = 1;
	if (fabs(c[2]) > fabs(c[dom])) dom = 2;
	s->dom = dom;
	const kp_bake_material *m = &scene->materials[t->material];
	s->two_sided = (t->flags & KP_TRI_TWO_SIDED) || m->double_sided;
	s->valid = s->area > 0 && isfinite(s->area);
	s->open = 7;
}

static inline uint64_t mix64(uint64_t z)
{
	z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
	z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
	return z ^ (z >> 31);
}

static void quantize(const float p[3], double inv_tol, int64_t q[3])
{
	for (int k = 0; k < 3; k++)
		q[k] = llround(p[k] * inv_tol);
}

/* Vertex ids: the first of the 3T corners with the same quantized position. */
static int weld(const kp_bake_scene *scene, double tol, uint32_t *vid)
{
	uint64_t n = 3ull * scene->tri_count, cap = 16;
	while (cap < 2 * n)
		cap <<= 1;
	uint32_t *slot = kf_mallocarray((size_t)cap, sizeof *slot);
	if (!slot)
		return -1;
	memset(slot, 0xff, sizeof *slot * (size_t)cap);
	double inv = 1.0 / tol;
	for (uint64_t j = 0; j < n; j++) {
		const float *p = scene->tris[j / 3].p[j % 3];
		int64_t q[3];
		quantize(p, inv, q);
		uint64_t h = mix64((uint64_t)q[0] * 0x9E3779B97F4A7C15ull ^ mix64((uint64_t)q[1] + 0x632BE59BD9B4E019ull) ^
			mix64((uint64_t)q[2] * 0xD1B54A32D192ED03ull + 1));
		for (uint64_t k = h & (cap - 1);; k = (k + 1) & (cap - 1)) {
			if (slot[k] == UINT32_MAX) {
				slot[k] = (uint32_t)j;
				vid[j] = (uint32_t)j;
				break;
			}
			int64_t r[3];
			quantize(scene->tris[slot[k] / 3].p[slot[k] % 3], inv, r);
			if (r[0] == q[0] && r[1] == q[1] && r[2] == q[2]) {
				vid[j] = slot[k];
				break;
			}
		}
	}
	free(slot);
	return 0;
}

static uint32_t uf_find(uint32_t *parent, uint32_t x)
{
	while (parent[x] != x) {
		parent[x] = parent[parent[x]];
		x = parent[x];
	}
	return x;
}

/* Union by smaller index, so a root is its set's smallest triangle. */
static void uf_union(uint32_t *parent, uint32_t a, uint32_t b)
{
	a = uf_find(parent, a);
	b = uf_find(parent, b);
	if (a < b)
		parent[b] = a;
	else if (b < a)
		parent[a] = b;
}

static bool compatible(const tinfo *a, const tinfo *b)
{
	if (!a->valid || !b->valid || a->dom != b->dom || a->two_sided != b->two_sided)
		return false;
	double d = a->ng[0] * b->ng[0] + a->ng[1] * b->ng[1] + a->ng[2] * b->ng[2];
	return d >= 1 - KP_SURFEL_COPLANAR;
}

/* Whether the triangles of edge records ea and eb (triangle * 3 + edge; coplanar, sampling
 * axis of ia) lie on opposite sides of their shared edge: neighbours that continue a surface.
 * Two coplanar faces that overlap along a common edge (a floor's side under a wall standing on
 * it) are on the same side: joined, they would cover the overlap twice. */
static bool across(const kp_bake_scene *scene, const tinfo *ia, uint32_t ea, uint32_t eb)
{
	int a1 = (ia->dom + 1) % 3, a2 = (ia->dom + 2) % 3;
	double side[2];
	for (int k = 0; k < 2; k++) {
		uint32_t te = k ? eb : ea;
		const kp_bake_tri *t = &scene->tris[te / 3];
		uint32_t e = te % 3;
		const float *p0 = t->p[e], *p1 = t->p[(e + 1) % 3], *p2 = t->p[(e + 2) % 3];
		/* orient the edge the same way for both: from its smaller endpoint */
		bool flip = p0[a1] > p1[a1] || (p0[a1] == p1[a1] && p0[a2] > p1[a2]);
		const float *u = flip ? p1 : p0, *v = flip ? p0 : p1;
		side[k] = ((double)v[a1] - u[a1]) * ((double)p2[a2] - u[a2]) - ((double)v[a2] - u[a2]) * ((double)p2[a1] - u[a1]);
	}
	return side[0] * side[1] < 0;
}

typedef struct edge_rec {
	uint64_t key; /* smaller vertex id << 32 | larger */
	uint32_t te;  /* triangle * 3 + edge */
} edge_rec;

static int edge_cmp(const void *pa, const void *pb)
{
	const edge_rec *a = pa, *b = pb;
	if (a->key != b->key)
		return a->key < b->key ? -1 : 1;
	return a->te < b->te ? -1 : a->te > b->te;
}

typedef struct tri_key {
	uint32_t v[3]; /* sorted vertex ids */
	uint32_t t;
} tri_key;

static int tri_key_cmp(const void *pa, const void *pb)
{
	const tri_key *a = pa, *b = pb;
	for (int k = 0; k < 3; k++)
		if (a->v[k] != b->v[k])
			return a->v[k] < b->v[k] ? -1 : 1;
	return a->t < b->t ? -1 : a->t > b->t;
}

typedef struct surface {
	uint32_t first, count; /* its triangles: order[first .. first + count), ascending */
	double n[3], d;        /* its plane n . x = d, n the front */
	int dom;
	bool two_sided;
} surface;

typedef struct surfaces {
	tinfo *ti;
	uint32_t *order;
	surface *surf;
	uint32_t count;
} surfaces;

static void surfaces_free(surfaces *g)
{
	free(g->ti);
	free(g->order);
	free(g->surf);
	memset(g, 0, sizeof *g);
}

/* Fits every surface's plane (area-weighted normal and offset) and counts its vertices'
 * largest distance from it; a surface that bends further than tol is split into its
 * triangles (bent[s] = 1). */
static void fit_planes(const kp_bake_scene *scene, surfaces *g, double tol, uint8_t *bent)
{
	for (uint32_t s = 0; s < g->count; s++) {
		surface *sf = &g->surf[s];
		double n[3] = { 0, 0, 0 }, wsum = 0, dsum = 0;
		for (uint32_t k = 0; k < sf->count; k++) {
			const tinfo *t = &g->ti[g->order[sf->first + k]];
			for (int c = 0; c < 3; c++)
				n[c] += t->area * t->ng[c];
		}
		double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
		for (int c = 0; c < 3; c++)
			sf->n[c] = l > 0 ? n[c] / l : 0;
		for (uint32_t k = 0; k < sf->count; k++) {
			uint32_t ti = g->order[sf->first + k];
			const kp_bake_tri *t = &scene->tris[ti];
			double c = 0;
			for (int v = 0; v < 3; v++)
				for (int a = 0; a < 3; a++)
					c += sf->n[a] * t->p[v][a] / 3.0;
			dsum += g->ti[ti].area * c;
			wsum += g->ti[ti].area;
		}
		sf->d = wsum > 0 ? dsum / wsum : 0;
		bent[s] = 0;
		if (sf->count == 1)
			continue;
		for (uint32_t k = 0; k < sf->count && !bent[s]; k++) {
			const kp_bake_tri *t = &scene->tris[g->order[sf->first + k]];
			for (int v = 0; v < 3; v++) {
				double x = sf->n[0] * t->p[v][0] + sf->n[1] * t->p[v][1] + sf->n[2] * t->p[v][2];
				if (fabs(x - sf->d) > tol)
					bent[s] = 1;
			}
		}
	}
}

/* Groups the scene's triangles into surfaces (surfel.h). Returns 0 or -1 (no memory). */
static int build_surfaces(const kp_bake_scene *scene, double spacing, surfaces *g)
{
	uint32_t T = scene->tri_count;
	size_t tn = T ? T : 1;
	memset(g, 0, sizeof *g);
	g->ti = kf_mallocarray(tn, sizeof *g->ti);
	uint32_t *vid = kf_mallocarray(3 * tn, sizeof *vid);
	uint32_t *parent = kf_mallocarray(tn, sizeof *parent);
	edge_rec *edges = kf_mallocarray(3 * tn, sizeof *edges);
	tri_key *keys = kf_mallocarray(tn, sizeof *keys);
	uint32_t *sid = kf_mallocarray(tn, sizeof *sid);
	int rc = -1;
	if (!g->ti || !vid || !parent || !edges || !keys || !sid)
		goto out;
	for (uint32_t t = 0; t < T; t++) {
		tri_setup(scene, &scene->tris[t], &g->ti[t]);
		parent[t] = t;
	}
	if (weld(scene, KP_SURFEL_WELD * spacing, vid))
		goto out;
	/* a triangle that repeats another's welded corners on the same side (a duplicated face)
	 * is dropped: it would cover its surface twice and hide its open edges */
	uint32_t nk = 0;
	for (uint32_t t = 0; t < T; t++) {
		if (!g->ti[t].valid)
			continue;
		uint32_t a = vid[3 * t], b = vid[3 * t + 1], c = vid[3 * t + 2], x;
		if (a == b || b == c || a == c) {
			g->ti[t].valid = false; /* welded to a line: no area left to cover */
			continue;
		}
		if (a > b) { x = a; a = b; b = x; }
		if (b > c) { x = b; b = c; c = x; }
		if (a > b) { x = a; a = b; b = x; }
		keys[nk++] = (tri_key){ { a, b, c }, t };
	}
	qsort(keys, nk, sizeof *keys, tri_key_cmp);
	for (uint32_t i = 1; i < nk; i++)
		for (uint32_t j = i; j-- > 0;) {
			if (memcmp(keys[j].v, keys[i].v, sizeof keys[i].v) != 0)
				break;
			if (g->ti[keys[j].t].valid && compatible(&g->ti[keys[j].t], &g->ti[keys[i].t])) {
				g->ti[keys[i].t].valid = false;
				break;
			}
		}
	/* shared edges join coplanar neighbours */
	uint32_t ne = 0;
	for (uint32_t t = 0; t < T; t++) {
		if (!g->ti[t].valid)
			continue;
		for (uint32_t k = 0; k < 3; k++) {
			uint32_t a = vid[3 * t + k], b = vid[3 * t + (k + 1) % 3];
			uint64_t key = a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
			edges[ne++] = (edge_rec){ key, 3 * t + k };
		}
	}
	qsort(edges, ne, sizeof *edges, edge_cmp);
	for (uint32_t i = 0; i < ne;) {
		uint32_t j = i;
		while (j < ne && edges[j].key == edges[i].key)
			j++;
		for (uint32_t a = i; a < j; a++)
			for (uint32_t b = a + 1; b < j; b++) {
				uint32_t ta = edges[a].te / 3, tb = edges[b].te / 3;
				if (compatible(&g->ti[ta], &g->ti[tb]) &&
					across(scene, &g->ti[ta], edges[a].te, edges[b].te))
					uf_union(parent, ta, tb);
			}
		i = j;
	}
	/* surfaces in the order of their smallest triangle; triangles ascending inside */
	uint32_t S = 0;
	for (uint32_t t = 0; t < T; t++) {
		sid[t] = UINT32_MAX;
		if (!g->ti[t].valid)
			continue;
		uint32_t r = uf_find(parent, t);
		if (r == t)
			sid[t] = S++;
	}
	for (int pass = 0; pass < 2; pass++) {
		g->surf = kf_calloc(S ? S : 1, sizeof *g->surf);
		g->order = kf_mallocarray(tn, sizeof *g->order);
		if (!g->surf || !g->order)
			goto out;
		for (uint32_t t = 0; t < T; t++)
			if (g->ti[t].valid)
				g->surf[sid[uf_find(parent, t)]].count++;
		uint32_t at = 0;
		for (uint32_t s = 0; s < S; s++) {
			g->surf[s].first = at;
			at += g->surf[s].count;
			g->surf[s].count = 0;
		}
		for (uint32_t t = 0; t < T; t++)
			if (g->ti[t].valid) {
				surface *sf = &g->surf[sid[uf_find(parent, t)]];
				g->order[sf->first + sf->count++] = t;
				sf->dom = g->ti[t].dom;
				sf->two_sided = g->ti[t].two_sided;
			}
		g->count = S;
		uint8_t *bent = kf_malloc(S ? S : 1);
		if (!bent)
			goto out;
		fit_planes(scene, g, KP_SURFEL_PLANE_TOL * spacing, bent);
		uint32_t nbent = 0;
		for (uint32_t s = 0; s < S; s++)
			if (bent[s]) {
				nbent++;
				for (uint32_t k = 0; k < g->surf[s].count; k++) {
					uint32_t t = g->order[g->surf[s].first + k];
					parent[t] = t;
				}
			}
		free(bent);
		if (nbent == 0 || pass == 1)
			break;
		/* split the bent surfaces into their triangles and number the surfaces again */
		free(g->surf);
		free(g->order);
		g->surf = NULL;
		g->order = NULL;
		S = 0;
		for (uint32_t t = 0; t < T; t++) {
			sid[t] = UINT32_MAX;
			if (g->ti[t].valid && uf_find(parent, t) == t)
				sid[t] = S++;
		}
	}
	/* open edges: shared by no other triangle of the same surface */
	for (uint32_t i = 0; i < ne;) {
		uint32_t j = i;
		while (j < ne && edges[j].key == edges[i].key)
			j++;
		for (uint32_t a = i; a < j; a++) {
			uint32_t ta = edges[a].te / 3, ra = uf_find(parent, ta);
			bool shared = false;
			for (uint32_t b = i; b < j && !shared; b++)
				shared = b != a && edges[b].te / 3 != ta && uf_find(parent, edges[b].te / 3) == ra;
			if (shared)
				g->ti[ta].open &= (uint8_t)~(1u << (edges[a].te % 3));
		}
		i = j;
	}
	rc = 0;
out:
	free(vid);
	free(parent);
	free(edges);
	free(keys);
	free(sid);
	if (rc)
		surfaces_free(g);
	return rc;
}

/* ---- cutting a surface by its grid ---- */

typedef struct piece {
	int64_t ix, iy;
	uint32_t level, tri;
	double area;    /* in the sampling plane */
	double c1, c2;  /* centroid, sampling plane */
	double lo1, hi1, lo2, hi2; /* its box, sampling plane */
	bool full;
	uint8_t open;   /* bit k: the triangle's open edge (k, k + 1) crosses the cell */
} piece;

static int piece_cmp(const void *pa, const void *pb)
{
	const piece *a = pa, *b = pb;
	if (a->level != b->level)
		return a->level < b->level ? -1 : 1;
	if (a->iy != b->iy)
		return a->iy < b->iy ? -1 : 1;
	if (a->ix != b->ix)
		return a->ix < b->ix ? -1 : 1;
	return a->tri < b->tri ? -1 : a->tri > b->tri;
}

typedef struct scratch {
	piece *p;
	size_t n, cap;
} scratch;

typedef struct sz_ctx {
	const kp_bake_scene *scene;
	const surfaces *g;
	lod lo;
	int top;
	uint32_t *count;    /* per surface: surfels */
	uint32_t *fpcount;  /* per surface: footprint triangles */
	uint32_t *mcount;   /* per surface: coverage masks */
	uint64_t *offset, *fpoffset, *moffset;
	kp_surfels *out;    /* NULL: count only */
	scratch *scr;       /* per worker */
	atomic_int failed;  /* a worker ran out of memory */
	volatile sig_atomic_t *cancel; /* polled inside a surface too (one wall can be most of
	                                  the work); a cancelled pass's results are dropped */
} sz_ctx;

/* Clips the convex polygon (x, y)[n] by the half-plane a x + b y + c >= 0; returns the new
 * vertex count (at most n + 1). */
static int clip_half(const double *x, const double *y, int n, double a, double b, double c, double *ox,
	double *oy)
{
	int m = 0;
	for (int i = 0; i < n; i++) {
		int j = (i + 1) % n;
		double fi = a * x[i] + b * y[i] + c, fj = a * x[j] + b * y[j] + c;
		if (fi >= 0) {
			ox[m] = x[i];
			oy[m++] = y[i];
		}
		if ((fi >= 0) != (fj >= 0)) {
			double s = fi / (fi - fj);
			ox[m] = x[i] + s * (x[j] - x[i]);
			oy[m++] = y[i] + s * (y[j] - y[i]);
		}
	}
	return m;
}

/* Whether the segment (x0, y0)-(x1, y1) meets the square [lx, hx] x [ly, hy] (Liang-Barsky). */
static bool segment_meets_box(double x0, double y0, double x1, double y1, double lx, double hx, double ly,
	double hy)
{
	double t0 = 0, t1 = 1, dx = x1 - x0, dy = y1 - y0;
	const double p[4] = { -dx, dx, -dy, dy }, q[4] = { x0 - lx, hx - x0, y0 - ly, hy - y0 };
	for (int k = 0; k < 4; k++) {
		if (p[k] == 0) {
			if (q[k] < 0)
				return false;
			continue;
		}
		double r = q[k] / p[k];
		if (p[k] < 0) {
			if (r > t1)
				return false;
			if (r > t0)
				t0 = r;
		} else {
			if (r < t0)
				return false;
			if (r < t1)
				t1 = r;
		}
	}
	return true;
}

static bool push_piece(scratch *s, const piece *p)
{
	if (s->n == s->cap) {
		size_t c = s->cap ? 2 * s->cap : 256;
		piece *q = kf_reallocarray(s->p, c, sizeof *q);
		if (!q)
			return false;
		s->p = q;
		s->cap = c;
	}
	s->p[s->n++] = *p;
	return true;
}

/* The pieces of triangle ti (of a surface with sampling axes a1, a2) in every leaf cell it
 * overlaps. */
static bool tri_pieces(const sz_ctx *c, uint32_t ti, int a1, int a2, scratch *scr)
{
	const kp_bake_tri *t = &c->scene->tris[ti];
	const tinfo *inf = &c->g->ti[ti];
	double X[3], Y[3];
	for (int v = 0; v < 3; v++) {
		X[v] = t->p[v][a1];
		Y[v] = t->p[v][a2];
	}
	double s2 = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0]);
	if (!(s2 != 0))
		return true; /* no area in its own sampling plane (cannot happen for a valid one) */
	/* edge k of the counter-clockwise order: inside where A_k y + B_k x + C_k >= 0 */
	int ord[3] = { 0, 1, 2 };
	if (s2 < 0) {
		ord[1] = 2;
		ord[2] = 1;
	}
	double A[3], B[3], C[3];
	for (int k = 0; k < 3; k++) {
		int i = ord[k], j = ord[(k + 1) % 3];
		A[k] = X[j] - X[i];
		B[k] = -(Y[j] - Y[i]);
		C[k] = -A[k] * Y[i] - B[k] * X[i];
	}
	double minx = fmin(X[0], fmin(X[1], X[2])), maxx = fmax(X[0], fmax(X[1], X[2]));
	double miny = fmin(Y[0], fmin(Y[1], Y[2])), maxy = fmax(Y[0], fmax(Y[1], Y[2]));
	for (int L = 0; L <= c->top; L++) {
		double size = c->lo.spacing * (double)(1 << L);
		int64_t ix0 = (int64_t)floor(minx / size), ix1 = (int64_t)floor(maxx / size);
		int64_t iy0 = (int64_t)floor(miny / size), iy1 = (int64_t)floor(maxy / size);
		/* an open edge counts where it crosses the cell's inside: one along its border
		 * leaves the cell whole */
		double margin = 1e-7 * size;
		for (int64_t iy = iy0; iy <= iy1; iy++) {
			int64_t run[2][2];
			int nr = leaf_runs(&c->lo, a1, a2, L, iy, ix0, ix1, run);
			double y0 = iy * size, y1 = y0 + size;
			for (int r = 0; r < nr; r++)
				for (int64_t ix = run[r][0]; ix <= run[r][1]; ix++) {
					double x0 = ix * size, x1 = x0 + size;
					bool out = false, in = true;
					for (int k = 0; k < 3 && !out; k++) {
						double hi = C[k] + A[k] * (A[k] > 0 ? y1 : y0) + B[k] * (B[k] > 0 ? x1 : x0);
						double lo = C[k] + A[k] * (A[k] > 0 ? y0 : y1) + B[k] * (B[k] > 0 ? x0 : x1);
						out = hi <= 0;
						in = in && lo >= 0;
					}
					if (out)
						continue;
					piece pc = { .ix = ix, .iy = iy, .level = (uint32_t)L, .tri = ti };
					pc.lo1 = x0;
					pc.hi1 = x1;
					pc.lo2 = y0;
					pc.hi2 = y1;
					if (in) {
						pc.full = true;
						pc.area = size * size;
						pc.c1 = x0 + 0.5 * size;
						pc.c2 = y0 + 0.5 * size;
					} else {
						double px[8] = { x0, x1, x1, x0 }, py[8] = { y0, y0, y1, y1 }, qx[8], qy[8];
						int n = 4;
						for (int k = 0; k < 3 && n > 0; k++) {
							n = clip_half(px, py, n, B[k], A[k], C[k], qx, qy);
							memcpy(px, qx, sizeof px);
							memcpy(py, qy, sizeof py);
						}
						double ar = 0, cx = 0, cy = 0;
						pc.lo1 = pc.lo2 = INFINITY;
						pc.hi1 = pc.hi2 = -INFINITY;
						for (int i = 0; i < n; i++) {
							pc.lo1 = fmin(pc.lo1, px[i]);
							pc.hi1 = fmax(pc.hi1, px[i]);
							pc.lo2 = fmin(pc.lo2, py[i]);
							pc.hi2 = fmax(pc.hi2, py[i]);
						}
						for (int i = 0; i < n; i++) {
							int j = (i + 1) % n;
							/* relative to the cell corner: no cancellation far from the origin */
							double xi = px[i] - x0, yi = py[i] - y0, xj = px[j] - x0, yj = py[j] - y0;
							double cr = xi * yj - xj * yi;
							ar += cr;
							cx += (xi + xj) * cr;
							cy += (yi + yj) * cr;
						}
						if (!(ar > 2e-10 * size * size))
							continue; /* touches the cell at a point or a hair */
						pc.area = 0.5 * ar;
						pc.c1 = x0 + cx / (3 * ar);
						pc.c2 = y0 + cy / (3 * ar);
						/* an edge on the cell's border, a rounding error outside it */
						pc.full = pc.area >= (1 - 1e-9) * size * size;
						if (pc.full) {
							pc.lo1 = x0;
							pc.hi1 = x1;
							pc.lo2 = y0;
							pc.hi2 = y1;
						}
						for (int k = 0; k < 3 && !pc.full; k++)
							if ((inf->open >> k & 1) &&
								segment_meets_box(X[k], Y[k], X[(k + 1) % 3], Y[(k + 1) % 3],
									x0 + margin, x1 - margin, y0 + margin, y1 - margin))
								pc.open |= (uint8_t)(1u << k);
					}
					if (!push_piece(scr, &pc))
						return false;
				}
		}
	}
	return true;
}

static bool in_keep(const kf_aabb *r, const double q[3])
{
	return q[0] >= r->lo.x && q[0] <= r->hi.x && q[1] >= r->lo.y && q[1] <= r->hi.y &&
		q[2] >= r->lo.z && q[2] <= r->hi.z;
}

/* The point of surface sf's plane above (x1, x2) of its sampling plane. */
static void lift(const surface *sf, int a1, int a2, double x1, double x2, double q[3])
{
	q[a1] = x1;
	q[a2] = x2;
	q[sf->dom] = (sf->d - sf->n[a1] * x1 - sf->n[a2] * x2) / sf->n[sf->dom];
}

/* Barycentric coordinates of (x1, x2) in triangle t's projection onto its sampling plane (axes
 * a1, a2), unclamped; false when the projection has no area. */
static bool tri_bary(const kp_bake_tri *t, int a1, int a2, double x1, double x2, double lam[3])
{
	double X[3], Y[3];
	for (int v = 0; v < 3; v++) {
		X[v] = t->p[v][a1];
		Y[v] = t->p[v][a2];
	}
	double den = (Y[1] - Y[2]) * (X[0] - X[2]) + (X[2] - X[1]) * (Y[0] - Y[2]);
	if (!(den != 0)) {
		lam[0] = lam[1] = lam[2] = 1.0 / 3;
		return false;
	}
	lam[0] = ((Y[1] - Y[2]) * (x1 - X[2]) + (X[2] - X[1]) * (x2 - Y[2])) / den;
	lam[1] = ((Y[2] - Y[0]) * (x1 - X[2]) + (X[0] - X[2]) * (x2 - Y[2])) / den;
	lam[2] = 1 - lam[0] - lam[1];
	return true;
}

/* A texture's uv at the triangle's uv (KHR_texture_transform when it has one). */
static inline void tex_uv(bool has, const float *x, const double uv[2], double *u, double *v)
{
	*u = has ? x[0] * uv[0] + x[1] * uv[1] + x[2] : uv[0];
	*v = has ? x[3] * uv[0] + x[4] * uv[1] + x[5] : uv[1];
}

void kp_tri_shade(const kp_bake_scene *scene, const kp_bake_tri *t, const double lam[3],
	double alb[3], double emi[3], double *alpha)
{
	const kp_bake_material *m = &scene->materials[t->material];
	double uv[2] = { 0, 0 }, col[4] = { 0, 0, 0, 0 };
	for (int v = 0; v < 3; v++) {
		uv[0] += lam[v] * t->uv[v][0];
		uv[1] += lam[v] * t->uv[v][1];
		for (int k = 0; k < 4; k++)
			col[k] += lam[v] * t->color[v][k];
	}
	float tex[4] = { 1, 1, 1, 1 }, etex[4] = { 1, 1, 1, 1 };
	double u, v;
	if (m->base_texture) {
		tex_uv(m->has_base_uv, m->base_uv, uv, &u, &v);
		kp_image_sample_wrap(m->base_texture, u, v, m->base_wrap[0], m->base_wrap[1], tex);
	}
	if (m->emissive_texture && emi) {
		tex_uv(m->has_emissive_uv, m->emissive_uv, uv, &u, &v);
		kp_image_sample_wrap(m->emissive_texture, u, v, m->emissive_wrap[0], m->emissive_wrap[1], etex);
	}
	for (int k = 0; k < 3; k++) {
		if (alb)
			alb[k] = m->base_color[k] * col[k] * tex[k];
		if (emi)
			emi[k] = m->emissive[k] * etex[k];
	}
	if (alpha)
		*alpha = m->base_color[3] * col[3] * tex[3];
}

/* Base and emissive colour of triangle t at the point over (x1, x2) of its sampling plane. */
static void tri_colour(const kp_bake_scene *scene, const kp_bake_tri *t, int a1, int a2, double x1,
	double x2, double alb[3], double emi[3])
{
	double lam[3];
	if (tri_bary(t, a1, a2, x1, x2, lam)) {
		lam[0] = fmin(1, fmax(0, lam[0]));
		lam[1] = fmin(1 - lam[0], fmax(0, lam[1]));
		lam[2] = 1 - lam[0] - lam[1];
	}
	kp_tri_shade(scene, t, lam, alb, emi, NULL);
}

double kp_tri_alpha(const kp_bake_scene *scene, const kp_bake_tri *t, const double lam[3])
{
	double a;
	kp_tri_shade(scene, t, lam, NULL, NULL, &a);
	return a;
}

double kp_tri_opacity(const kp_bake_scene *scene, const kp_bake_tri *t, const double lam[3])
{
	const kp_bake_material *m = &scene->materials[t->material];
	if (m->alpha_mode == KF_ALPHA_OPAQUE)
		return 1;
	double a = kp_tri_alpha(scene, t, lam);
	if (m->alpha_mode == KF_ALPHA_MASK)
		return a >= m->alpha_cutoff ? 1 : 0;
	return a < 0 ? 0 : a > 1 ? 1 : a;
}

/* BLEND's threshold at sub-cell (x, y) of the cell (ix, iy) of level L of a surface sampled
 * along axis dom, uniform in [0, 1): alpha sets that share of the bits. A hash of the
 * sub-cell's place in the world, not an ordered-dither matrix: a wall's surfels and those of a
 * floor facing it lie on one grid, so rays from one surfel's centre to another's cross each
 * mask at the same few sub-cells, and any threshold pattern repeated per cell biases what
 * they see (+2% through alpha 0.6 with a 16 x 16 Bayer matrix). */
static double blend_threshold(int64_t ix, int64_t iy, uint32_t L, int dom, int x, int y)
{
	uint64_t h = mix64((uint64_t)ix * 0x9E3779B97F4A7C15ull ^ (uint64_t)iy * 0xC2B2AE3D27D4EB4Full ^
		((uint64_t)L << 56 | (uint64_t)dom << 48 | (uint64_t)y << 8 | (uint64_t)x));
	return (double)(h >> 40) * (1.0 / 16777216.0);
}

/* A cell's coverage by cut-out materials (KP_SURFEL_CUT). */
typedef struct cut_cell {
	uint32_t in, op;        /* mask sub-cells on the footprint, and those of them opaque */
	uint32_t bits[KP_SURFEL_MASK_WORDS];
	double alb[3], emi[3];  /* mean colour of the opaque sub-cells */
	double o1, o2;          /* the ray origin: the opaque sub-cell centre nearest their centroid */
} cut_cell;

/* Samples the cell's pieces p[0, run) (ref: the one covering most of it; full: it covers the
 * whole cell) on the mask grid of the footprint box (float centre cf, half extents h) when a
 * cut-out material is among them; false (ci untouched) when none is. */
static bool cell_cut(const sz_ctx *c, const piece *p, size_t run, const piece *ref, bool full, int a1,
	int a2, double cf1, double cf2, double h1, double h2, bool colour, cut_cell *ci)
{
	int dom = 3 - a1 - a2;
	const kp_bake_scene *sc = c->scene;
	bool any = false;
	for (size_t k = 0; k < run && !any; k++)
		any = kp_material_cuts(&sc->materials[sc->tris[p[k].tri].material]);
	if (!any)
		return false;
	memset(ci, 0, sizeof *ci);
	const int E = KP_SURFEL_MASK_EDGE;
	double s1 = 2 * h1 / E, s2 = 2 * h2 / E, m1 = 0, m2 = 0;
	double pts[KP_SURFEL_MASK_EDGE * KP_SURFEL_MASK_EDGE][2];
	for (int y = 0; y < E; y++)
		for (int x = 0; x < E; x++) {
			double x1 = cf1 - h1 + (x + 0.5) * s1, x2 = cf2 - h2 + (y + 0.5) * s2;
			const kp_bake_tri *t = NULL;
			double lam[3];
			if (full) {
				t = &sc->tris[ref->tri];
				tri_bary(t, a1, a2, x1, x2, lam);
			} else {
				for (size_t k = 0; k < run && !t; k++) {
					const kp_bake_tri *tk = &sc->tris[p[k].tri];
					if (tri_bary(tk, a1, a2, x1, x2, lam) && lam[0] >= -1e-9 && lam[1] >= -1e-9 &&
						lam[2] >= -1e-9)
						t = tk;
				}
				if (!t)
					continue; /* off the surface: not on the footprint */
			}
			for (int v = 0; v < 3; v++)
				lam[v] = fmin(1, fmax(0, lam[v]));
			double sum = lam[0] + lam[1] + lam[2];
			for (int v = 0; v < 3; v++)
				lam[v] /= sum;
			ci->in++;
			const kp_bake_material *m = &sc->materials[t->material];
			double alb[3], emi[3], a = 1;
			kp_tri_shade(sc, t, lam, colour ? alb : NULL, colour ? emi : NULL,
				kp_material_cuts(m) ? &a : NULL);
			bool opaque = m->alpha_mode == KF_ALPHA_OPAQUE ||
				(m->alpha_mode == KF_ALPHA_MASK ? a >= m->alpha_cutoff
				                                : a > blend_threshold(p->ix, p->iy, p->level, dom, x, y));
			if (!opaque)
				continue;
			uint32_t b = (uint32_t)(y * E + x);
			ci->bits[b >> 5] |= 1u << (b & 31);
			pts[ci->op][0] = x1;
			pts[ci->op][1] = x2;
			ci->op++;
			m1 += x1;
			m2 += x2;
			if (colour)
				for (int k = 0; k < 3; k++) {
					ci->alb[k] += alb[k];
					ci->emi[k] += emi[k];
				}
		}
	if (ci->op == 0)
		return true;
	m1 /= ci->op;
	m2 /= ci->op;
	double best = INFINITY;
	for (uint32_t k = 0; k < ci->op; k++) {
		double d = (pts[k][0] - m1) * (pts[k][0] - m1) + (pts[k][1] - m2) * (pts[k][1] - m2);
		if (d < best) {
			best = d;
			ci->o1 = pts[k][0];
			ci->o2 = pts[k][1];
		}
	}
	for (int k = 0; k < 3; k++) {
		ci->alb[k] /= ci->op;
		ci->emi[k] /= ci->op;
	}
	return true;
}

/* Cuts surface si: counts its surfels and footprint triangles, and writes them from the
 * given offsets when c->out is set. */
static bool surface_raster(sz_ctx *c, uint32_t si, scratch *scr, uint32_t *ns, uint32_t *nf,
	uint32_t *nm)
{
	const surfaces *g = c->g;
	const surface *sf = &g->surf[si];
	int a1 = (sf->dom + 1) % 3, a2 = (sf->dom + 2) % 3;
	scr->n = 0;
	for (uint32_t k = 0; k < sf->count; k++)
		if (!tri_pieces(c, g->order[sf->first + k], a1, a2, scr))
			return false;
	if (scr->n > 1)
		qsort(scr->p, scr->n, sizeof *scr->p, piece_cmp);
	uint32_t sides = sf->two_sided ? 2 : 1;
	double ndom = fabs(sf->n[sf->dom]);
	uint32_t surface_id = g->order[sf->first];
	kp_surfels *o = c->out;
	uint64_t base = o ? c->offset[si] : 0, fbase = o ? c->fpoffset[si] : 0;
	uint64_t mbase = o ? c->moffset[si] : 0;
	uint32_t n = 0, f = 0, nmask = 0;
	for (size_t i = 0; i < scr->n;) {
		if ((i & 4095) == 0 && c->cancel && *c->cancel)
			break; /* the caller sees the flag and drops everything */
		size_t j = i;
		while (j < scr->n && scr->p[j].level == scr->p[i].level && scr->p[j].iy == scr->p[i].iy &&
			scr->p[j].ix == scr->p[i].ix)
			j++;
		const piece *p = scr->p + i;
		double size = c->lo.spacing * (double)(1u << p->level);
		bool full = false, open = false;
		double area = 0, c1 = 0, c2 = 0;
		size_t best = i;
		uint32_t crossings = 0;
		double lo1 = INFINITY, hi1 = -INFINITY, lo2 = INFINITY, hi2 = -INFINITY;
		for (size_t k = i; k < j; k++) {
			lo1 = fmin(lo1, scr->p[k].lo1);
			hi1 = fmax(hi1, scr->p[k].hi1);
			lo2 = fmin(lo2, scr->p[k].lo2);
			hi2 = fmax(hi2, scr->p[k].hi2);
			full |= scr->p[k].full;
			open |= scr->p[k].open != 0;
			crossings += (uint32_t)__builtin_popcount(scr->p[k].open);
			area += scr->p[k].area;
			c1 += scr->p[k].area * (scr->p[k].c1 - p->ix * size);
			c2 += scr->p[k].area * (scr->p[k].c2 - p->iy * size);
			if (scr->p[k].area > scr->p[best].area || (scr->p[k].full && !scr->p[best].full))
				best = k;
		}
		if (full) { /* one triangle covers it (others there would be overlaps) */
			area = size * size;
			c1 = (p->ix + 0.5) * size;
			c2 = (p->iy + 0.5) * size;
		} else {
			c1 = p->ix * size + c1 / area;
			c2 = p->iy * size + c2 / area;
		}
		/* an open edge across the cell bounds the surface inside it; a cell short of area
		 * with none (a rounding hair of a triangle whose edge runs along the cell's border) is
		 * partial too, its footprint the pieces' box */
		bool partial = !full && (open || area < (1 - 1e-6) * size * size);
		size_t run = j - i;
		i = j;
		/* records: the reference point (the largest piece's centroid: a convex piece holds
		 * its centroid), then the open edges */
		const piece *ref = scr->p + best;
		uint32_t nfp = partial ? 1 + crossings : 0;
		/* the footprint's box: the cell, or the box of a partial one's pieces */
		double x0 = p->ix * size, y0 = p->iy * size;
		if (!partial) {
			lo1 = x0;
			hi1 = x0 + size;
			lo2 = y0;
			hi2 = y0 + size;
		}
		double cx = 0.5 * (lo1 + hi1), cy = 0.5 * (lo2 + hi2);
		float cf1 = (float)cx, cf2 = (float)cy;
		/* half extents from the float centre, rounded up a hair: the box holds every piece */
		double h1 = fmax(hi1 - cf1, cf1 - lo1) * (1 + 1e-6), h2 = fmax(hi2 - cf2, cf2 - lo2) * (1 + 1e-6);
		if (!partial)
			h1 = h2 = 0.5 * size;
		if (partial) {
			/* the ray origin: the area centroid where it lies on the footprint (an L-shaped
			 * one's may not), else the reference point */
			const kp_bake_scene *sc = c->scene;
			bool on = true;
			for (size_t k = 0; k < run && on; k++)
				for (int e = 0; e < 3; e++)
					if (p[k].open >> e & 1) {
						const kp_bake_tri *t = &sc->tris[p[k].tri];
						float ed[4] = { (float)(t->p[e][a1] - (double)cf1), (float)(t->p[e][a2] - (double)cf2),
							(float)(t->p[(e + 1) % 3][a1] - (double)cf1), (float)(t->p[(e + 1) % 3][a2] - (double)cf2) };
						on ^= kp_fp_crosses(ed, c1 - cf1, c2 - cf2, ref->c1 - cf1, ref->c2 - cf2) != 0;
					}
			if (!on) {
				c1 = ref->c1;
				c2 = ref->c2;
			}
		}
		/* cut-out materials: the holes go, and with them a footprint that is all holes */
		cut_cell cut;
		bool masked = false;
		if (cell_cut(c, p, run, ref, full, a1, a2, cf1, cf2, h1, h2, o != NULL, &cut)) {
			if (cut.op == 0)
				continue;
			masked = cut.op < cut.in;
			if (masked) {
				area *= (double)cut.op / cut.in;
				c1 = cut.o1;
				c2 = cut.o2;
			}
		}
		double q[3], cell[3];
		lift(sf, a1, a2, c1, c2, q);
		if (!in_keep(&c->lo.keep, q))
			continue;
		if (o) {
			lift(sf, a1, a2, cx, cy, cell);
			double alb[3] = { 0, 0, 0 }, emi[3] = { 0, 0, 0 };
			if (masked) {
				memcpy(alb, cut.alb, sizeof alb);
				memcpy(emi, cut.emi, sizeof emi);
				memcpy(o->masks + (mbase + nmask) * KP_SURFEL_MASK_WORDS, cut.bits, sizeof cut.bits);
			} else if (full) {
				/* one triangle covers the cell: its colour at the centre, as a rasterizer */
				tri_colour(c->scene, &c->scene->tris[ref->tri], a1, a2, ref->c1, ref->c2, alb, emi);
			} else {
				for (size_t k = 0; k < run; k++) {
					double pa[3], pe[3], w = p[k].area / area;
					tri_colour(c->scene, &c->scene->tris[p[k].tri], a1, a2, p[k].c1, p[k].c2, pa, pe);
					for (int ch = 0; ch < 3; ch++) {
						alb[ch] += w * pa[ch];
						emi[ch] += w * pe[ch];
					}
				}
			}
			uint32_t fp0 = (uint32_t)(fbase + f);
			if (partial) {
				float *r = o->fp + (size_t)fp0 * 4;
				r[0] = (float)(ref->c1 - cf1);
				r[1] = (float)(ref->c2 - cf2);
				r[2] = r[3] = 0;
				uint32_t at = 1;
				for (size_t k = 0; k < run; k++) {
					uint8_t m = p[k].open;
					const kp_bake_tri *t = &c->scene->tris[p[k].tri];
					for (int e = 0; e < 3; e++)
						if (m >> e & 1) {
							float *rec = o->fp + (size_t)(fp0 + at++) * 4;
							rec[0] = (float)((double)t->p[e][a1] - cf1);
							rec[1] = (float)((double)t->p[e][a2] - cf2);
							rec[2] = (float)((double)t->p[(e + 1) % 3][a1] - cf1);
							rec[3] = (float)((double)t->p[(e + 1) % 3][a2] - cf2);
						}
				}
			}
			for (uint32_t sd = 0; sd < sides; sd++) {
				size_t s = (size_t)(base + n + sd);
				double sg = sd ? -1.0 : 1.0;
				for (int k = 0; k < 3; k++) {
					o->pos[s * 3 + k] = (float)q[k];
					o->cell[s * 3 + k] = (float)cell[k];
					o->normal[s * 3 + k] = (float)(sg * sf->n[k]);
					o->albedo[s * 3 + k] = (float)alb[k];
					o->emission[s * 3 + k] = (float)emi[k];
				}
				o->area[s] = (float)(area / ndom);
				o->half[s * 2] = (float)h1;
				o->half[s * 2 + 1] = (float)h2;
				o->tri[s] = ref->tri;
				o->surface[s] = surface_id;
				o->fp_first[s] = fp0;
				o->fp_count[s] = nfp;
				o->mask_of[s] = masked ? (uint32_t)(mbase + nmask) : UINT32_MAX;
				o->flags[s] = (uint8_t)((sf->two_sided ? KP_SURFEL_TWO_SIDED : 0) |
					(sd ? KP_SURFEL_BACK : 0) | (partial ? KP_SURFEL_PARTIAL : 0) |
					(masked ? KP_SURFEL_CUT : 0) | (sf->dom << KP_SURFEL_AXIS_SHIFT));
			}
		}
		n += sides;
		f += nfp;
		nmask += masked;
	}
	*ns = n;
	*nf = f;
	*nm = nmask;
	return true;
}

static void sz_run(void *vctx, uint32_t worker, uint64_t b, uint64_t e)
{
	sz_ctx *c = vctx;
	for (uint64_t s = b; s < e; s++) {
		uint32_t ns = 0, nf = 0, nm = 0;
		if (c->failed || !surface_raster(c, (uint32_t)s, &c->scr[worker], &ns, &nf, &nm)) {
			c->failed = 1;
			return;
		}
		if (!c->out) {
			c->count[s] = ns;
			c->fpcount[s] = nf;
			c->mcount[s] = nm;
		}
	}
}

int kp_surfel_check_scene(const kp_bake_scene *scene, double spacing, kf_error *err)
{
	if (!(spacing > 0) || !isfinite(spacing))
		return kf_fail(err, KF_ERR_SCHEMA, "surfel spacing %g is not a positive length", spacing);
	double limit = COORD_LIMIT_CELLS * spacing;
	for (uint32_t t = 0; t < scene->tri_count; t++) {
		const kp_bake_tri *tr = &scene->tris[t];
		if (tr->material >= scene->material_count)
			return kf_fail(err, KF_ERR_SCHEMA, "triangle %u uses material %u of %u", t,
				tr->material, scene->material_count);
		for (int v = 0; v < 3; v++)
			for (int c = 0; c < 3; c++)
				if (!isfinite(tr->p[v][c]) || fabs(tr->p[v][c]) > limit)
					return kf_fail(err, tr->p[v][c] == tr->p[v][c] ? KF_ERR_LIMIT : KF_ERR_SCHEMA,
						"triangle %u vertex %d is at %g, beyond %g m for surfel spacing %g m", t, v,
						(double)tr->p[v][c], limit, spacing);
	}
	return 0;
}

/* Area of triangle t inside box b: the triangle clipped by the box's six planes
 * (Sutherland-Hodgman), then the polygon's area. */
static double area_inside(const kp_bake_tri *t, const kf_aabb *b)
{
	double poly[2][9][3];
	int n = 3, cur = 0;
	for (int v = 0; v < 3; v++)
		for (int a = 0; a < 3; a++)
			poly[0][v][a] = t->p[v][a];
	const double lo[3] = {b->lo.x, b->lo.y, b->lo.z}, hi[3] = {b->hi.x, b->hi.y, b->hi.z};
	for (int plane = 0; plane < 6 && n > 0; plane++) {
		int a = plane / 2;
		double s = plane % 2 ? -1 : 1, k = plane % 2 ? hi[a] : lo[a]; /* inside: s * (x - k) >= 0 */
		int m = 0;
		for (int i = 0; i < n; i++) {
			const double *p = poly[cur][i], *q = poly[cur][(i + 1) % n];
			double dp = s * (p[a] - k), dq = s * (q[a] - k);
			if (dp >= 0 && m < 9)
				memcpy(poly[!cur][m++], p, sizeof poly[0][0]);
			if ((dp < 0) != (dq < 0) && m < 9) {
				double f = dp / (dp - dq);
				for (int c = 0; c < 3; c++)
					poly[!cur][m][c] = p[c] + f * (q[c] - p[c]);
				m++;
			}
		}
		n = m;
		cur = !cur;
	}
	double cx = 0, cy = 0, cz = 0;
	for (int i = 1; i + 1 < n; i++) {
		const double *o = poly[cur][0], *p = poly[cur][i], *q = poly[cur][i + 1];
		double u[3] = {p[0] - o[0], p[1] - o[1], p[2] - o[2]}, v[3] = {q[0] - o[0], q[1] - o[1], q[2] - o[2]};
		cx += u[1] * v[2] - u[2] * v[1];
		cy += u[2] * v[0] - u[0] * v[2];
		cz += u[0] * v[1] - u[1] * v[0];
	}
	return 0.5 * sqrt(cx * cx + cy * cy + cz * cz);
}

double kp_surfel_estimate(const kp_bake_scene *scene, double spacing, double *area)
{
	double a = 0;
	for (uint32_t t = 0; t < scene->tri_count; t++) {
		const kp_bake_tri *tr = &scene->tris[t];
		double s = area_inside(tr, &scene->region);
		a += tr->flags & KP_TRI_TWO_SIDED ? 2 * s : s;
	}
	if (area)
		*area = a;
	return a / (spacing * spacing);
}

/* Sliver surfels' ray origins (surfel.h, KP_SURFEL_SLIVER): for each surface with slivers,
 * its other surfels of each side ordered along the sampling plane's first axis, and each
 * sliver's nearest among those within KP_SURFEL_SLIVER_REACH spacings. */
typedef struct sliver_cand { float x; uint32_t i; } sliver_cand;

static int cand_cmp(const void *pa, const void *pb)
{
	const sliver_cand *a = pa, *b = pb;
	return a->x < b->x ? -1 : a->x > b->x ? 1 : a->i < b->i ? -1 : a->i > b->i;
}

static int relocate_slivers(kp_surfels *o, const uint64_t *offset, const uint32_t *count,
	uint32_t nsurf, double spacing)
{
	const double small = KP_SURFEL_SLIVER * spacing * spacing, reach = KP_SURFEL_SLIVER_REACH * spacing;
	sliver_cand *cand = NULL;
	size_t cap = 0;
	int rc = 0;
	for (uint32_t sf = 0; sf < nsurf && rc == 0; sf++) {
		uint64_t b = offset[sf], e = b + count[sf];
		bool any = false;
		for (uint64_t i = b; i < e && !any; i++)
			any = o->area[i] < small && !(o->flags[i] & KP_SURFEL_CUT);
		if (!any)
			continue;
		if (count[sf] > cap) {
			sliver_cand *nc = kf_reallocarray(cand, count[sf], sizeof *nc);
			if (!nc) {
				rc = -1;
				break;
			}
			cand = nc;
			cap = count[sf];
		}
		int a1 = ((int)KP_SURFEL_AXIS(o->flags[b]) + 1) % 3;
		for (int side = 0; side < 2; side++) {
			size_t nc = 0;
			for (uint64_t i = b; i < e; i++)
				if (!!(o->flags[i] & KP_SURFEL_BACK) == side && o->area[i] >= small)
					cand[nc++] = (sliver_cand){ o->pos[i * 3 + a1], (uint32_t)i };
			qsort(cand, nc, sizeof *cand, cand_cmp);
			for (uint64_t i = b; i < e && nc; i++) {
				if (!!(o->flags[i] & KP_SURFEL_BACK) != side || o->area[i] >= small ||
					(o->flags[i] & KP_SURFEL_CUT))
					continue;
				const float *p = o->pos + i * 3;
				size_t lo = 0, hi = nc;
				while (lo < hi) { /* the first candidate at or past p's x less the reach */
					size_t mid = lo + (hi - lo) / 2;
					if (cand[mid].x < p[a1] - reach)
						lo = mid + 1;
					else
						hi = mid;
				}
				double best = reach * reach;
				uint32_t to = UINT32_MAX;
				for (size_t k = lo; k < nc && cand[k].x <= p[a1] + reach; k++) {
					const float *q = o->pos + (size_t)cand[k].i * 3;
					double d2 = 0;
					for (int c = 0; c < 3; c++)
						d2 += ((double)q[c] - p[c]) * ((double)q[c] - p[c]);
					if (d2 < best || (d2 == best && to != UINT32_MAX && cand[k].i < to)) {
						best = d2;
						to = cand[k].i;
					}
				}
				if (to != UINT32_MAX)
					memcpy(o->pos + i * 3, o->pos + (size_t)to * 3, 3 * sizeof(float));
			}
		}
	}
	free(cand);
	return rc;
}

int kp_surfelize(const kp_bake_scene *scene, double spacing, uint32_t threads,
	volatile sig_atomic_t *cancel, kp_surfels *out, kf_error *err)
{
	return kp_surfelize_far(scene, spacing, 0, 0, threads, cancel, out, err);
}

int kp_surfelize_far(const kp_bake_scene *scene, double spacing, double far_ratio,
	double far_extent, uint32_t threads, volatile sig_atomic_t *cancel, kp_surfels *out,
	kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (kp_surfel_check_scene(scene, spacing, err))
		return -1;
	/* refused before any work: surfel_spacing 0.0001 in a 4 m room cut cells for minutes,
	 * deaf to SIGINT, on its way to an overflow */
	double area, est = kp_surfel_estimate(scene, spacing, &area);
	if (est > KP_MAX_SURFELS) {
		/* the spacing that fits, rounded up to three significant digits */
		double raw = spacing * sqrt(est / KP_MAX_SURFELS) * 1.001;
		double unit = pow(10, floor(log10(raw)) - 2), fit = ceil(raw / unit) * unit;
		return kf_fail(err, KF_ERR_LIMIT, "about %.3g surfels (%.4g m^2 of surface in the region "
			"at surfel_spacing %g m), over the %u allowed: set surfel_spacing to %g m or more",
			est, area, spacing, KP_MAX_SURFELS, fit);
	}
	threads = threads ? threads : 1;
	sz_ctx c = { .scene = scene, .lo = { .keep = scene->region, .region = scene->region,
		.far_ratio = far_ratio, .spacing = spacing }, .top = far_ratio > 0 ? MAX_LOD : 0,
		.cancel = cancel };
	if (far_extent > 0) {
		c.lo.keep.lo = kf_v3_sub(c.lo.keep.lo, kf_v3(far_extent, far_extent, far_extent));
		c.lo.keep.hi = kf_v3_add(c.lo.keep.hi, kf_v3(far_extent, far_extent, far_extent));
	}
	surfaces g;
	if (build_surfaces(scene, spacing, &g))
		return kf_nomem(err, "welding %u triangles", scene->tri_count);
	c.g = &g;
	size_t gn = g.count ? g.count : 1;
	c.count = kf_mallocarray(gn, sizeof *c.count);
	c.fpcount = kf_mallocarray(gn, sizeof *c.fpcount);
	c.offset = kf_mallocarray(gn, sizeof *c.offset);
	c.fpoffset = kf_mallocarray(gn, sizeof *c.fpoffset);
	c.mcount = kf_mallocarray(gn, sizeof *c.mcount);
	c.moffset = kf_mallocarray(gn, sizeof *c.moffset);
	c.scr = kf_calloc(threads, sizeof *c.scr);
	int rc = -1;
	if (!c.count || !c.fpcount || !c.offset || !c.fpoffset || !c.mcount || !c.moffset || !c.scr) {
		kf_nomem(err, "%u surfaces", g.count);
		goto out;
	}
	if (kp_parallel_for(threads, g.count, 16, sz_run, &c, cancel) || (cancel && *cancel)) {
		rc = 1;
		goto out;
	}
	if (c.failed) {
		kf_nomem(err, "cutting %u surfaces into surfels", g.count);
		goto out;
	}
	uint64_t total = 0, fptotal = 0, mtotal = 0;
	for (uint32_t s = 0; s < g.count; s++) {
		c.offset[s] = total;
		c.fpoffset[s] = fptotal;
		c.moffset[s] = mtotal;
		total += c.count[s];
		fptotal += c.fpcount[s];
		mtotal += c.mcount[s];
	}
	if (total >= (1ull << 31) || fptotal >= (1ull << 31) || mtotal >= (1ull << 28)) {
		kf_fail(err, KF_ERR_LIMIT, "%llu surfels at %g m spacing: more than 2^31",
			(unsigned long long)total, spacing);
		goto out;
	}
	size_t n = total ? (size_t)total : 1, nf = fptotal ? (size_t)fptotal : 1;
	out->pos = kf_mallocarray(n * 3, sizeof(float));
	out->cell = kf_mallocarray(n * 3, sizeof(float));
	out->normal = kf_mallocarray(n * 3, sizeof(float));
	out->albedo = kf_mallocarray(n * 3, sizeof(float));
	out->emission = kf_mallocarray(n * 3, sizeof(float));
	out->area = kf_mallocarray(n, sizeof(float));
	out->half = kf_mallocarray(n * 2, sizeof(float));
	out->tri = kf_mallocarray(n, sizeof(uint32_t));
	out->surface = kf_mallocarray(n, sizeof(uint32_t));
	out->fp_first = kf_mallocarray(n, sizeof(uint32_t));
	out->fp_count = kf_mallocarray(n, sizeof(uint32_t));
	out->fp = kf_mallocarray(nf * 4, sizeof(float));
	out->flags = kf_malloc(n);
	out->mask_of = kf_mallocarray(n, sizeof(uint32_t));
	out->masks = kf_mallocarray((mtotal ? (size_t)mtotal : 1) * KP_SURFEL_MASK_WORDS, sizeof(uint32_t));
	if (!out->pos || !out->cell || !out->normal || !out->albedo || !out->emission || !out->area ||
		!out->half || !out->tri || !out->surface || !out->fp_first || !out->fp_count || !out->fp ||
		!out->flags || !out->mask_of || !out->masks) {
		kp_surfels_free(out);
		kf_nomem(err, "%llu surfels", (unsigned long long)total);
		goto out;
	}
	out->count = (uint32_t)total;
	out->fp_total = (uint32_t)fptotal;
	out->mask_total = (uint32_t)mtotal;
	c.out = out;
	if (kp_parallel_for(threads, g.count, 16, sz_run, &c, cancel) || (cancel && *cancel)) {
		kp_surfels_free(out);
		rc = 1;
		goto out;
	}
	if (c.failed) {
		kp_surfels_free(out);
		kf_nomem(err, "cutting %u surfaces into surfels", g.count);
		goto out;
	}
	if (relocate_slivers(out, c.offset, c.count, g.count, spacing) != 0) {
		kp_surfels_free(out);
		kf_nomem(err, "the ray origins of sliver surfels");
		goto out;
	}
	rc = 0;
out:
	if (c.scr)
		for (uint32_t w = 0; w < threads; w++)
			free(c.scr[w].p);
	free(c.scr);
	free(c.count);
	free(c.fpcount);
	free(c.offset);
	free(c.fpoffset);
	free(c.mcount);
	free(c.moffset);
	surfaces_free(&g);
	return rc;
}
